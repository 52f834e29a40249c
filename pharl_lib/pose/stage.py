"""The ``pose`` stage: BlazePose on every real video of a benchmark index, and what later stages read.

``pose(cfg, index)`` writes ``artifacts/pose/<key>/<traj_id>.npz`` (:mod:`.blazepose`) for each real
(non-SimFall) trajectory, ``pose.csv`` (per trajectory: frames, pose share, seconds, frames/s) and
``report.csv`` (unreadable videos: ``skipped``; no person in any frame, a frame count that disagrees
with the index, or an implausible grounding (:func:`pharl_lib.pose.grounding.sanity_flags`: the camera's
height or the standing person's): ``flagged``); one bad video never stops the batch and finished files
are skipped.
``motion_from_pose`` grounds a pose file into a docs/design.md §6 motion (:mod:`.grounding`);
``window_pose_share`` gives each window the share of its frames with a pose, and windows below
:data:`MIN_WINDOW_POSE_SHARE` are flagged ``no_pose`` by ``pipeline.labels``.
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd

from .. import paths
from ..keys import digest, index_key, stage_key
from .blazepose import MODEL_NAME, PoseError, load_pose
from .grounding import DEFAULT_HFOV_DEG, DEFAULT_SMOOTH_FRAMES, ground_track

MIN_WINDOW_POSE_SHARE = 0.5
SETTINGS = {"model": MODEL_NAME, "hfov_deg": DEFAULT_HFOV_DEG, "smooth_frames": DEFAULT_SMOOTH_FRAMES,
            "grounding_version": 1}
REPORT_COLUMNS = ["traj_id", "stage", "reason", "action"]
SUMMARY_COLUMNS = ["traj_id", "dataset", "video", "n_frames", "n_pose", "pose_share", "seconds", "frames_per_s"]


def settings_key() -> str:
    return digest(json.dumps(SETTINGS, sort_keys=True))


def real_rows(index: pd.DataFrame) -> pd.DataFrame:
    return index[index.dataset != "simfall"]


def pose_dir(cfg, index: pd.DataFrame) -> Path:
    return paths.stage_dir("pose", stage_key(index_key(index), settings_key()))


def run_videos(items, out_dir: Path, progress: bool = True) -> pd.DataFrame:
    """Estimate ``items`` = [(traj_id, video_path, expected_n_frames or None, dataset)] into ``out_dir``
    (BlazePose here or in the pose environment, :func:`pharl_lib.pose.worker.run_jobs`).

    Returns the summary (:data:`SUMMARY_COLUMNS`) and writes ``pose.csv`` and ``report.csv``.
    """
    from .worker import run_jobs

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    items = list(items)
    todo = [{"id": tid, "video": v, "out": out_dir / f"{tid}.npz"} for tid, v, _, _ in items
            if not (out_dir / f"{tid}.npz").exists()]
    if todo and progress:
        print(f"pose: BlazePose on {len(todo)} videos", flush=True)
    failed = {r["id"]: r for r in run_jobs(todo, progress) if r["status"] != "ok"}
    report, rows = [], []
    for tid, vpath, n_expected, ds in items:
        dst = out_dir / f"{tid}.npz"
        if tid in failed or not dst.exists():
            why = failed.get(tid, {}).get("reason", "no pose file written")
            report.append({"traj_id": tid, "stage": "pose", "action": "skipped",
                           "reason": f"unreadable video {Path(vpath).name}: {why.split(': ', 1)[-1]}"})
            continue
        try:
            tr = load_pose(dst)
        except PoseError as exc:
            report.append({"traj_id": tid, "stage": "pose", "reason": str(exc), "action": "skipped"})
            continue
        n_pose = int(tr.detected.sum())
        if n_pose == 0:
            report.append({"traj_id": tid, "stage": "pose", "reason": "no person found in any frame",
                           "action": "flagged"})
        else:
            report += grounding_report(tid, tr)
        if n_expected is not None and not pd.isna(n_expected) and int(n_expected) != tr.n_frames:
            report.append({"traj_id": tid, "stage": "pose", "reason": f"decoded {tr.n_frames} frames, index says "
                           f"{int(n_expected)}", "action": "flagged"})
        rows.append({"traj_id": tid, "dataset": ds, "video": Path(vpath).name, "n_frames": tr.n_frames,
                     "n_pose": n_pose, "pose_share": tr.pose_share, "seconds": tr.seconds,
                     "frames_per_s": tr.n_frames / tr.seconds if tr.seconds and tr.seconds > 0 else np.nan})
    summary = pd.DataFrame(rows, columns=SUMMARY_COLUMNS)
    paths.write_csv(out_dir / "pose.csv", summary)
    paths.write_csv(out_dir / "report.csv", pd.DataFrame(report, columns=REPORT_COLUMNS))
    return summary


def grounding_report(traj_id: str, track) -> list[dict]:
    """Report rows (``flagged``) for the sanity flags of a track's grounding with the stage's settings."""
    from .grounding import SANITY_FLAGS, sanity_reason

    _, d = ground_track(track, SETTINGS["hfov_deg"], SETTINGS["smooth_frames"], name=traj_id)
    return [{"traj_id": traj_id, "stage": "pose", "action": "flagged", "reason": sanity_reason(f, d)}
            for f in d["flags"] if f in SANITY_FLAGS]


def pose(cfg, index: pd.DataFrame, progress: bool = True, datasets=None) -> Path:
    """Run the stage on the index's real videos (only ``datasets`` when given; see the module docstring);
    returns its folder."""
    from ..data.benchmark import video_path

    out = pose_dir(cfg, index)
    rows = real_rows(index)
    if datasets is not None:
        rows = rows[rows.dataset.isin(list(datasets))]
    done = {"settings": SETTINGS, "videos": sorted(rows.traj_id.astype(str))}
    if (out / "pose.json").exists() and paths.read_json(out / "pose.json") == done:
        return out          # every video of this selection estimated and summarised already
    items = [(r["traj_id"], video_path(r, cfg), r.get("n_frames"), r["dataset"]) for _, r in rows.iterrows()]
    run_videos(items, out, progress)
    paths.write_json(out / "pose.json", done)
    return out


def track_or_none(folder: Path, traj_id: str):
    """The stage's :class:`~.blazepose.PoseTrack` of one video (it may have no frame with a pose), or None
    (no file, or an unreadable one)."""
    f = Path(folder) / f"{traj_id}.npz"
    if not f.exists():
        return None
    try:
        return load_pose(f)
    except PoseError:
        return None


def motion_from_pose(pose_path: Path, traj_id: str):
    """(Motion, diagnostics) of a pose file; :class:`PoseError` when no frame has a pose."""
    tr = load_pose(pose_path)
    if not tr.detected.any():
        raise PoseError(f"{Path(pose_path).name}: no person found in any frame (no_pose)")
    return ground_track(tr, SETTINGS["hfov_deg"], SETTINGS["smooth_frames"], name=traj_id)


def window_pose_share(win: pd.DataFrame, folder: Path) -> np.ndarray:
    """Per window, the share of its frames ``[t0, t1)`` with a pose (NaN where the trajectory has no pose
    file, e.g. SimFall windows or unreadable videos)."""
    out = np.full(len(win), np.nan)
    folder = Path(folder)
    pos = {k: i for i, k in enumerate(win.index)}
    for tid, w in win.groupby("traj_id", sort=False):
        p = folder / f"{tid}.npz"
        if not p.exists():
            continue
        try:
            det = load_pose(p).detected
        except PoseError:
            continue
        cs = np.concatenate([[0], np.cumsum(det)])
        for k, t0, t1 in zip(w.index, w.t0.astype(int), w.t1.astype(int)):
            a, b = min(max(t0, 0), len(det)), min(max(t1, 0), len(det))
            out[pos[k]] = (cs[b] - cs[a]) / (b - a) if b > a else 0.0
    return out


def flag_no_pose(lab: pd.DataFrame, share: np.ndarray, real: np.ndarray,
                 min_share: float = MIN_WINDOW_POSE_SHARE) -> pd.DataFrame:
    """Add ``pose_share`` and append ``no_pose`` to ``label_flag`` of real windows whose share is below
    ``min_share`` or unknown (no pose file: the video could not be read)."""
    lab = lab.copy()
    lab["pose_share"] = share
    bad = np.asarray(real, bool) & ~(np.nan_to_num(share, nan=-1.0) >= min_share)
    flags = lab["label_flag"].fillna("").astype(str).to_numpy().copy()
    for i in np.flatnonzero(bad):
        flags[i] = "no_pose" if not flags[i] else f"{flags[i]};no_pose"
    lab["label_flag"] = flags
    return lab

