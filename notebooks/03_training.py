# ---
# jupyter:
#   kernelspec:
#     display_name: Python 3
#     language: python
#     name: python3
# ---

# %% [markdown]
# # 03 · Training PHARL, and evidence that can decide
#
# This notebook trains the PHARL encoder (paper §3.3, Eq. 3-7) and the same encoder with
# $\mathcal{L}_{motion}$ alone (`vanilla`, the paper's physics-free baseline), and scores both only post
# hoc with the seven metrics of §4.2. Three reference rows bound the scale: `random` (the untrained
# encoder), `supervised` (cross-entropy on the physics labels) and `pharl-gt` (PHARL on SimFall's
# ground-truth labels). One control row, `vanilla-var`, is `vanilla` plus PHARL's variance term: PHARL −
# `vanilla-var` is what the physics adds, `vanilla-var` − `vanilla` what the variance term adds.
#
# Every run is scored against one fixed target, the pipeline's `union` labels (and, on SimFall, the
# generator's `gt_union`), on two test sets: the in-split test trajectories, and an **evaluation world**,
# a second, larger SimFall draw with its own generator seed, rooms, camera mounts and actors that no
# training or setting choice ever saw. Methods are compared by a bootstrap over trajectories of their
# paired difference on the same windows. Runs are cached under `artifacts/runs/`.

# %% tags=["parameters"]
profile = "cpu"          # smoke | cpu | paper (PHARL_PROFILE overrides)
datasets = "simfall"     # comma-separated: simfall,le2i,urfd,caucafall,gmdcsa24
methods = "pharl,vanilla"                     # the compared methods
references = "random,supervised,pharl-gt"     # reference rows, kept apart in every table
controls = "vanilla-var"                      # control rows, kept apart below the references
seeds = ""               # comma-separated seeds; empty: the profile's (train.seeds)

# %%
import pandas as pd
from IPython.display import Markdown, display

from pharl_lib import load_config, pipeline, paths
from pharl_lib.provenance import run_note

cfg = load_config(profile, {"data": {"datasets": [d for d in datasets.split(",") if d]}})
run_note(cfg);
from pharl_lib.evaluation import gate as learning_gate
from pharl_lib.evaluation import plots, tables
from pharl_lib.evaluation.protocol import probe_sensitivity
from pharl_lib.outcomes import CLASS_NAMES

method_list = [m for m in methods.split(",") if m]
ref_list = [m for m in references.split(",") if m and ("simfall" in cfg.data.datasets or m != "pharl-gt")]
control_list = [m for m in controls.split(",") if m]
seeds = [int(s) for s in str(seeds).split(",") if s.strip()] or list(cfg.train.seeds)

# %% [markdown]
# ## Two test sets
#
# The training world's windows (with its in-split test trajectories) and the evaluation world, labelled
# by the same pipeline. Windows per split and `union` class:

# %%
lab = pipeline.labels(cfg)
wcfg, wlab, _ = pipeline.eval_world(cfg)
both = pd.concat([lab, wlab])
counts = pd.crosstab(both["split"], both["union"].map(dict(enumerate(CLASS_NAMES)))).reindex(["train", "val", "test", "world"])
counts.insert(0, "trajectories", both.groupby("split").traj_id.nunique().reindex(counts.index))
counts

# %% [markdown]
# ## The input: person-centred clips from the video alone
#
# In a full 64×48 frame the person is 10-20 px tall, and 99 % of windows had their nearest neighbour in
# their own trajectory: the encoder learned rooms and cameras. With `clips.crop = "person"` every window
# is cut around the person, found by background subtraction (all four public datasets film with static
# cameras; `pharl_lib/data/person_box.py`), so the same preprocessing runs on real videos. Below: how
# well that track matches SimFall's ground-truth boxes (projected joints) on the evaluation world.

# %%
from pharl_lib.simfall.generate import simfall_root
from pharl_lib.data.person_box import track_iou_table

