# ---
# jupyter:
#   kernelspec:
#     display_name: Python 3
#     language: python
#     name: python3
# ---

# %% [markdown]
# # 06 · Representation analysis (paper Figures 1-4)
#
# The paper's representation figures (§4.6), from the runs that notebooks 03 and 04 trained:
#
# - **Figure 2**: the density of each class along the post-hoc severity axis, the unit vector from the
#   train-split Supported centroid to the Head centroid (Eq. 8);
# - **Figure 3**: each class's mean score on that axis, with bootstrap intervals;
# - **Figure 4**: cross-video neighbourhood consistency: a class-balanced database, cosine neighbours with the
#   query's own video excluded, k = 10, the share of neighbours of the query's class;
# - a 2-D projection of the embeddings, for illustration only;
# - **Figure 1**, the pipeline, drawn from one trajectory's stored stage outputs, with the trained encoder's
#   score for each window at the bottom.
#
# The axis and every score are computed after training and never feed back into it. All numbers are on the
# evaluation world against the pipeline's `union` labels unless a cell says otherwise.

# %% tags=["parameters"]
profile = "cpu"          # smoke | cpu | paper (PHARL_PROFILE overrides)
datasets = "simfall"     # comma-separated: simfall,le2i,urfd,caucafall,gmdcsa24
methods = "vanilla,hnm,bt,simsiam,cd,mgc,pharl"   # the paper's Table 2 rows, PHARL last
seeds = ""               # comma-separated seeds; empty: the profile's (train.seeds)
n_strongest = 2          # baselines drawn beside PHARL in Figures 2 and 3 (highest world rho)
tsne_per_class = 400     # windows per class in the 2-D projection

# %%
import time

import numpy as np
import pandas as pd
from IPython.display import Markdown, display

from pharl_lib import load_config, pipeline
from pharl_lib.evaluation import plots, tables
from pharl_lib.outcomes import CLASS_NAMES
from pharl_lib.provenance import run_note
from pharl_lib.seeding import rng

t_start = time.time()
cfg = load_config(profile, {"data": {"datasets": [d for d in datasets.split(",") if d]}})
run_note(cfg);
method_list = [m for m in methods.split(",") if m]
seeds = [int(s) for s in str(seeds).split(",") if s.strip()] or list(cfg.train.seeds)
results = {m: {s: pipeline.train(cfg, m, s, progress=False) for s in seeds} for m in method_list}
rho = tables.seed_table(results, "world").set_index("method").spearman_rho
strongest = [m for m in rho.drop("pharl").sort_values(ascending=False).index[:n_strongest]]
shown = ["pharl"] + strongest + (["vanilla"] if "vanilla" not in strongest and "vanilla" in method_list else [])
print("world ρ (mean over seeds):", rho.round(3).to_dict(), "| drawn beside PHARL:", shown[1:])

# %% [markdown]
# ## Figure 2: class densities along the severity axis
#
# One panel per method, first seed. The paper's claim is a staircase: Trunk and Head shifted right of
# Supported, Head furthest.

# %%
s0 = seeds[0]
scores = {m: pipeline.run_scores(cfg, m, [s0], "world", "union")[0] for m in shown}
with plots.paper_style():
    fig, axes = plots.plt.subplots(1, len(shown), figsize=(3.0 * len(shown), 2.3), squeeze=False)
for ax, m in zip(axes[0], shown):
    plots.plot_severity_kde(scores[m].s, scores[m].y, ax=ax, title=f"{m} (seed {s0})")
fig.tight_layout(); plots.save_figure(fig, "06_fig2_severity_kde"); plots.show(fig)

# %% [markdown]
# ## Figure 3: category means along the axis
#
# The mean score per class with its 95 % trajectory-bootstrap interval (first seed), and below it, for every
# method and seed, whether the means keep the physical order Head ≻ Trunk ≻ Supported and the Head −
# Supported margin.

# %%
plots.show(plots.plot_category_means({m: results[m][s0]["best"]["union"]["world"]["category_means"] for m in shown},
                                     name="06_fig3_category_means", title=f"category means, evaluation world (seed {s0})"))
rows = []
for m in method_list:
    for s in seeds:
        cm = results[m][s]["best"]["union"]["world"]["category_means"]
        mu = [cm[c]["mean"] for c in CLASS_NAMES]
        rows.append({"method": m, "seed": s, "ordered": mu[2] > mu[1] > mu[0], "Head - Supported": mu[2] - mu[0],
                     "Trunk - Supported": mu[1] - mu[0]})
order = (pd.DataFrame(rows).groupby("method", sort=False)
         .agg(ordered_seeds=("ordered", "sum"), seeds=("seed", "size"),
              head_margin=("Head - Supported", "mean"), trunk_margin=("Trunk - Supported", "mean")).reset_index())
tables.write_table(order, "06_category_order", best={},
                   caption="Head > Trunk > Supported along the severity axis: seeds that keep the order, mean margins.")
