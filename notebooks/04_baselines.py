# ---
# jupyter:
#   kernelspec:
#     display_name: Python 3
#     language: python
#     name: python3
# ---

# %% [markdown]
# # 04 · PHARL against six self-supervised baselines (paper Table 2)
#
# The paper's claim is relative: physics-aligned geometry beats motion-only self-supervision (§4.3). Every
# method here shares PHARL's encoder, clips, splits, views, trajectory positives and (where it uses one)
# memory bank; only the objective differs (`pharl_lib/learning/baselines/`):
#
# | method | objective |
# |---|---|
# | `vanilla` | multi-positive InfoNCE, sum inside the log |
# | `hnm` | MoCHi-style hard negatives mixed from the bank, same-trajectory entries masked first |
# | `bt` | Barlow Twins on the pre-normalisation projection, λ scaled to the embedding size |
# | `simsiam` | predictor and stop-gradient; third view from the anchor's temporal-phase bucket; no bank |
# | `cd` | instance- plus feature-level contrast with the normalised entropy term |
# | `mgc` | window-local embeddings aligned with a trajectory-global representation |
# | `pharl-paper` | the paper's PHARL as written: Eq. 6's contact anchors, λ_phys 1, τ_p 0.2, a physics warm-up |
# | `pharl` | the `cpu` variant of PHARL: every labelled window an anchor, λ_phys 25 (`docs/deviations.md`) |
#
# `vanilla-var` (`vanilla` plus PHARL's variance term) is a control row, not one of the paper's baselines:
# PHARL − `vanilla-var` is what the physics adds. It is kept apart, below the reference rows.
#
# All are scored post hoc, against the pipeline's `union` labels (and SimFall's ground truth `gt_union`),
# on the evaluation world and on the in-split test set, like notebook 03. Runs are cached under
# `artifacts/runs/`: `python -m pharl_lib train --method hnm,bt --seed 0,1,2 --part 0/2 --threads 1` (and
# `--part 1/2` beside it) fills the cache on two cores before this notebook runs.

# %% tags=["parameters"]
profile = "cpu"          # smoke | cpu | paper (PHARL_PROFILE overrides)
datasets = "simfall"     # comma-separated: simfall,le2i,urfd,caucafall,gmdcsa24
methods = "vanilla,hnm,bt,simsiam,cd,mgc,pharl-paper,pharl"   # Table 2: the baselines, the paper's PHARL, the cpu variant last
references = "random,supervised,pharl-gt"        # bounds, kept in their own block
controls = "vanilla-var"                          # control rows, kept apart from both
seeds = ""               # comma-separated seeds; empty: the profile's (train.seeds)

# %%
import time

import numpy as np
import pandas as pd
from IPython.display import Markdown, display

from pharl_lib import load_config, pipeline
from pharl_lib.evaluation import gate as learning_gate
from pharl_lib.evaluation import plots, tables
from pharl_lib.evaluation.metrics import METRICS
from pharl_lib.evaluation.paper_tables import paper_table2
from pharl_lib.provenance import run_note

t_start = time.time()
cfg = load_config(profile, {"data": {"datasets": [d for d in datasets.split(",") if d]}})
run_note(cfg);
method_list = [m for m in methods.split(",") if m]
ref_list = [m for m in references.split(",") if m and ("simfall" in cfg.data.datasets or m != "pharl-gt")]
control_list = [m for m in controls.split(",") if m]
seeds = [int(s) for s in str(seeds).split(",") if s.strip()] or list(cfg.train.seeds)
baselines = [m for m in method_list if not m.startswith("pharl")]

# %% [markdown]
# ## Train and evaluate every method, every seed
#
# Cached: only what is missing is trained. The cost per run, median over seeds (single-thread processes
# when filled by the command above):

# %%
results = {m: {s: pipeline.train(cfg, m, s, progress=False) for s in seeds} for m in method_list + ref_list + control_list}
cost = pd.DataFrame([{"method": m, "seed": s, "best epoch": r["train"].get("best_epoch"),
                      "train s": pipeline.train_seconds(r),
                      "evaluate s": r["seconds"]["evaluate"]}
                     for m, rs in results.items() for s, r in rs.items()])
cost.groupby("method", sort=False)[["best epoch", "train s", "evaluate s"]].median().round(0)

# %% [markdown]
# ## Collapse monitor
#
# The mean per-dimension standard deviation of the normalised embedding at the selected checkpoint
# (`learning/monitor.py`); an isotropic embedding has 1/√D. A value near 0 is a collapsed encoder,
# whatever its loss says. Validation windows, mean over seeds.

# %%
def r_has_collapse(rs):
    return all((r["train"].get("collapse") or {}).get("best") for r in rs.values())