if cfg.clips.crop == "person" and "simfall" in cfg.data.datasets:
    widx = pipeline.benchmark(wcfg, progress=False)
    iou = track_iou_table(widx, paths.stage_dir("clips", pipeline.clips_key(wcfg, widx)) / "boxes",
                          simfall_root(wcfg) / "joints")
    per_domain = iou.groupby("domain")[["iou_median", "iou_q10", "found"]].median()
    per_domain.loc["all"] = iou[["iou_median", "iou_q10", "found"]].median()
    tables.write_table(per_domain.reset_index(), "03_person_track_iou", best={},
                       caption="Person track against ground-truth boxes (evaluation world; medians over trajectories).")
    display(per_domain.round(3))

# %% [markdown]
# ## What makes the representation carry physics: the lever study
#
# One lever at a time against the study's starting point (64×48 clips, 8 frames per window, 10 epochs,
# width 1/4), PHARL (and `vanilla` where a lever changes what both see), seed 0, scored on a **selection
# world** (SimFall seed 2000) that is neither the training world nor the evaluation world, so the choice
# cannot flatter the reported numbers. `same_traj_nn` is the share of windows whose nearest neighbour lies
# in their own trajectory (lower: less memorisation); `var_hinge_last` the variance term's value in the
# last epoch. The *cost* levers ask what the 90-minute `make paper` can afford for its 42 runs: a person
# crop with 4 frames per window and 5 epochs kept PHARL's ρ within seed noise of the chosen variance-term
# row (0.143 here, 0.178 for seed 1, against 0.152) in 120 s of training instead of 1021 s, where halving
# the width instead lost it (0.123, then −0.011 for seed 1). The last row came after them: views whose
# random crop keeps the body's aspect ratio and nearly its size (`train.augment=posture`) gave PHARL 0.221
# and 0.290 for seeds 0 and 1 (against 0.143 and 0.178 with the default views) and put it ahead of
# `vanilla` (0.195 and 0.190) in both. The default views stretch the crop by up to 4/3 and cut it to 40 %
# of its area, which teaches invariance to exactly the width and height of the body that separate a
# standing person from one on the floor. Person crop, 4 frames, 5 epochs and posture views together are
# the `cpu` profile. The study is expensive, so `make paper` shows the
# committed table; `make levers` re-runs it (`pharl_lib/studies/levers.py`, `--seed 1` for the second seed).

# %%
lever_csv = paths.figures_dir() / "03_lever_study.csv"
if lever_csv.exists():
    lever = pd.read_csv(lever_csv)
    display(lever[["lever", "variant", "method", "spearman_rho", "poa_macro", "rho_gt", "same_traj_nn",
                   "ordered", "var_hinge_last", "train_s"]].round(3))

# %% [markdown]
# ## What makes the encoders learn: the learning study
#
# On the paper-size training world (550 trajectories, 438 / 56 / 56), one lever at a time from the old
# `cpu` schedule (lr 1e-4, constant, 2 epochs), scored on the 300-trajectory selection world (seed 2000),
# seed 0 and, for the rows that decided, seed 1. `rho_final` scores the last epoch's weights beside the
# minimum-validation-loss checkpoint (`rho`); `phys_last` / `phys_chance` are the physics term's last-epoch
# value and its chance value for the same batches. The first three stages chose lr 1e-3 with a 10 % warm-up
# and cosine decay, tau_p 0.1, the last epoch's weights and two epochs. With them the contrastive methods
# still sat near their initial weights while `supervised` gained from every lever. Time-limited trajectory
# positives (a documented deviation) took `vanilla` below zero and were not adopted. Stage 4 (augmentation,
# motion temperature, bank size, lambda_var, tau_p 0.05) found nothing better.
#
# Stage 5 found the lever. L_physics alone with the paper's Trunk/Head anchors scores 0.087, but with *every*
# labelled window an anchor (`train.phys_anchors=all`, so Supported windows are placed by the physics labels
# too; a documented deviation) it scores 0.306 and 0.358, about `supervised`. Beside the motion term rho rises
# with lambda_phys, so `cpu` trains every anchor at lambda_phys 25 without warm-up (0.266, 0.349 and 0.395 for
# seeds 0-2; lambda_phys 100 gives 0.306, 0.358 and 0.373, level with it). The `paper` profile keeps Eq. 6's
# anchors.
#
# Stage 6 is a negative result: the six baselines stay below the untrained encoder (0.161) on the `cpu`
# schedule (0.03-0.13), with a tenth of the lr (0.06-0.10), with the usual random resized crop (0.02-0.14) or
# strong augmentation (0.02-0.12), and read out before the projection head (0.06-0.13, against the untrained
# encoder's 0.175 there). With three times the steps five of them fall further; only `simsiam` ends above its
# initial weights (0.194 and 0.183 for seeds 0 and 1, against 0.161 and 0.148). `make learning` re-runs the
# study (`pharl_lib/studies/learning.py`).

