# ---
# jupyter:
#   kernelspec:
#     display_name: Python 3
#     language: python
#     name: python3
# ---

# %% [markdown]
# # 02 · Physics labels: motion, retargeting, simulation, contacts and window labels
#
# PHARL's weak supervision (paper §3.4) turns estimated 3D motion into window labels (Supported / Trunk /
# Head): the motion is retargeted onto a MuJoCo humanoid, simulated (a tracking run over the whole
# trajectory and a short continuation from every window boundary), and the resulting contact impulses
# become labels by temporal alignment, boundary completion and reliability filtering, with the hierarchy
# Head ≻ Trunk ≻ Supported. On SimFall the labeller sees only noisy joints (an estimator-noise model), never
# the true motion; the generator's own contacts are the ground truth, so this notebook can measure what
# the paper could not: how right the labels are.

# %% tags=["parameters"]
profile = "cpu"          # smoke | cpu | paper (PHARL_PROFILE overrides)
datasets = "simfall"     # comma-separated: simfall,le2i,urfd,caucafall,gmdcsa24
n_subset = 24           # trajectories re-labelled for the noise and sensitivity sweeps
n_pose_check = 40       # trajectories re-rendered at 640 px for the BlazePose label path (smoke: 2)

# %%
import pandas as pd
from IPython.display import Markdown, display

from pharl_lib import load_config, paths, pipeline
from pharl_lib.provenance import run_note

cfg = load_config(profile, {"data": {"datasets": [d for d in datasets.split(",") if d]}})
run_note(cfg);
import json
import numpy as np
from pharl_lib.evaluation import plots, tables
from pharl_lib.outcomes import CLASS_NAMES, LABEL_MODES
from pharl_lib.physics import fidelity, labels as L
from pharl_lib.seeding import rng

NAMES = dict(enumerate(CLASS_NAMES))
index = pipeline.benchmark(cfg, progress=False)
lab = pipeline.labels(cfg, index, progress=False)
cdir = pipeline.contacts_dir(cfg, index)
sim = index[index.dataset == "simfall"]
domain = {r.traj_id: json.loads(r.meta).get("domain", r.dataset) if r.dataset == "simfall" else r.dataset
          for r in index.itertuples()}
lab["domain"] = lab.traj_id.map(domain)

# %% [markdown]
# ## One trajectory, end to end
#
# A test-split fall: video frames; the humanoid retargeted to the *noisy* joints, rendered from the video's
# own camera (the labeller's world is the floor only); the contacts of the labeller's simulation
# (continuation contacts hatched) with its `union` window labels; and the generator's ground truth.

# %%
panels = pipeline.trajectory_panels(cfg)
plots.show(plots.pipeline_figure(panels, name="02_end_to_end"))
info = panels["info"]
print(f"{info['traj_id']}: estimator noise MPJPE {info.get('noise_mpjpe_cm', float('nan')):.1f} cm, "
      f"IK fit error to the noisy joints {info['fit_cm']:.1f} cm, stature estimate {info['stature_m']:.2f} m")

# %% [markdown]
# ## Label distribution per split
#
# Pipeline labels (mode `union`, the paper's 0.0 N·s threshold) against the paper's train split of about
# 56 % Supported, 34 % Trunk and 10 % Head.

# %%
dist = (pd.crosstab(lab.split, lab.union.map(NAMES), normalize="index") * 100).round(1)
dist = dist.reindex(index=["train", "val", "test"], columns=list(NAMES.values()), fill_value=0)
dist.loc["paper (train)"] = [56.0, 34.0, 10.0]
dist

# %% [markdown]
# ## Label fidelity
#
# Pipeline labels against ground-truth labels, per label mode (the paper's ablation arms: `window` =
# Continuation ×, `continuation` = Window ×, `trajectory` = Denoising ×). Accuracy, macro-F1 and Cohen's κ
# over SimFall windows, then per domain for `union`.