collapse = pd.DataFrame([{"method": m, "seed": s, "z_std (val)": r["train"]["collapse"]["best"]["val_z_std"],
                          "ratio to 1/sqrt(D)": r["train"]["collapse"]["best"]["ratio"]}
                         for m, rs in results.items() if r_has_collapse(rs) for s, r in rs.items()])
collapse = collapse.groupby("method", sort=False)[["z_std (val)", "ratio to 1/sqrt(D)"]].mean().reset_index()
tables.write_table(collapse, "04_collapse_monitor", best={},
                   caption="Collapse monitor at the selected checkpoint (validation windows, mean over seeds).")
collapse.round(4)

# %% [markdown]
# ## Table 2 on the evaluation world and on the in-split test set
#
# Mean ± sd over seeds, best checkpoint, `union` labels. Bold is the best method and underlined the
# second, as in the paper; the reference rows below the rule are bounds, not ranked competitors, and the
# control row is shown on its own.

# %%
table2 = {}
for split, title in (("world", "evaluation world"), ("test", "in-split test set")):
    t = tables.seed_table({m: results[m] for m in method_list}, split)
    refs = tables.seed_table({m: results[m] for m in ref_list}, split)
    ctl = tables.seed_table({m: results[m] for m in control_list}, split)
    tables.write_table(t, f"04_table2_{split}",
                       caption=f"Table 2 on the {title} (union labels; mean ± sd over {len(seeds)} seeds).")
    tables.write_table(refs, f"04_references_{split}", best={},
                       caption=f"Reference rows on the {title} (union labels; mean ± sd over seeds).")
    if len(ctl):
        tables.write_table(ctl, f"04_controls_{split}", best={},
                           caption=f"Control rows on the {title} (union labels; mean ± sd over seeds).")
    table2[split] = t
    display(Markdown(f"**{title}**\n\n" + tables.render_markdown(t) + "\n\n*references*\n\n"
                     + tables.render_markdown(refs, best={})
                     + ("\n\n*control*\n\n" + tables.render_markdown(ctl, best={}) if len(ctl) else "")))

# %% [markdown]
# Against SimFall's ground-truth labels on the evaluation world: what each encoder learned about the
# true contacts, free of the labeller's errors.

# %%
if "gt_union" in results["pharl"][seeds[0]]["best"]:
    t = tables.seed_table({m: results[m] for m in method_list + ref_list}, "world", "gt_union")
    tables.write_table(t, "04_table2_world_gt", midrule_before=[len(method_list)],
                       caption="Table 2 on the evaluation world against SimFall's ground truth (mean ± sd over seeds).")
    display(Markdown(tables.render_markdown(t)))

# %% [markdown]
# ## PHARL against each baseline: the paired difference
#
# Δ = PHARL − baseline (seed means), with the 95 % interval of a bootstrap over the test set's
# trajectories, one draw shared by every run of both methods (`pipeline.paired_table`). An interval that
# excludes 0 is a decisive difference at this scale. PHARL − `vanilla-var`, the control, is computed in
# the same bootstrap and kept in its own table and rows.

# %%
paired_all = pipeline.paired_table(cfg, "pharl", baselines + control_list, seeds)
paired = paired_all[paired_all.other.isin(baselines)].reset_index(drop=True)
paired_ctl = paired_all[paired_all.other.isin(control_list)].reset_index(drop=True)
tables.write_table(paired.rename(columns={"a_mean": "pharl", "b_mean": "baseline"}), "04_paired_pharl_vs_baselines",
                   best={}, caption="PHARL - baseline, paired trajectory bootstrap (95% interval).")
if len(paired_ctl):
    tables.write_table(paired_ctl.rename(columns={"a_mean": "pharl", "b_mean": "control"}), "04_paired_pharl_vs_controls",
                       best={}, caption="PHARL - control (vanilla-var: vanilla plus PHARL's variance term), paired trajectory bootstrap (95% interval).")
plots.show(plots.plot_paired_deltas(paired, ("spearman_rho", "poa_macro", "contact_auc", "fall_auc"),
                                    name="04_paired_deltas", title="PHARL − baseline (union labels)"))

# %%
key = paired_all[(paired_all.target == "union") & paired_all.metric.isin(["spearman_rho", "poa_macro", "contact_auc", "fall_auc"])]
verdict = key.assign(row=np.where(key.other.isin(control_list), "control", "baseline"),
                     decisive=np.where(key.lo > 0, "PHARL ahead", np.where(key.hi < 0, "other ahead", "—")))
verdict.pivot_table(index=["split", "row", "other"], columns="metric", values="decisive", aggfunc="first")