# %%
study_csv = paths.figures_dir() / "03_learning_study.csv"
if study_csv.exists():
    study = pd.read_csv(study_csv)
    display(study[["lever", "variant", "method", "seed", "status", "rho", "rho_gt", "rho_final", "rho_gt_final",
                   "best_epoch", "phys_last", "phys_chance", "train_s"]].round(3))

# %% [markdown]
# ## Train every method and reference, three seeds
#
# AdamW at the profile's lr and schedule for its epochs; the `cpu` profile scores the last epoch's weights,
# the `paper` profile the checkpoint with the lowest validation loss. `random` is not trained. Training seconds are the sum of the epochs' times, so a run resumed
# after a kill counts each epoch once; `make runs` fills this cache with two single-thread processes.

# %%
all_methods = method_list + ref_list + control_list
results = {m: {s: pipeline.train(cfg, m, s, progress=False) for s in seeds} for m in all_methods}
cost = pd.DataFrame([{"method": m, "seed": s, "best epoch": r["train"].get("best_epoch"),
                      "train s": round(pipeline.train_seconds(r)),
                      "evaluate s": round(r["seconds"]["evaluate"])}
                     for m, rs in results.items() for s, r in rs.items()])
cost.groupby("method", sort=False)[["train s", "evaluate s"]].median()

# %% [markdown]
# ## The learning gate: does training beat the initial weights?
#
# Each trained encoder − `random` (the same encoder, untrained), then PHARL − `vanilla` and PHARL −
# `vanilla-var`: Δρ and ΔPOA with the 95 % interval of the paired trajectory bootstrap, on the evaluation
# world, against the pipeline's labels and SimFall's ground truth. It comes first because `supervised`
# is trained on the very labels it is scored against: if it does not beat its own initial weights, the
# training is not moving the severity axis, and nothing downstream is worth reading. The `cpu` run stops
# in the checks below unless `supervised` − `random` Δρ (`union`) lies above 0.

# %%
gate_a, gate_b = learning_gate.pairs(all_methods)
gate_rows = pipeline.paired_table(cfg, gate_a, gate_b, seeds, splits=("world",))
gate_t = learning_gate.gate_table(gate_rows)
tables.write_table(gate_t, "03_learning_gate", best={}, md_labels=learning_gate.MD_LABELS,
                   column_labels=learning_gate.TEX_LABELS,
                   caption="Learning gate: each method - random, and PHARL - vanilla / vanilla-var, on the evaluation world (paired trajectory bootstrap, 95% interval).")
gate_ok, gate_msg = learning_gate.verdict(gate_rows)
display(Markdown(tables.render_markdown(gate_t, best={}, digits=3, column_labels=learning_gate.MD_LABELS)
                 + f"\n\n{gate_msg}"))

# %% [markdown]
# ## Loss terms per epoch
#
# PHARL, first seed: the objective, its terms (the variance term included) and the validation loss that
# selects the checkpoint.

