# ---
# jupyter:
#   kernelspec:
#     display_name: Python 3
#     language: python
#     name: python3
# ---

# %% [markdown]
# # 03 · Training PHARL and the evaluation suite
#
# This notebook trains the PHARL encoder (paper §3.3, Eq. 3-7: the masked trajectory loss, the
# exact-class physics loss and the variance term) on the benchmark's windows, and judges it only post
# hoc with the seven metrics of §4.2. Beside it, the same encoder trained with $\mathcal{L}_{motion}$
# alone (`vanilla`: no mask, no physics term, plain sampler), the paper's physics-free baseline with the
# same architecture. Runs are cached under `artifacts/runs/`, so re-running the notebook only re-reads them.

# %% tags=["parameters"]
profile = "cpu"          # smoke | cpu | paper (PHARL_PROFILE overrides)
datasets = "simfall"     # comma-separated: simfall,le2i,urfd,caucafall,gmdcsa24
methods = "pharl,vanilla"   # methods to train and compare

# %%
import pandas as pd
from IPython.display import Markdown, display

from pharl_lib import load_config, pipeline
from pharl_lib.provenance import run_note

cfg = load_config(profile, {"data": {"datasets": [d for d in datasets.split(",") if d]}})
run_note(cfg);
from pharl_lib.evaluation import plots, tables
from pharl_lib.evaluation.metrics import METRICS, METRIC_LABELS
from pharl_lib.outcomes import CLASS_NAMES

method_list = [m for m in methods.split(",") if m]
seeds = list(cfg.train.seeds)
mode = cfg.train.label_mode

# %% [markdown]
# ## Training data: windows and their physics labels
#
# The encoder sees only RGB clips; the physics labels (mode `union`, paper §3.4) shape which windows are
# positives and which negatives are masked. Counts of windows per split and class:

# %%
lab = pipeline.labels(cfg)
pd.crosstab(lab["split"], lab[mode].map(dict(enumerate(CLASS_NAMES)))).reindex(["train", "val", "test"])

# %% [markdown]
# ## Train
#
# One run per method and seed (AdamW at 1e-4, the profile's epochs; best checkpoint by validation loss
# and the final one are both kept).

# %%
results = {m: {s: pipeline.train(cfg, m, s, progress=False) for s in seeds} for m in method_list}
pd.DataFrame([{"method": m, "seed": s, "epochs": r["train"].get("epochs_done", r["train"].get("epochs")),
               "best epoch": r["train"].get("best_epoch"), "minutes": round(r["seconds"] / 60, 1)}
              for m, rs in results.items() for s, r in rs.items()])

# %% [markdown]
# ## Loss terms and validation loss per epoch
#
# PHARL, first seed. Left: the training objective and its terms; right: validation loss (bank frozen,
# full $\lambda_{phys}$), which selects the best checkpoint.

# %%
plots.plot_loss_curves(pipeline.run_dir(cfg, method_list[0], seeds[0]) / "log.jsonl", name="03_loss_curves");

# %% [markdown]
# ## The seven metrics on the test split
#
# Mean ± standard deviation over seeds, for the best-by-validation and the final checkpoint. Spearman ρ
# and POA (macro, exact over all cross-class pairs) are the paper's primary evidence of zero-shot
# ordinality; the probes are logistic regressions fitted on train-split embeddings.

# %%
rows = []
for ckpt in ("best", "final"):
    for m, rs in results.items():
        for s, r in rs.items():
            rows.append({"method": f"{m} ({ckpt})", **{k: r[ckpt]["test"]["metrics"][k] for k in METRICS}})
summary = tables.aggregate_seeds(pd.DataFrame(rows))
tables.write_table(summary, "03_pharl_vs_motion", caption="PHARL against L_motion alone (test split, mean ± sd over seeds).")
display(Markdown(tables.render_markdown(summary)))

# %% [markdown]
# ### Bootstrap intervals
#
# First seed, best checkpoint: 95 % percentile intervals from resampling test trajectories (the axis and
# the probes stay fixed).

# %%
ci = tables.results_table({m: results[m][seeds[0]]["best"]["test"] for m in method_list}, with_ci=True)
tables.write_table(ci, "03_pharl_vs_motion_ci", caption="Test metrics with trajectory-bootstrap 95% intervals (seed 0, best checkpoint).")
display(Markdown(tables.render_markdown(ci)))

# %% [markdown]
# ### Generalisation or memorisation?
#
# A trajectory-contrastive encoder can satisfy its loss by recognising each trajectory (room, camera,
# actor) rather than the body's motion. Two diagnostics: the share of windows whose nearest neighbour in
# the embedding comes from their own trajectory, and the probes' AUC on the train split they were fitted
# on against the test split.

# %%
diag = pd.DataFrame([{
    "method": m, "seed": s,
    "same-trajectory nearest neighbour": r["best"]["same_trajectory_nn"],
    "contact AUC train": r["best"]["train"]["metrics"]["contact_auc"],
    "contact AUC test": r["best"]["test"]["metrics"]["contact_auc"],
    "fall AUC train": r["best"]["train"]["metrics"]["fall_auc"],
    "fall AUC test": r["best"]["test"]["metrics"]["fall_auc"],
    "Spearman train": r["best"]["train"]["metrics"]["spearman_rho"],
    "Spearman test": r["best"]["test"]["metrics"]["spearman_rho"]} for m, rs in results.items() for s, r in rs.items()])
tables.write_table(diag.groupby("method", sort=False).mean(numeric_only=True).drop(columns="seed").reset_index(),
                   "03_memorisation", best={}, caption="Memorisation diagnostics (best checkpoint, mean over seeds).")
diag.groupby("method", sort=False).mean(numeric_only=True).drop(columns="seed").round(3)

# %% [markdown]
# ## Category means along the severity axis
#
# The axis runs from the train-split Supported centroid to the Head centroid (Eq. 8). The paper's claim is
# an ordering Head ≻ Trunk ≻ Supported of the test-split class means.

# %%
means = {m: results[m][seeds[0]]["best"]["test"]["category_means"] for m in method_list}
plots.plot_category_means(means, name="03_category_means")
for m, cm in means.items():
    mu = [cm.get(c, {}).get("mean", float("nan")) for c in CLASS_NAMES]
    print(f"{m:10s} " + "  ".join(f"{c} {v:+.3f}" for c, v in zip(CLASS_NAMES, mu))
          + f"   Head > Trunk > Supported: {mu[2] > mu[1] > mu[0]}")
