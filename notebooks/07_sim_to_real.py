# ---
# jupyter:
#   kernelspec:
#     display_name: Python 3
#     language: python
#     name: python3
# ---

# %% [markdown]
# # 07 · From SimFall to real video
#
# Every encoder in notebooks 03-06 is trained and scored on SimFall. This notebook asks whether what they
# learned carries to real fall videos, with no human label anywhere: the real clips get their physics
# labels from the same pipeline (BlazePose → grounding → retargeting → MuJoCo → `union` labels, notebook 02),
# and each SimFall-trained run is scored against them (`pharl_lib.evaluation.sim_to_real`):
#
# - **own axis**: the run's severity axis from its SimFall train split (paper Eq. 8), applied unchanged;
# - **refitted axis**: Eq. 8 refitted on the real labels, leaving one subject out (what the features
#   could give if the direction were known in the new domain);
# - **clip fall AUC**: each clip's highest window score, falls against daily activities;
# - intervals from a bootstrap over clips.
#
# It runs where a real dataset is present (`PHARL_DATA_<DATASET>`, or the GMDCSA-24 sample beside the
# project) and BlazePose's environment can be built (`make pose-env`), and says so where not. The settings that make SimFall transfer were chosen on the real
# selection clips and the SimFall selection world only (the transfer study, `docs/transfer.md`).

# %% tags=["parameters"]
profile = "cpu"          # smoke | cpu | paper (PHARL_PROFILE overrides)
datasets = "simfall"     # the training benchmark (comma-separated)
real = ""                # comma-separated real datasets to score on; empty: every one whose root is set
methods = "pharl,supervised,random,vanilla,vanilla-var"
finetune = "pharl"       # methods also trained on the real clips (from scratch, and from their SimFall run)
seeds = ""               # comma-separated seeds; empty: the profile's (train.seeds)
best_seeds = "0"         # seeds of the runs at each method's chosen cell (the Makefile's RUN_BEST_SEEDS); empty: none

# %%
import os
import time
from pathlib import Path

import numpy as np
import pandas as pd

from pharl_lib import load_config, paths, pipeline
from pharl_lib.data.person_box import crop_statistics
from pharl_lib.evaluation import plots, tables
from pharl_lib.evaluation import sim_to_real as S
from pharl_lib.outcomes import CLASS_NAMES
from pharl_lib.pipeline import sim_to_real as R
from pharl_lib.pose.blazepose import PoseUnavailable
from pharl_lib.studies.selection import REAL_SELECTION_CLIPS
from pharl_lib.provenance import run_note

t_start = time.time()
sample = paths.REPO.parent / "shared" / "data" / "gmdcsa24"
if not os.environ.get("PHARL_DATA_GMDCSA24") and sample.is_dir():
    os.environ["PHARL_DATA_GMDCSA24"] = str(sample)            # the GMDCSA-24 sample beside the project
cfg = load_config(profile, {"data": {"datasets": [d for d in datasets.split(",") if d]}})
run_note(cfg);
real_list = [d for d in real.split(",") if d] or R.real_datasets(cfg)
method_list = [m for m in methods.split(",") if m]
seed_list = [int(s) for s in seeds.split(",") if s] or list(cfg.train.seeds)
best_seed_list = [int(s) for s in str(best_seeds).split(",") if s.strip()]
HAVE_REAL = bool(real_list)
print("real datasets:", ", ".join(real_list) if HAVE_REAL else "none (set PHARL_DATA_<DATASET>): nothing to score")

# %% [markdown]
# ## The real windows
#
# The real clips go through the same stages as SimFall's with the runs' own settings: windows, BlazePose
# motion, contacts, labels and clips. Windows whose frames mostly lack a pose are flagged `no_pose` and are
# scored like the others (their labels come from what evidence there is).

# %%
try:
    rcfg, rlab, rclips = R.real_world(cfg, real_list) if HAVE_REAL else (None, None, None)
except PoseUnavailable as err:                     # no BlazePose here: say so, score nothing
    print(f"real clips not scored: {err}")
    HAVE_REAL = False