# %%
plots.show(plots.plot_loss_curves(pipeline.run_dir(cfg, method_list[0], seeds[0]) / "log.jsonl", name="03_loss_curves"))

# %% [markdown]
# ## The seven metrics on both test sets
#
# Mean ± sd over seeds, best checkpoint, against the pipeline's `union` labels. Methods first, then the
# reference rows (a separate block: they are bounds, not competitors).

# %%
for split, title in (("world", "evaluation world"), ("test", "in-split test set")):
    t = tables.seed_table(results, split)
    tables.write_table(t, f"03_comparison_{split}", midrule_before=[len(method_list), len(method_list) + len(ref_list)],
                       caption=f"PHARL, motion-only and the references on the {title} (union labels; mean ± sd over seeds).")
    display(Markdown(f"**{title}**\n\n" + tables.render_markdown(t)))

# %% [markdown]
# **Reading the tables (`cpu`, 3 seeds, as committed).** On the evaluation world PHARL has the highest ρ, POA
# and probe AUCs of the methods, close to `supervised`, the reference trained on the labels themselves. It
# is well above the untrained encoder, which `vanilla` and `vanilla-var` stay below: the gate above gives
# the paired intervals. `pharl-gt`, trained on the true contacts, scores a little below PHARL against the
# pipeline's labels, so at this scale their noise costs little. The in-split test set (56 trajectories) ranks some methods
# differently, which is why the evaluation world exists.

# %% [markdown]
# ## What the person crop already gives away: a box-geometry reference
#
# The person track that places each crop has a shape: a lying person has a wide, low box, a falling one a
# box whose top drops. Nine numbers per window (`data/person_box.window_box_features`: mean height, width,
# aspect and centre, smallest height, widest aspect, height and centre change, largest drop of the top),
# standardised on the train split and scored by the same protocol with no encoder at all. Where this
# row beats the encoders, the clips carry more ordinal signal than the encoders learn to keep.

# %%
if cfg.clips.crop == "person":
    box = pipeline.box_reference(cfg)
    box_rows = pd.DataFrame([{"test set": sp, "target": t, **r["metrics"]}
                             for t, by in box.items() for sp, r in by.items() if "metrics" in r])
    tables.write_table(box_rows, "03_box_geometry_reference", best={},
                       caption="Box-geometry reference: the person track's geometry alone, same protocol, no encoder.")
    display(box_rows.round(3))

# %% [markdown]
# The same on the evaluation world against the generator's ground truth (`gt_union`): what the encoders
# learned about the true contacts, free of the labeller's errors.

# %%
if "gt_union" in results[method_list[0]][seeds[0]]["best"]:
    t = tables.seed_table(results, "world", "gt_union")
    tables.write_table(t, "03_comparison_world_gt", midrule_before=[len(method_list), len(method_list) + len(ref_list)],
                       caption="On the evaluation world against SimFall's ground-truth labels (mean ± sd over seeds).")
    display(Markdown(tables.render_markdown(t)))

# %% [markdown]
# ## PHARL against motion-only: the paired difference
#
# Δ = PHARL − `vanilla` (seed means), with the 95 % interval of a bootstrap over the test set's
# trajectories (one draw shared by every run, so the difference is paired on the same windows).
# `p_le_0` is the share of resamples in which PHARL is not ahead. Beside it, PHARL − `vanilla-var`, the
# control: the same comparison with the variance term on both sides, so what is left is the physics.

# %%
versus = [m for m in ("vanilla", *control_list) if m in all_methods]
paired_all = pipeline.paired_table(cfg, "pharl", versus, seeds)
paired = paired_all[paired_all.other == "vanilla"].reset_index(drop=True)
tables.write_table(paired.rename(columns={"a_mean": "pharl", "b_mean": "vanilla"}), "03_paired_pharl_vs_vanilla", best={},
                   caption="PHARL - vanilla, paired trajectory bootstrap (95% interval).")