# %%
simlab = lab[lab.traj_id.isin(sim.traj_id)]
fid = fidelity.fidelity_table(simlab)
fid_dom = fidelity.fidelity_table(simlab, modes=["union"], by="domain")
tables.write_table(fid[["mode", "n", "accuracy", "macro_f1", "kappa"]], "02_label_fidelity",
                   caption="Label fidelity: pipeline vs ground-truth window labels (SimFall, threshold "
                   f"{cfg.physics.impulse_threshold:g} N s, head check {cfg.physics.head_clearance_m:g} m, 0 = off).")
display(fid[["mode", "n", "accuracy", "macro_f1", "kappa"]].round(3))
display(fid_dom[["group", "n", "accuracy", "macro_f1", "kappa"]].round(3))

# %%
cm = fid[fid["mode"] == "union"][[f"cm_{t}{p}" for t in range(3) for p in range(3)]].to_numpy().reshape(3, 3)
plots.show(plots.plot_confusion(cm, name="02_confusion_union", title="union labels vs ground truth"))

# %% [markdown]
# ### The paper's threshold and a calibrated one
#
# The paper keeps any positive impulse (0.0 N·s). A threshold calibrated on the train split's ground truth
# (per group, on the impulse measure that agrees best) is scored on the validation and test windows.

# %%
contacts_by_traj = pipeline.read_contacts(cdir, simlab.traj_id.unique())
cal = L.calibrate_threshold(simlab, contacts_by_traj, "gt_union", mode="union", split="train")
relab = L.window_labels(simlab.drop(columns=list(LABEL_MODES) + ["label_flag"]), contacts_by_traj,
                        threshold=cal["threshold"], impulse_key=cal["impulse_key"])
held = simlab.split.isin(["val", "test"])
both = pd.DataFrame([
    {"threshold": "paper: 0.0 N·s on impulse", **fidelity.agreement(simlab.gt_union[held], simlab.union[held])},
    {"threshold": "calibrated: " + (", ".join(f"{g} {v:.1f}" for g, v in cal["threshold"].items())
                                    if isinstance(cal["threshold"], dict) else f"{cal['threshold']:.1f}")
                  + f" N·s on {cal['impulse_key']}",
     **fidelity.agreement(simlab.gt_union[held], relab.union[held])}]).drop(columns="confusion")
both.round(3)

# %% [markdown]
# ### How the `cpu` profile's labelling settings were chosen
#
# The label study scores labelling settings against the ground truth on two *selection worlds* (SimFall
# draws with generator seeds 2000 and 2001, 300 trajectories each), never on a world whose numbers are
# reported. It varies the simulation (2 ms and 12 IK iterations per frame, or 4 ms and 6), the head-clearance
# check (a head contact counts only where the input motion brings the head that close to the floor) and the
# impulse threshold. Its table is committed (`figures/02_label_study.csv`, from `pharl_lib/studies/label_study.py`,
# docs/pose.md §8). Below: union macro-F1 and Head precision and recall (means of the two worlds) at the
# paper's 0.0 N·s threshold, and the contacts stage's seconds of video per CPU-second. The `cpu` profile
# uses 4 ms, 6 iterations and a 0.2 m check: the best macro-F1, at 1.8× the speed.

# %%
study_csv = paths.REPO / "figures" / "02_label_study.csv"     # committed (smoke writes its figures elsewhere)
if study_csv.exists():
    study = pd.read_csv(study_csv)
    study["simulation"] = study.sim_dt.map(lambda dt: f"{dt * 1000:g} ms") + ", IK " + study.ik_iters.astype(str)
    at0 = study[study.impulse_threshold == 0].groupby(["simulation", "head_clearance_m"])
    display(at0[["macro_f1", "head_precision", "head_recall", "head_among_falls", "video_s_per_cpu_s"]].mean().round(3))