if HAVE_REAL:
    chosen_on = set(rlab.traj_id.astype(str)) & set(REAL_SELECTION_CLIPS)
    print(f"{len(chosen_on)} of {rlab.traj_id.nunique()} clips are real selection clips, where the transfer "
          f"settings were chosen" + (": on them this is not a held-out result" if chosen_on else ""))
    counts = (rlab.assign(cls=rlab.union.map(dict(enumerate(CLASS_NAMES))))
              .groupby(["dataset", "subject", "cls"]).size().unstack(fill_value=0))
    print(f"{rlab.traj_id.nunique()} clips of {rlab.subject.nunique()} subjects, {len(rlab)} windows, "
          f"{int(rlab.label_flag.astype(str).str.contains('no_pose').sum())} flagged no_pose")
    display_counts = counts
else:
    display_counts = pd.DataFrame()
display_counts

# %% [markdown]
# ## What the encoder sees in each domain
#
# The clip is a crop around the person. How large the crop is in its frame, and how much of its height the
# person fills, per domain (median and 10th / 90th percentile over windows); and a few clips of each class.

# %%
if HAVE_REAL:
    sim_index = pipeline.benchmark(cfg, progress=False)
    sim_lab = pipeline.labels(cfg, sim_index, progress=False)
    sim_clips = pipeline.clips(cfg, sim_index, sim_lab)                 # built here when missing
    sim_dir = paths.stage_dir("clips", pipeline.clips_key(cfg, sim_index))
    real_index = pipeline.benchmark(rcfg, progress=False)
    real_dir = paths.stage_dir("clips", pipeline.clips_key(rcfg, real_index))
    crop_stats = pd.concat([
        crop_statistics(pd.read_csv(sim_dir / "clips_windows.csv"), sim_index, sim_dir / "boxes"),
        crop_statistics(pd.read_csv(real_dir / "clips_windows.csv"), real_index, real_dir / "boxes")],
        ignore_index=True)
    tables.write_table(crop_stats, "07_crop_statistics", digits=3, best=None,
                       caption="Window crops in their frames, SimFall and real: crop width and height / frame, "
                               "person height / crop height (median, 10th and 90th percentile).")
    plots.show(plots.plot_crop_grid(sim_clips, sim_lab, rclips, rlab,
                                    name="07_crops"))
    crop_stats.round(2)

# %% [markdown]
# ## The scorecard
#
# Each run of the profile, trained on SimFall alone, scored on every real window. ρ and AUC are against the
# real clips' own `union` labels; [lo, hi] is the 95 % interval over clips. The table below it is the mean
# over seeds, with its interval over the same clip resamples the paired comparison uses.

# %%
if HAVE_REAL:
    card, runs = R.scorecard_rows(cfg, method_list, seed_list, real_list, world=(rcfg, rlab, rclips))
    tables.write_table(card, "07_scorecard", digits=3,
                       best={"rho_own": "max", "contact_auc_own": "max", "clip_fall_auc_own": "max",
                             "rho_loso": "max", "contact_auc_loso": "max", "clip_fall_auc_loso": "max"},
                       caption="Runs trained on SimFall, scored on real clips against their physics labels.")
    summary = R.summary_rows(runs, cfg.evaluation.bootstrap, cfg.evaluation.seed)
    tables.write_table(summary, "07_scorecard_summary", digits=3,
                       best={"rho_own": "max", "clip_fall_auc_own": "max", "rho_loso": "max"},
                       caption="The scorecard, mean over seeds, with its 95% interval over clip resamples.")
    summary[["method", "seeds", "rho_own", "rho_own_lo", "rho_own_hi", "clip_fall_auc_own", "rho_loso"]].round(3)

# %% [markdown]
# The same five methods before the transfer study (the `cpu` profile with background-subtraction crops and
# SimFall's old looks; `python -m pharl_lib.studies.transfer --before` on the real selection clips), beside
# the profile now, mean over seeds:

# %%
before_path = paths.REPO / "figures" / "07_scorecard_before.csv"
if HAVE_REAL and before_path.exists():
    keep = ["rho_own", "contact_auc_own", "clip_fall_auc_own", "rho_loso"]
    side = pd.concat({"before": pd.read_csv(before_path).groupby("method", sort=False)[keep].mean(),
                      "now": card.groupby("method", sort=False)[keep].mean()}, axis=1)
    side = side.swaplevel(axis=1).sort_index(axis=1, level=0, sort_remaining=False)
    side.round(3)

# %% [markdown]
# PHARL against each other method on the same windows: the difference of seed means, with its interval
# over shared clip resamples.

