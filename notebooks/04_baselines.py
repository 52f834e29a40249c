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
best_seeds = "0"         # seeds of the rows at each method's chosen cell (the Makefile's RUN_BEST_SEEDS)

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
best_seeds = [int(s) for s in str(best_seeds).split(",") if s.strip()]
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
no_encoder = ["box-geometry", "pose-reference"] if cfg.clips.crop == "person" else ["pose-reference"]
try:
    rw = pipeline.report_world(cfg, "notebook 04: Table 2, references and control", report_methods + no_encoder,
                               progress=False)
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
# ## Beyond the box: two references without an encoder
#
# How much of the ordering is already in the inputs before any pixel is encoded? Two small models, scored
# by the same protocol on the report world, no encoder:
# - **box geometry**: nine numbers per window from the person track's box (height, width, aspect, centre,
#   their change and the largest drop of the top; `pipeline/box_geometry.py`);
# - **pose**: a small network on the motion stage's 3D joints per window (pelvis and head height and speed,
#   trunk tilt, ...; `pipeline/pose_geometry.py`), trained on `union` of the training world's train split.
#
# The gap is each encoder's ρ minus the reference's (mean over seeds): above 0, the encoder orders the
# windows better than the crop's box, or than the pose the labels were simulated from.

# %%
ref_report = None
if rw is not None:
    refs_now = {"box geometry": pipeline.box_reference(cfg, on=rw)} if "box-geometry" in no_encoder else {}
    refs_now["pose"] = pipeline.pose_reference(cfg, on=rw)
    ref_report = pd.DataFrame([{"reference": name, "target": t, **by["report"]["metrics"]}
                               for name, r in refs_now.items() for t, by in r.items() if "metrics" in by.get("report", {})])
    tables.write_table(ref_report, "04_references_report", best={},
                       caption="References without an encoder on the report world: the person box's geometry and "
                               "a small model on the estimated 3D pose (same protocol).")
    gaps = []
    for target, t in report_tables.items():
        rho = t.set_index("method").spearman_rho
        for name in refs_now:
            ref_rho = ref_report[(ref_report.reference == name) & (ref_report.target == target)].spearman_rho
            gaps += [{"method": m, "target": target, "reference": name, "encoder ρ": rho[m],
                      "reference ρ": float(ref_rho.iloc[0]), "gap": rho[m] - float(ref_rho.iloc[0])}
                     for m in method_list + ["supervised"] + control_list if m in rho]
    gaps = pd.DataFrame(gaps)
    tables.write_table(gaps, "04_reference_gaps", best={},
                       caption="Each encoder's rho on the report world minus each reference's (mean over seeds).")
    display(ref_report[["reference", "target", "spearman_rho", "poa_macro", "contact_auc"]].round(3))
    display(gaps[gaps.target == "union"].pivot(index="method", columns="reference", values="gap")
            .reindex(method_list + ["supervised"] + control_list).round(3))

# %% [markdown]
# ## Table 2 with each method at its best
#
# The shared schedule above (lr 1e-3, cosine, 2 epochs in `cpu`) was chosen for PHARL. Here every tuned
# method trains at its own **chosen cell** of the tuning grid: lr {1e-4 (the paper's), 1e-3} × epochs {2, 6},
# and Barlow Twins also its D, B or λ, each method's cell the one with the highest mean ρ over 2 seeds on the
# *selection world*, never the development or report world (`python -m pharl_lib.studies.tuning`;
# every cell in `figures/04_tuning_grid.csv`, docs/studies.md). The chosen cells are declared in the freeze
# file as variants of the frozen profile (`python -m pharl_lib freeze --at-best`), so the report world may
# score them; each distinct cell opens it with its own access row. Scored on the report world, over the
# seeds `best_seeds`: one by default (seed 0), so that `make paper` keeps to its 90 minutes; the paired
# intervals below resample trajectories, not seeds. A profile the grid was not run on has no chosen cells
# and skips this section.

# %%
try:
    chosen = pipeline.chosen_overrides(profile=cfg.profile)
except ValueError as err:
    chosen = {}
    print(err)
