# ---
# jupyter:
#   kernelspec:
#     display_name: Python 3
#     language: python
#     name: python3
# ---

# %% [markdown]
# # 05 · Ablations (paper Table 3)
#
# Which parts of PHARL carry its effect (paper §4.5)? Each row changes one thing in the full recipe and
# keeps the encoder, clips, splits, sampler, views, mask and variance term:
#
# | row | run | what changes |
# |---|---|---|
# | no denoising | `pharl-trajectory` | every window inherits its trajectory's label (window and continuation sources, no temporal alignment) |
# | binary grouping | `pharl-binary` | Head and Trunk are one class in the physics positives |
# | continuation only | `pharl-continuation` | labels from the continuation simulations alone |
# | window only | `pharl-window` | labels from the in-window contacts alone |
# | full PHARL | `pharl` | `union` labels, exact classes |
#
# Every run, whatever labels it trained on, is scored against the same fixed targets: the full pipeline's
# `union` labels and, on SimFall, the generator's ground truth `gt_union` (`pipeline.EVAL_TARGETS`). So the
# rows are comparable: no ablation is graded on its own labels.

# %% tags=["parameters"]
profile = "cpu"          # smoke | cpu | paper (PHARL_PROFILE overrides)
datasets = "simfall"     # comma-separated: simfall,le2i,urfd,caucafall,gmdcsa24
seeds = ""               # comma-separated seeds; empty: the profile's (train.seeds)

# %%
import time

import numpy as np
import pandas as pd
from IPython.display import Markdown, display

from pharl_lib import load_config, pipeline
from pharl_lib.evaluation import plots, tables
from pharl_lib.evaluation.paper_tables import TABLE3_METHODS, direction_check, paper_deltas, paper_table3
from pharl_lib.learning.methods import get_method
from pharl_lib.provenance import run_note

t_start = time.time()
cfg = load_config(profile, {"data": {"datasets": [d for d in datasets.split(",") if d]}})
run_note(cfg);
seeds = [int(s) for s in str(seeds).split(",") if s.strip()] or list(cfg.train.seeds)
variants = list(TABLE3_METHODS)                     # Table 3's row order, full PHARL last
ablations = [v for v in variants if v != "full PHARL"]

# %% [markdown]
# ## Train and evaluate every variant, every seed
#
# Cached: only what is missing is trained (`make runs` fills the cache on both cores). How the labels of
# each training source differ from the `union` target on the training split, and what each run cost:

# %%
results = {v: {s: pipeline.train(cfg, TABLE3_METHODS[v], s, progress=False) for s in seeds} for v in variants}
lab = pipeline.labels(cfg, progress=False)
train_split = lab[lab.split == "train"]
label_cols = {v: get_method(m).label_column(cfg.train) for v, m in TABLE3_METHODS.items()}
sources = pd.DataFrame([{"variant": v, "trains on": c,
                         "agrees with union": float((train_split[c] == train_split.union).mean()),
                         "contact windows": float((train_split[c] > 0).mean()),
                         "train s (median)": float(np.median([pipeline.train_seconds(r) for r in results[v].values()]))}
                        for v, c in label_cols.items()])
sources.round(3)

# %% [markdown]
# ## Table 3 on the evaluation world and on the in-split test set
#
# Mean ± sd over seeds, best checkpoint, scored against `union`. Bold is the best row and underlined the
# second, as in the paper.

# %%
table3 = {}
for split, title in (("world", "evaluation world"), ("test", "in-split test set")):
    t = tables.seed_table(results, split).rename(columns={"method": "variant"})
    tables.write_table(t, f"05_table3_{split}",
                       caption=f"Table 3 on the {title} (scored against union labels; mean ± sd over {len(seeds)} seeds).")
    table3[split] = t
    display(Markdown(f"**{title}**\n\n" + tables.render_markdown(t)))

# %% [markdown]
# Against SimFall's ground truth on the evaluation world: what each variant learned about the true
# contacts, free of the labeller's errors.