# %%
if HAVE_REAL and "pharl" in runs:
    paired = R.paired_rows(runs, "pharl", [m for m in method_list if m != "pharl"], n_boot=cfg.evaluation.bootstrap,
                           seed=cfg.evaluation.seed)
    tables.write_table(paired, "07_paired", digits=3, best=None,
                       caption="PHARL − each method on the real clips (paired bootstrap over clips).")
    paired[paired.metric.isin(["rho_own", "clip_fall_auc_own", "rho_loso"])].round(3)

# %% [markdown]
# ## Each method at its chosen cell
#
# Notebook 04's tuning grid chose each method's learning rate and epochs on the SimFall selection world alone
# (`figures/04_tuning_chosen.csv`; no real clip took part). The same methods at those cells, scored on the
# real windows as above, over the seeds `best_seeds` (one by default, the one `make paper` trains; `make paper
# RUN_BEST_SEEDS=0,1,2` with `-p best_seeds 0,1,2` gives three). A method whose cell is the shared schedule is
# its shared run; `random` has no cell.

# %%
best_card, at_cell = None, {}
if HAVE_REAL and best_seed_list:
    try:
        chosen = pipeline.chosen_overrides(profile=cfg.profile)
    except ValueError as err:
        chosen = {}
        print(err)
    at_cell = {m: pipeline.at_best(cfg, m, chosen) for m in method_list if m in chosen}
    if at_cell:
        best_card, best_runs = R.scorecard_rows(cfg, list(at_cell), best_seed_list, real_list,
                                                world=(rcfg, rlab, rclips), configs=at_cell)
        best_card.insert(1, "lr", [at_cell[m].train.lr for m in best_card.method])
        best_card.insert(2, "epochs", [at_cell[m].train.epochs for m in best_card.method])
        tables.write_table(best_card, "07_scorecard_best", digits=3,
                           best={"rho_own": "max", "contact_auc_own": "max", "clip_fall_auc_own": "max",
                                 "rho_loso": "max"},
                           caption="Runs trained on SimFall at each method's chosen cell of the tuning grid, scored "
                                   "on real clips against their physics labels.")
        best_summary = R.summary_rows(best_runs, cfg.evaluation.bootstrap, cfg.evaluation.seed)
        tables.write_table(best_summary, "07_scorecard_best_summary", digits=3,
                           best={"rho_own": "max", "clip_fall_auc_own": "max", "rho_loso": "max"},
                           caption="The scorecard at each method's chosen cell, mean over seeds, with its 95% "
                                   "interval over clip resamples.")
        if "pharl" in best_runs:
            # PHARL at its cell - each method at its cell; and - PHARL's shared run and the untrained encoder (no
            # cell), same seeds
            same = {label: [r for r in runs.get(m, []) if int(r.name.split("/")[1]) in best_seed_list]
                    for label, m in (("pharl (shared)", "pharl"), ("random", "random"))}
            pool = {**best_runs, **{k: v for k, v in same.items() if len(v) == len(best_runs["pharl"])}}
            paired_best = R.paired_rows(pool, "pharl", [m for m in pool if m != "pharl"],
                                        n_boot=cfg.evaluation.bootstrap, seed=cfg.evaluation.seed)
            tables.write_table(paired_best, "07_paired_best", digits=3, best=None,
                               caption="PHARL at its chosen cell − each method at its cell, − PHARL's shared "
                                       "schedule and − the untrained encoder, on the real clips (paired bootstrap "
                                       "over clips).")
    else:
        print(f"no chosen cells for the {cfg.profile} profile: the tuning grid ran on another profile")
if best_card is not None:
    display(best_summary[["method", "seeds", "rho_own", "rho_own_lo", "rho_own_hi", "clip_fall_auc_own",
                          "rho_loso"]].round(3))
    if "pharl" in best_runs:
        display(paired_best[paired_best.metric.isin(["rho_own", "clip_fall_auc_own"])].round(3))

# %% [markdown]
# ## A few real videos of one's own
#
# A user with a handful of unlabelled videos can run the pipeline on them and train on its physics labels.
# Three ways, each scored on subjects it never saw (leave one subject out): SimFall alone (the run above,
# its own axis), the real clips alone (from the seed's initial weights), and SimFall then the real clips
# (fine-tuned from the SimFall run); then SimFall alone and SimFall then real again from the run at its chosen
# cell (seeds `best_seeds`). The real-trained runs' axis is Eq. 8 on their own training windows.