# %% [markdown]
# ## Does each baseline beat its own initial weights?
#
# Each baseline − `random` (the same encoder, untrained), the learning gate of notebook 03 for the rows
# of Table 2: Δρ and ΔPOA with the 95 % interval of the paired trajectory bootstrap on the evaluation
# world, against the pipeline's labels and SimFall's ground truth. A Δ below 0 means the objective moved
# the severity axis away from where the initial weights put it.

# %%
if "random" in ref_list:
    base_a, base_b = learning_gate.pairs(baselines + control_list + ["random"], head=(), versus=())
    base_rows = pipeline.paired_table(cfg, base_a, base_b, seeds, splits=("world",))
    base_gate = learning_gate.gate_table(base_rows)
    tables.write_table(base_gate, "04_baselines_vs_random", best={}, md_labels=learning_gate.MD_LABELS,
                       column_labels=learning_gate.TEX_LABELS,
                       caption="Each baseline - random (the untrained encoder) on the evaluation world (paired trajectory bootstrap, 95% interval).")
    display(Markdown(tables.render_markdown(base_gate, best={}, digits=3, column_labels=learning_gate.MD_LABELS)))

# %% [markdown]
# ## The paper's Table 2, beside ours
#
# The paper's numbers come from the four real datasets with GVHMR motion and 100 epochs at full width;
# ours from the profile named above. They are shown for direction, not for equality: which methods lead,
# and by how much.

# %%
ours = table2["world"].set_index("method")
theirs = paper_table2().set_index("method")
tables.write_table(paper_table2(), "04_paper_table2", caption="The paper's Table 2 (its published numbers).")
side = pd.DataFrame({"ρ (ours, world)": ours.spearman_rho, "ρ (paper)": theirs.spearman_rho,
                     "POA (ours, world)": ours.poa_macro, "POA (paper)": theirs.poa_macro}).reindex(method_list)
side.round(3)

# %% [markdown]
# ## Table 2 on the report world
#
# Everything above is on the development world, which the profile's choices were checked against while they
# were made (`docs/results.md` says what for). The reported Table 2 comes from the **report world**: a SimFall
# draw of the same size with its own generator seed, scored only under the config frozen in
# `freeze/report_world.toml`; every scoring appends a row to the committed access log
# (`freeze/report_world_access.csv`). A profile that is not frozen is refused, and this section says so.
# (`smoke` is never sealed: it draws a world of its own.)

# %%
report_methods = method_list + ref_list + control_list
try:
    rw = pipeline.report_world(cfg, "notebook 04: Table 2, references and control", report_methods, progress=False)
except pipeline.SealRefused as err:
    rw = None
    print(f"report world not scored: {err}")
if rw is not None:
    on_report = {m: {s: pipeline.evaluate_on_report(cfg, m, s, rw) for s in seeds} for m in report_methods}
    report_tables = {}
    for target, suffix in (("union", ""), ("gt_union", "_gt")):
        if target == "gt_union" and "gt_union" not in on_report["pharl"][seeds[0]]["best"]:
            continue
        t = tables.seed_table(on_report, "report", target)
        tables.write_table(t, f"04_table2_report{suffix}", midrule_before=[len(method_list)],
                           caption=f"Table 2 on the report world ({target} labels; mean ± sd over {len(seeds)} "
                                   "seeds; below the rule: references and control).")
        report_tables[target] = t
    pairs = [("pharl", m) for m in baselines + control_list + ["pharl-paper"]] + [("pharl-paper", "vanilla")]
    paired_report = pipeline.paired_table(cfg, [a for a, _ in pairs], [b for _, b in pairs], seeds, on=rw)
    tables.write_table(paired_report, "04_paired_report", best={},
                       caption="Paired trajectory bootstrap on the report world (95% intervals).")
    display(Markdown(tables.render_markdown(report_tables["union"])))
    rho_pairs = paired_report[paired_report.metric == "spearman_rho"]
    display(rho_pairs[["target", "method", "other", "delta", "lo", "hi"]].round(3))

# %% [markdown]
# ## Checks
#
# The notebook fails here if a table came out empty or with missing values.

# %%
for split, t in table2.items():
    assert list(t.method) == method_list, (split, list(t.method))
    assert np.isfinite(t[["spearman_rho", "poa_macro", "kendall_tau"]].to_numpy()).all(), split
assert set(paired.other) == set(baselines) and np.isfinite(paired.delta).all()
assert set(paired_ctl.other) == set(control_list) and np.isfinite(paired_ctl.delta).all()
if "random" in ref_list:
    assert set(base_gate.method) == set(baselines + control_list) and np.isfinite(base_gate.spearman_rho).all()
if rw is not None:
    assert np.isfinite(report_tables["union"][["spearman_rho"]].to_numpy()).all()
    assert len(rho_pairs) and np.isfinite(rho_pairs.delta).all()
print(f"notebook wall time {time.time() - t_start:.0f} s")
