"""One trajectory through every stage (the paper's Figure 1), and the person track's geometry as a
reference without any encoder."""
from __future__ import annotations

import json

import numpy as np
import pandas as pd

from .. import paths
from ..config import Config
from ..data.person_box import BOX_FEATURES, window_box_features
from ..evaluation.metrics import MetricError
from ..evaluation.protocol import evaluate
from ..motion import load_motion, mpjpe
from ..physics.retarget import retarget
from ..physics.labeller_view import render_retargeted
from ..simfall.generate import simfall_root
from ..video import sample_frames
from .evaluation_world import eval_world
from .runs import EVAL_TARGETS
from .stages import benchmark, clips_key, contacts_dir, labels, motion_dir, video_path_fn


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
    index = benchmark(cfg, progress=False)
    lab = labels(cfg, index, progress=False)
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


def box_features(cfg: Config, lab: pd.DataFrame, index: pd.DataFrame | None = None) -> np.ndarray:
    """The person track's geometry per window (:func:`pharl_lib.data.person_box.window_box_features`),
    read from the clip stage's ``boxes/``: a reference without any encoder. Needs ``clips.crop="person"``."""
    index = benchmark(cfg, progress=False) if index is None else index
    folder = paths.stage_dir("clips", clips_key(cfg, index)) / "boxes"
    if not folder.is_dir():
        raise FileNotFoundError(f"{folder}: no person tracks (build clips with clips.crop='person')")
    heights = index.set_index("traj_id")["height"]
    out = np.full((len(lab), len(BOX_FEATURES)), np.nan)
    for tid, rows in lab.groupby("traj_id", sort=False).indices.items():
        f = folder / f"{tid}.npz"
        if f.exists():
            w = lab.iloc[rows]
            out[rows] = window_box_features(np.load(f)["boxes"], w.t0, w.t1, float(heights[tid]))
    return out


def box_reference(cfg: Config, targets=EVAL_TARGETS, splits=("world", "test")) -> dict:
    """The evaluation protocol on the person track's geometry alone (:func:`box_features`, standardised on
    the train split), no encoder: ``{target: {split: evaluate(...) result}}``. It measures how much of the
    ordinal signal the person crop's box already carries before any pixel is encoded."""
    index = benchmark(cfg, progress=False)
    lab = labels(cfg, index, progress=False)
    wcfg, wlab, _ = eval_world(cfg, progress=False)
    both = pd.concat([lab, wlab], ignore_index=True)
    z = np.concatenate([box_features(cfg, lab, index), box_features(wcfg, wlab)])     # (N, F)
    tr = (both.split == "train").to_numpy()
    sd = z[tr].std(0)
    z = (z - z[tr].mean(0)) / np.where(sd > 0, sd, 1.0)
    out = {}
    for target in [t for t in targets if t in both.columns]:
        out[target] = {}
        for split in splits:
            try:
                r = evaluate(z, both, target, cfg.evaluation, cfg.evaluation.seed, test_split=split, strict=False)
            except MetricError as exc:
                out[target][split] = {"error": str(exc)}
                continue
            r.pop("scores", None)
            out[target][split] = r
    return out