paired_ctl = paired_all[paired_all.other.isin(control_list)].reset_index(drop=True)
if len(paired_ctl):
    tables.write_table(paired_ctl.rename(columns={"a_mean": "pharl", "b_mean": "control"}), "03_paired_pharl_vs_vanilla_var",
                       best={}, caption="PHARL - vanilla-var (the control: vanilla plus PHARL's variance term), paired trajectory bootstrap (95% interval).")
key = paired_all[paired_all.metric.isin(["spearman_rho", "poa_macro", "contact_auc", "fall_auc"])]
key.pivot_table(index=["split", "target", "metric"], columns="other", values=["delta", "lo", "hi"], sort=False).round(3)

# %% [markdown]
# ## Category means along the severity axis, per seed
#
# The paper's ordinal claim: Head ≻ Trunk ≻ Supported along the axis from the train-split Supported
# centroid to the Head centroid (Eq. 8), on the evaluation world.

# %%
rows = []
for m, rs in results.items():
    for s, r in rs.items():
        cm = r["best"]["union"]["world"]["category_means"]
        mu = [cm.get(c, {}).get("mean", float("nan")) for c in CLASS_NAMES]
        rows.append({"method": m, "seed": s, **dict(zip(CLASS_NAMES, mu)), "Head > Trunk > Supported": mu[2] > mu[1] > mu[0]})
order = pd.DataFrame(rows)
plots.show(plots.plot_category_means({m: results[m][seeds[0]]["best"]["union"]["world"]["category_means"]
                                      for m in all_methods}, name="03_category_means"))
order.round(3)

# %% [markdown]
# ## Probe protocol
#
# The contact and fall probes are logistic regressions on standardised embeddings; C is chosen on the
# train split by trajectory-grouped 5-fold cross-validation (the same procedure for every method). How
# much the AUCs move between reasonable settings, for PHARL seed 0 on the evaluation world:

# %%
import numpy as np

rd = pipeline.eval_dir(cfg, "pharl", seeds[0])
emb = np.concatenate([np.load(rd / "embeddings_best.npy"), np.load(rd / "eval_world_embeddings_best.npy")])
probe_sensitivity(emb, pd.concat([lab, wlab], ignore_index=True), "union", "world").round(3)

# %% [markdown]
# ## Generalisation or memorisation?
#
# The share of evaluation-world windows whose nearest neighbour comes from their own trajectory, and the
# spread of the embedding (mean per-dimension std of z; an isotropic embedding has 1/√D ≈ 0.088).

# %%
mem = pd.DataFrame([{"method": m, "same-trajectory NN (world)": r["best"]["same_trajectory_nn"]["world"],
                     "same-trajectory NN (training world)": r["best"]["same_trajectory_nn"]["training_world"],
                     "embedding std (world)": r["best"]["embedding_std"]["world"]}
                    for m, rs in results.items() for r in rs.values()])
mem = mem.groupby("method", sort=False).mean().reset_index()
tables.write_table(mem, "03_memorisation", best={}, caption="Memorisation diagnostics (best checkpoint, mean over seeds).")
mem.round(3)

# %% [markdown]
# ## Checks
#
# The notebook fails here if a table came out empty or with missing values, and in the `cpu` profile if
# the learning gate failed: `supervised` − `random` Δρ against `union` on the evaluation world must lie above 0.

# %%
for split in ("world", "test"):
    t = tables.seed_table(results, split)
    assert list(t.method) == all_methods, (split, list(t.method))
    assert np.isfinite(t[["spearman_rho", "poa_macro", "kendall_tau"]].to_numpy()).all(), split
assert len(paired) and np.isfinite(paired.delta).all()
assert set(paired_ctl.other) == set(control_list) and np.isfinite(paired_ctl.delta).all()
assert len(gate_t) == len(gate_a) * gate_rows.target.nunique(), len(gate_t)
assert len(order) == len(all_methods) * len(seeds)
print(gate_msg)
if cfg.profile == "cpu":     # smoke runs are too small to decide; the gate is shown above, not asserted
    assert gate_ok, gate_msg