# %% [markdown]
# ### What the labeller reaches with the true motion
#
# The same selection worlds, relabelled with the `cpu` rule after giving the labeller SimFall's true 3D joints
# instead of the estimated ones, and with PD gains 2× and 4× stiffer (`figures/02_label_ceiling.csv`, from
# `python -m pharl_lib.studies.label_study --ceiling`; docs/pose.md §8). `window_macro_f1` scores the tracking run's in-window
# labels against the in-window truth; the `floor_` columns score against a truth without the contacts made on
# furniture. Even with the true motion the union macro-F1 stays below 0.9 and Head recall below 0.8 against the
# full truth: the rest of the gap is the labeller's world (no furniture) and its counterfactual continuations,
# not the pose estimate.

# %%
ceiling_csv = paths.REPO / "figures" / "02_label_ceiling.csv"   # committed
if ceiling_csv.exists():
    ceiling = pd.read_csv(ceiling_csv)
    ceiling = ceiling[ceiling.head_clearance_m == 0.2]
    display(ceiling.groupby("sim", sort=False)[["macro_f1", "head_precision", "head_recall", "window_macro_f1",
                                                "floor_macro_f1", "floor_head_recall"]].mean().round(3))

# %% [markdown]
# ## Fidelity against the estimator-noise level
#
# A subset of trajectories re-labelled from ground-truth joints passed through the noise model at several
# levels (1.0 is the default, about a monocular world-grounded estimator).

# %%
ids = sorted(sim.traj_id)
n = min(n_subset, 6) if cfg.profile == "smoke" else n_subset   # smoke: a quick look only
sub_ids = list(rng(cfg.physics.seed, "subset").choice(ids, size=min(n, len(ids)), replace=False))
gt_sub = pipeline.simfall_ground_truth(cfg, index, sub_ids)
wsub = lab[lab.traj_id.isin(sub_ids)]
sweep_cache = paths.stage_dir("fidelity", "contacts")   # each (trajectory, setting) simulated once
noise = fidelity.noise_sweep(gt_sub, wsub, cfg, levels=(0.0, 0.5, 1.0, 2.0), cache=sweep_cache)
with plots.paper_style():
    fig, ax = plots.plt.subplots(figsize=(3.4, 2.2))
    for m, g in noise[noise.group == "all"].groupby("mode"):
        ax.plot(g.noise_level, g.macro_f1, marker="o", label=m)
    ax.set_xlabel("estimator-noise level (1 = default)"); ax.set_ylabel("macro-F1 vs ground truth"); ax.legend()
plots.save_figure(fig, "02_fidelity_vs_noise"); plots.show(fig)
noise[noise.group == "all"].pivot(index="noise_level", columns="mode", values="macro_f1").round(3)

# %% [markdown]
# ## Sensitivity analysis
#
# The paper's stated future work: one labeller setting changed at a time on the same subset, at the
# default noise level. Boundary velocity compares the paper's zero-velocity continuation with
# finite-differenced reference velocities.

# %%
grid = {"friction": [0.5, 1.0, 1.5], "solref_timeconst": [0.01, 0.02, 0.04],
        "impulse_threshold": [0.0, 5.0, 20.0, 60.0], "horizon_s": [0.25, 0.5, 1.0],
        "boundary_velocity": ["zero", "finite-difference"]}
sens = pd.concat([fidelity.sensitivity(gt_sub, wsub, cfg, p, v, modes=["union"], cache=sweep_cache)
                  for p, v in grid.items()])
sens = sens[sens.group == "all"]
with plots.paper_style():
    fig, axes = plots.plt.subplots(1, len(grid), figsize=(9.0, 2.0), sharey=True)
    for ax, (p, g) in zip(axes, sens.groupby("parameter", sort=False)):
        ax.plot([str(v) for v in g.value], g.macro_f1, marker="o", color="k")
        ax.set_title(p); ax.tick_params(axis="x", rotation=30)
    axes[0].set_ylabel("union macro-F1")
fig.tight_layout(); plots.save_figure(fig, "02_sensitivity"); plots.show(fig)
sens[["parameter", "value", "n", "accuracy", "macro_f1", "kappa"]].round(3)