tuned = [m for m in method_list + ["supervised"] + control_list if m in chosen] if best_seeds else []
if not tuned:
    print(f"no chosen cells for the {cfg.profile} profile: the tuning grid ran on another profile")
best_cfg = {m: pipeline.at_best(cfg, m, chosen) for m in tuned}
cells_shown = pd.DataFrame([{"method": m, "lr": c.train.lr, "epochs": c.train.epochs,
                             "settings": ", ".join(f"{k} {v}" for k, v in chosen[m]["train"].items()
                                                   if k not in ("lr", "epochs")) or "its own"}
                            for m, c in best_cfg.items()])
cells_shown

# %%
best_report = None
if tuned and rw is not None:
    try:
        rws = pipeline.report_worlds(best_cfg, "notebook 04: Table 2 with each method at its chosen cell", progress=False)
    except pipeline.SealRefused as err:
        rws = None
        print(f"report world not scored at the chosen cells: {err}")
    if rws is not None:
        on_best = {m: {s: pipeline.evaluate_on_report(best_cfg[m], m, s, rws[m]) for s in best_seeds} for m in tuned}
        best_report = {}
        for target, suffix in (("union", ""), ("gt_union", "_gt")):
            if target not in report_tables:
                continue
            t = tables.seed_table(on_best, "report", target)
            tables.write_table(t, f"04_table2_report_best{suffix}",
                               midrule_before=[len([m for m in tuned if m in method_list])],
                               caption=f"Table 2 on the report world, each method at its chosen cell of the tuning "
                                       f"grid ({target} labels; mean ± sd over {len(best_seeds)} seed(s); below the rule: "
                                       "supervised and the control).")
            best_report[target] = t
        # PHARL - each baseline (and the control, and the paper's PHARL), and the paper's PHARL - vanilla, all at
        # their chosen cells; then each tuned baseline - random, its own initial weights
        a_b = ([("pharl", m) for m in baselines + control_list + ["pharl-paper"] if m in tuned]
               + [("pharl-paper", "vanilla")] + [(m, "random") for m in baselines + control_list if m in tuned])
        a_b = [(a, b) for a, b in a_b if a in tuned and (b in tuned or b == "random")]
        paired_best = pipeline.paired_table(cfg, [a for a, _ in a_b], [b for _, b in a_b], best_seeds,
                                            on={**rws, "random": rw}, configs=best_cfg)
        tables.write_table(paired_best, "04_paired_report_best", best={},
                           caption="Paired trajectory bootstrap on the report world, each method at its chosen cell "
                                   "(random: the untrained encoder; 95% intervals).")
        display(Markdown(tables.render_markdown(best_report["union"])))

# %% [markdown]
# The two schedules side by side (ρ on the report world against `union`, mean over the same seeds
# `best_seeds`, so a method whose chosen cell is the shared one shows the same number twice), and the paired
# differences that decide the comparison: PHARL against each tuned baseline, the paper's PHARL against
# `vanilla`, and each tuned baseline against its own initial weights.

# %%
if best_report is not None:
    same_seeds = {m: {s: pipeline.evaluate_on_report(cfg, m, s, rw) for s in best_seeds} for m in tuned}   # cached
    shared_rho = tables.seed_table(same_seeds, "report", "union").set_index("method").spearman_rho
    best_rho = best_report["union"].set_index("method").spearman_rho
    both = pd.DataFrame({"ρ, shared schedule": shared_rho.reindex(tuned), "ρ, at its chosen cell": best_rho.reindex(tuned)})
    both["cell"] = [f"lr {best_cfg[m].train.lr:g}, {best_cfg[m].train.epochs} epochs" for m in tuned]
    display(both.round(3))
    decide = paired_best[paired_best.metric == "spearman_rho"][["target", "method", "other", "delta", "lo", "hi"]]
    display(decide.round(3))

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
if ref_report is not None:
    assert len(ref_report) and np.isfinite(gaps.gap).all()
if best_report is not None:
    assert list(best_report["union"].method) == tuned and np.isfinite(best_report["union"].spearman_rho).all()
    assert np.isfinite(paired_best.delta).all()
print(f"notebook wall time {time.time() - t_start:.0f} s")
