# %% [markdown]
# Proposed cells for notebook 02 (issue 12), py:percent, for the lead to place after the SimFall end-to-end
# section. They need a GMDCSA-24 root (`PHARL_DATA_GMDCSA24`, or `../shared/data/gmdcsa24` beside the
# repository) and skip themselves without one. The same code runs as `benchmarks/pose_real_clips.py`.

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

gm_root = Path(os.environ.get("PHARL_DATA_GMDCSA24", paths.REPO.parent / "shared" / "data" / "gmdcsa24"))
HAVE_REAL = gm_root.is_dir()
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
    print(f"no GMDCSA-24 root at {gm_root}: real-video cells skipped")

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
    plots.save_figure(fig, "02_real_end_to_end")
    print({k: v for k, v in diag.items() if not hasattr(v, "shape")})