# %% [markdown]
# ## Real videos: BlazePose, world grounding, simulated contacts
#
# For a real dataset without external motion files, the `pose` stage runs BlazePose (MediaPipe 0.10.21,
# in its own environment `.venv-pose`, see the README) on every decoded frame; `pharl_lib.pose.grounding`
# turns its metric, hip-centred 3D landmarks into the docs/design.md §6 motion contract: intrinsics from the frame
# size with a 60° horizontal field of view, the root's camera-frame translation from a PnP solve of the 2D
# landmarks against the 3D skeleton, gravity and the floor from the feet while the person stands. The
# labeller then treats it like any other motion. Windows whose frames mostly lack a pose are flagged
# `no_pose`.

# %%
import os
from pathlib import Path

import pandas as pd

from pharl_lib import paths, pipeline
from pharl_lib.config import load_config
from pharl_lib.data.benchmark import load_timestamps, video_path
from pharl_lib.evaluation import plots
from pharl_lib.pose import report as R
from pharl_lib.pose.blazepose import load_pose
from pharl_lib.pose.stage import motion_from_pose, pose_dir
from pharl_lib.pose.worker import backend_available

gm_root = Path(os.environ.get("PHARL_DATA_GMDCSA24", paths.REPO.parent / "shared" / "data" / "gmdcsa24"))
# in `smoke` (CI) the real clips run only where the BlazePose environment already exists
HAVE_REAL = gm_root.is_dir() and (backend_available() or cfg.profile != "smoke")
if HAVE_REAL:
    os.environ["PHARL_DATA_GMDCSA24"] = str(gm_root)
    rcfg = load_config(profile, {"data": {"datasets": ["gmdcsa24"]}})
    rindex = pipeline.benchmark(rcfg, progress=False)
    rlab = pipeline.labels(rcfg, rindex, progress=False)
    pdir, rcdir = pose_dir(rcfg, rindex), pipeline.contacts_dir(rcfg, rindex)
    table = R.onset_table(rindex, rlab, pdir, rcdir, load_timestamps(rindex.attrs["benchmark_dir"]))
    summ = pd.read_csv(pdir / "pose.csv")
    s = R.summary_json(table, summ)
    print(f"BlazePose: a pose in {s['frames_with_pose']} of {s['frames']} frames, {s['pose_frames_per_s']:.1f} frames/s")
    display(table.round(2))
else:
    print(f"real-video cells skipped (GMDCSA-24 root at {gm_root}: {gm_root.is_dir()}; BlazePose "
          f"environment: {backend_available()})")

# %% [markdown]
# One real fall end to end: frames with BlazePose's landmarks, the humanoid retargeted to the grounded
# motion and rendered from the grounded camera, and the labeller's simulated contacts above its `union`
# window labels (the annotated fall, from its onset to the clip's end, shaded).

# %%
if HAVE_REAL:
    falls = table[table.fall & table.has_contacts]
    pick = falls.traj_id.iloc[0]
    row = rindex[rindex.traj_id == pick].iloc[0]
    motion, diag = motion_from_pose(pdir / f"{pick}.npz", pick)
    recs = paths.read_json(rcdir / f"{pick}.json")["records"]
    fig = R.plot_real_fall(video_path(row, rcfg), load_pose(pdir / f"{pick}.npz"), motion, diag, recs,
                           rlab[rlab.traj_id == pick], float(table.set_index("traj_id").loc[pick, "onset_s"]))
    plots.save_figure(fig, "02_real_end_to_end"); plots.show(fig)
    print({k: v for k, v in diag.items() if not hasattr(v, "shape")})

