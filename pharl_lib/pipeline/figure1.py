"""One trajectory through every stage: the panels of the paper's Figure 1 (``evaluation.plots.pipeline_figure``)."""
from __future__ import annotations

import json

import numpy as np
import pandas as pd

from .. import paths
from ..config import Config
from ..motion import load_motion, mpjpe
from ..physics.retarget import retarget
from ..physics.labeller_view import render_retargeted
from ..simfall.generate import simfall_root
from ..video import sample_frames
from .stages import contacts_dir, motion_dir, video_path_fn, world


def pick_trajectory(index: pd.DataFrame, lab: pd.DataFrame, split: str = "test") -> str:
    """A fall of ``split`` to show: the SimFall one with the most severe true outcome (then the most
    severe pipeline label), else any fall, else the first trajectory."""
    sim = set(index.traj_id[index.dataset == "simfall"])
    falls = lab[(lab.split == split) & lab.fall.astype(bool)]
    if len(falls):
        sort = [c for c in ("gt_union", "union") if c in falls]
        cand = falls[falls.traj_id.isin(sim)] if falls.traj_id.isin(sim).any() else falls
        return str(cand.sort_values(sort, ascending=False, kind="stable").traj_id.iloc[0])
    return str(lab.traj_id.iloc[0])


def trajectory_panels(cfg: Config, traj_id: str | None = None, k: int = 6) -> dict:
    """One trajectory's stage outputs for the paper's Figure 1 (``evaluation.plots.pipeline_figure``):
    ``k`` video frames and their times, the humanoid retargeted to the motion the labeller saw and
    rendered from the video's camera at those times (None without a calibrated camera), the labeller's
    contact records, SimFall's ground-truth records (None off SimFall), the labelled windows, and
    ``info`` (fit error and stature; on SimFall the estimator noise, cm). Default: :func:`pick_trajectory`."""
    index, lab = world(cfg, progress=False)
    traj_id = traj_id or pick_trajectory(index, lab)
    row = index[index.traj_id == traj_id].iloc[0]
    mot = load_motion(motion_dir(cfg, index) / f"{traj_id}.npz")
    rt = retarget(mot.joints, mot.conf, mot.fps, name=traj_id)
    info = {"traj_id": traj_id, "fit_cm": 100 * rt.mean_error, "stature_m": rt.stature}
    video, times = sample_frames(video_path_fn(cfg)(row), k=k)
    meta = json.loads(row.meta) if isinstance(row.meta, str) and row.meta else {}
    hum = None
    if "camera" in meta:
        hum = render_retargeted(rt, meta["camera"], int(row.width), int(row.height))
        hum = hum[np.clip(np.round(times * mot.fps).astype(int), 0, len(hum) - 1)]
    truth = None
    if row.dataset == "simfall":
        root = simfall_root(cfg)
        truth = paths.read_json(root / "contacts" / f"{traj_id}.json")["records"]
        info["noise_mpjpe_cm"] = 100 * mpjpe(mot.joints, np.load(root / "joints" / f"{traj_id}.npz")["joints"])
    return {"traj_id": traj_id, "video": video, "times": times, "humanoid": hum,
            "records": paths.read_json(contacts_dir(cfg, index) / f"{traj_id}.json")["records"],
            "truth": truth, "windows": lab[lab.traj_id == traj_id], "duration_s": float(row.n_frames / row.fps),
            "info": info}