# %%
if "gt_union" in results["full PHARL"][seeds[0]]["best"]:
    t = tables.seed_table(results, "world", "gt_union").rename(columns={"method": "variant"})
    tables.write_table(t, "05_table3_world_gt",
                       caption="Table 3 on the evaluation world against SimFall's ground truth (mean ± sd over seeds).")
    display(Markdown(tables.render_markdown(t)))

# %% [markdown]
# ## Each ablation against full PHARL: the paired difference
#
# Δ = variant − full PHARL (seed means), with the 95 % interval of a bootstrap over the test set's
# trajectories shared by every run of both (`pipeline.paired_table`). A negative Δ on ρ means the removed
# part helped; an interval that excludes 0 is decisive at this scale.

# %%
paired = pipeline.paired_table(cfg, [TABLE3_METHODS[v] for v in ablations], ["pharl"] * len(ablations), seeds)
paired.insert(0, "variant", paired.method.map({TABLE3_METHODS[v]: v for v in ablations}))
paired = (paired.drop(columns=["method", "other"])
          .sort_values("variant", key=lambda v: v.map(ablations.index), kind="stable").reset_index(drop=True))
tables.write_table(paired.rename(columns={"a_mean": "variant_mean", "b_mean": "full_mean"}), "05_paired_vs_full",
                   best={}, caption="Ablation - full PHARL, paired trajectory bootstrap (95% interval).")
plots.show(plots.plot_paired_deltas(paired.rename(columns={"variant": "other"}),
                                    ("spearman_rho", "poa_macro", "contact_auc", "contact_ap"),
                                    name="05_paired_deltas", title="ablation − full PHARL (union labels)"))

# %% [markdown]
# ## Does the paper's direction hold here?
#
# For each ablation and metric, the sign of the paper's own Table 3 difference (variant − full) against our
# paired interval on the evaluation world (`union`): **holds** when our interval excludes 0 on the paper's
# side, **reversed** when it excludes 0 on the other side, **undecided** when it covers 0.

# %%
ours = paired[(paired.split == "world") & (paired.target == "union")]
check = direction_check(ours, paper_deltas(paper_table3(), "variant", "full PHARL"), "variant")
check = check[check.metric.isin(["spearman_rho", "poa_macro", "contact_ap", "contact_auc", "kendall_tau"])]
tables.write_table(check[["variant", "metric", "paper_delta", "delta", "lo", "hi", "verdict"]], "05_direction_check",
                   best={}, caption="The paper's Table 3 direction (variant - full) against our paired 95% interval.")
check.pivot_table(index="variant", columns="metric", values="verdict", aggfunc="first").reindex(ablations)

# %% [markdown]
# ## The paper's Table 3, beside ours
#
# The paper's numbers come from the four real datasets with GVHMR motion and 100 epochs at full width; ours
# from the profile named above. Compare directions, not values.

# %%
tables.write_table(paper_table3(), "05_paper_table3", caption="The paper's Table 3 (its published numbers).")
ours_w = table3["world"].set_index("variant")
theirs = paper_table3().set_index("variant")
pd.DataFrame({"ρ (ours, world)": ours_w.spearman_rho, "ρ (paper)": theirs.spearman_rho,
              "contact AP (ours, world)": ours_w.contact_ap, "contact AP (paper)": theirs.contact_ap}).reindex(variants).round(3)

# %% [markdown]
# ## Checks
#
# The notebook fails here if a table came out empty or with missing values.

# %%
for split, t in table3.items():
    assert list(t.variant) == variants, (split, list(t.variant))
    assert np.isfinite(t[["spearman_rho", "poa_macro", "kendall_tau"]].to_numpy()).all(), split
assert set(paired.variant) == set(ablations) and np.isfinite(paired.delta).all()
assert set(check.verdict) <= {"holds", "reversed", "undecided"} and len(check) == 5 * len(ablations)
print(f"notebook wall time {time.time() - t_start:.0f} s")