# %% [markdown]
# ## The real label path on SimFall: BlazePose against the estimator-noise model
#
# Every SimFall label above comes from the ground-truth joints degraded by the estimator-noise model; a real
# video's come from BlazePose. Here a subset of the training world (every domain, 60 % falls, the rest daily
# activities) is simulated again and rendered at 640 px, the width of the real datasets' videos, with the
# generator's camera noise, and goes through the real path: BlazePose, grounding with the default 60° field
# of view, motion, contacts, labels, on the same windows as the noise-model labels and against the same
# ground truth (`pharl_lib/pose/simfall_check.py`, cached per trajectory). Head among falls is the share of
# falls with at least one Head window; the literature reports head impact in 35-37 % of real falls
# (docs/physics.md §4). The first-contact error is the first simulated trunk or head contact against the
# generator's, over the falls where both have one. The grounding rows compare the grounded camera with
# SimFall's: its height, the angle between the estimated and the true up direction (the floor plane's
# error) and the pelvis height.

# %%
from pharl_lib.pose import simfall_check as SC
from pharl_lib.pose.blazepose import PoseUnavailable

n_check = min(n_pose_check, 2) if cfg.profile == "smoke" else n_pose_check   # smoke: a quick look only
check_ids = SC.pick_subset(sim, n_check, cfg.physics.seed)
# as for the real clips: in `smoke` (CI) only where the BlazePose environment already exists; elsewhere the
# pose stage builds it with `make pose-env` on first use
HAVE_POSE = bool(check_ids) and (backend_available() or cfg.profile != "smoke")
if HAVE_POSE:
    try:
        ldir = SC.run_check(cfg, lab, check_ids, progress=False)
    except PoseUnavailable as exc:
        HAVE_POSE = False
        print(f"BlazePose label path skipped: {exc}")
else:
    print("BlazePose label path skipped: no BlazePose environment (build it with `make pose-env`)")
if HAVE_POSE:
    pres = SC.load_results(ldir, check_ids)
    pwin = SC.scored_windows(lab, pres, SC.check_dir(cfg), cfg)
    ptiming = SC.first_contact_errors(pres, pipeline.read_contacts(cdir, check_ids), cfg,
                                      pwin.traj_id[pwin.fall.astype(bool)].unique())
    psum = SC.path_summary(pwin, ptiming)
    tables.write_table(psum, "02_pose_path_labels", caption="Label paths on the same SimFall windows: the "
                       "estimator-noise model and BlazePose at 640 px, against the ground-truth union labels.")
    display(psum.round(3))
    print(SC.head_rate_line(psum))
    pgrd = SC.grounding_summary(SC.grounding_rows(pres))
    tables.write_table(pgrd, "02_pose_path_grounding", caption="Grounding of the BlazePose tracks against "
                       "SimFall's cameras (medians over trajectories).")
    display(pgrd.round(3))
    prep = SC.report_lines(pres)
    if len(prep):
        display(prep)

# %%
if HAVE_POSE:
    pcm = SC.confusions(pwin)
    with plots.paper_style():
        fig, axes = plots.plt.subplots(1, 2, figsize=(5.6, 2.4))
        for ax, (path, m) in zip(axes, pcm.items()):
            plots.plot_confusion(m, ax=ax, title=f"{path} vs ground truth", ylabel="ground truth")
        fig.tight_layout()
    plots.save_figure(fig, "02_pose_path_confusion"); plots.show(fig)

# %% [markdown]
# ## Checks
#
# The notebook fails here if a table came out empty or with missing values.

# %%
assert list(dist.index[:3]) == ["train", "val", "test"] and np.isfinite(dist.to_numpy()).all()
if len(simlab):
    assert set(fid["mode"]) == set(LABEL_MODES) and np.isfinite(fid[["accuracy", "macro_f1", "kappa"]].to_numpy()).all()
    assert sorted(noise.noise_level.unique()) == [0.0, 0.5, 1.0, 2.0] and np.isfinite(noise.macro_f1).all()
    assert set(sens.parameter) == set(grid) and np.isfinite(sens.macro_f1).all()
if HAVE_POSE:
    assert len(pwin) and pwin.traj_id.nunique() == len(check_ids) and np.isfinite(psum.macro_f1).all()