order.round(3)

# %% [markdown]
# ## Figure 4: cross-video neighbourhood consistency
#
# Diagonal of the row-normalised k-NN matrix (k = 10; same-video neighbours excluded; class-balanced
# database), mean over seeds, on the evaluation world and on the in-split test set. A balanced database puts
# chance at 1/3 (dotted).

# %%
def knn_mean(m, split):
    ks = [results[m][s]["best"]["union"][split]["knn"] for s in seeds]
    diag = {c: [k["diagonal"][c] for k in ks if c in k["diagonal"]] for c in CLASS_NAMES}   # a class absent
    return {"k": ks[0]["k"], "diagonal": {c: float(np.mean(v)) if v else float("nan") for c, v in diag.items()}}


knn_seed_mean = {(m, split): knn_mean(m, split) for m in method_list for split in ("world", "test")}


with plots.paper_style():
    fig, axes = plots.plt.subplots(1, 2, figsize=(7.6, 2.6), sharey=True)
for ax, split in zip(axes, ("world", "test")):
    plots.plot_knn_consistency({m: knn_seed_mean[m, split] for m in method_list}, ax=ax, title=split)
axes[1].get_legend().remove()
fig.tight_layout(); plots.save_figure(fig, "06_fig4_knn_consistency"); plots.show(fig)
knn = pd.DataFrame([{"method": m, "split": split, **{f"{c}@{c}": knn_seed_mean[m, split]["diagonal"][c] for c in CLASS_NAMES},
                     "mean diagonal": float(np.mean([results[m][s]["best"]["union"][split]["knn"]["mean_diagonal"]
                                                     for s in seeds]))}
                    for split in ("world", "test") for m in method_list])
tables.write_table(knn, "06_knn_consistency", caption="Cross-video k-NN diagonal consistency (k=10), mean over seeds.")
knn.pivot_table(index="method", columns="split", values="mean diagonal", sort=False).round(3)

# %% [markdown]
# ## A 2-D projection (illustrative)
#
# t-SNE of evaluation-world embeddings, a class-balanced subsample, PHARL beside vanilla InfoNCE. t-SNE keeps
# neighbourhoods, not distances or the axis: read it for clustering only; the numbers above are the evidence.

# %%
from sklearn.manifold import TSNE

pair = ["pharl"] + (["vanilla"] if "vanilla" in method_list else strongest[:1])
with plots.paper_style():
    fig, axes = plots.plt.subplots(1, len(pair), figsize=(3.4 * len(pair), 3.0), squeeze=False)
for ax, m in zip(axes[0], pair):
    sc = scores.get(m) or pipeline.run_scores(cfg, m, [s0], "world", "union")[0]
    g = rng(cfg.evaluation.seed, "tsne")
    pick = np.concatenate([g.permutation(np.flatnonzero(sc.y == c))[:tsne_per_class] for c in range(3)])
    xy = TSNE(2, perplexity=min(30.0, (len(pick) - 1) / 3), init="pca",
              random_state=cfg.evaluation.seed).fit_transform(sc.emb[pick])
    with plots.paper_style():
        for c, cname in enumerate(CLASS_NAMES):
            k = sc.y[pick] == c
            ax.scatter(xy[k, 0], xy[k, 1], s=4, alpha=0.6, color=plots.CLASS_COLORS[cname], label=cname)
        ax.set_xticks([]); ax.set_yticks([])
        ax.set_title(f"{m} (seed {s0}), illustrative")
axes[0][0].legend(markerscale=3)
fig.tight_layout(); plots.save_figure(fig, "06_tsne_illustrative"); plots.show(fig)

# %% [markdown]
# ## Figure 1: the pipeline, from stored artifacts
#
# One test-split fall through every stage (video, the humanoid retargeted to the motion the labeller saw,
# its simulated contacts and window labels, SimFall's ground truth) and, at the bottom, each window's score
# on the severity axis of PHARL's first seed.

# %%
test_scores = pipeline.run_scores(cfg, "pharl", [s0], "test", "union")[0]
panels = pipeline.trajectory_panels(cfg)
info = panels["info"]
plots.show(plots.pipeline_figure(panels, scores=dict(zip(test_scores.window_id, test_scores.s)),
                                 score_title=f"4 · PHARL encoder (seed {s0}): each window's score on the severity axis",
                                 name="06_fig1_pipeline"))
print({k: (round(v, 2) if isinstance(v, float) else v) for k, v in info.items()})

# %% [markdown]
# ## Checks
#
# The notebook fails here if a table came out empty or with missing values.

# %%
assert list(order.method) == method_list and (order.seeds == len(seeds)).all()
assert np.isfinite(order[["head_margin", "trunk_margin"]].to_numpy()).all()
assert len(knn) == 2 * len(method_list) and np.isfinite(knn["mean diagonal"]).all()
assert info["traj_id"] in set(test_scores.traj)
print(f"notebook wall time {time.time() - t_start:.0f} s")