# %%
if HAVE_REAL and finetune:
    ways = []                                                    # (method, seed, training, scores)
    for m in [x for x in finetune.split(",") if x]:
        for s in seed_list:
            own = next(r for r in runs[m] if r.name == f"{m}/{s}") if m in runs else R.run_real_scores(
                cfg, m, s, rlab, rclips)[0]
            ways += [(m, s, "SimFall only", own),
                     (m, s, "real only", R.finetune_scores(cfg, m, s, rlab, rclips, start="scratch")),
                     (m, s, "SimFall, then real", R.finetune_scores(cfg, m, s, rlab, rclips, start="simfall"))]
        for s in best_seed_list if m in at_cell and best_card is not None else []:   # from its run at its chosen cell
            ways += [(m, s, "SimFall at its cell only", next(r for r in best_runs[m] if r.name == f"{m}/{s}")),
                     (m, s, "SimFall at its cell, then real",
                      R.finetune_scores(at_cell[m], m, s, rlab, rclips, start="simfall"))]
    ft_rows = []
    for m, s, how, rs in ways:
        c = S.scorecard(rs, cfg.evaluation.bootstrap, cfg.evaluation.seed)
        ft_rows.append({"method": m, "seed": s, "training": how,
                        **{k: c[k]["value"] for k in ("rho_own", "contact_auc_own", "clip_fall_auc_own")}})
    finetuned = pd.DataFrame(ft_rows).rename(columns={"rho_own": "rho", "contact_auc_own": "contact_auc",
                                                      "clip_fall_auc_own": "clip_fall_auc"})
    tables.write_table(finetuned, "07_finetune", digits=3, best=None,
                       caption="SimFall only, real only and SimFall then real, scored on held-out subjects.")
    finetuned.groupby(["method", "training"], sort=False)[["rho", "contact_auc", "clip_fall_auc"]].mean().round(3)

# %% [markdown]
# ## How the settings were chosen
#
# The transfer study (`python -m pharl_lib.studies.transfer`, `docs/transfer.md`) moved one lever at a time
# — the crop, then SimFall's camera, people, textures, lighting and camera processing — and scored each on
# the SimFall selection world and on the real selection clips. Its committed table:

# %%
study_path = paths.REPO / "figures" / "07_transfer_study.csv"
study = pd.read_csv(study_path) if study_path.exists() else pd.DataFrame()
cols = ["variant", "method", "sim_rho", "real_rho_own", "real_clip_fall_auc_own", "real_rho_loso"]
study[[c for c in cols if c in study]].round(3) if len(study) else "the transfer study has not been run"

# %% [markdown]
# Its stage 3 (`python -m pharl_lib.studies.transfer --seeds`) checks the kept renders against each neighbour
# alone at 3 seeds, with PHARL at its chosen cell of the tuning grid, since one seed's real score moved with the
# thread count about as much as between seeds. Mean over seeds, the interval over the same clip resamples:

# %%
seeds_path = paths.REPO / "figures" / "07_transfer_seeds_summary.csv"
seeds_table = pd.read_csv(seeds_path) if seeds_path.exists() else pd.DataFrame()
cols = ["variant", "seeds", "sim_rho", "real_rho_own", "real_rho_own_lo", "real_rho_own_hi",
        "real_clip_fall_auc_own", "real_rho_loso", "real_rho_own_seeds"]
seeds_table[[c for c in cols if c in seeds_table]].round(3) if len(seeds_table) else "stage 3 has not been run"

# %% [markdown]
# ## One real fall, window by window
#
# PHARL's own-axis score over one real fall clip, with its windows' physics labels.

# %%
if HAVE_REAL and "pharl" in runs:
    r0 = runs["pharl"][0]
    falls = sorted(set(r0.clip[r0.fall & (r0.y > 0)]))
    clip = falls[0] if falls else r0.clip[0]
    rows = r0.clip == clip
    plots.show(plots.plot_window_scores(rlab[rows].reset_index(drop=True), r0.s_own[rows], title=f"{clip}: {r0.name}",
                                        name="07_real_fall_scores"))

# %% [markdown]
# ## Checks
#
# The notebook fails here if a table came out empty or with missing values.

# %%
if HAVE_REAL:
    assert len(card) == len(method_list) * len(seed_list), len(card)
    assert np.isfinite(card[["rho_own", "contact_auc_own"]].to_numpy()).all()
    assert (crop_stats.windows > 0).all()
if best_card is not None:
    assert len(best_card) == len(at_cell) * len(best_seed_list), len(best_card)
    assert np.isfinite(best_card[["rho_own", "contact_auc_own"]].to_numpy()).all()
print(f"notebook wall time {time.time() - t_start:.0f} s")
