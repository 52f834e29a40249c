"""Real videos end to end: per-clip pose share and first trunk/head contact against the annotated fall
onset, and the one-fall figure (frames with landmarks, retargeted humanoid, simulated contacts, window
labels). Used by ``pharl_lib/studies/pose_real_clips.py`` and notebook 02.
"""
from __future__ import annotations

import json

import numpy as np
import pandas as pd

from .. import paths
from .skeletons import BLAZEPOSE33_JOINTS

# BlazePose-33 skeleton edges drawn over the frames
_B = {n: i for i, n in enumerate(BLAZEPOSE33_JOINTS)}
EDGES = [(a, b) for a, b in (("l_shoulder", "r_shoulder"), ("l_hip", "r_hip"), ("l_shoulder", "l_hip"),
                             ("r_shoulder", "r_hip"), ("l_shoulder", "l_elbow"), ("l_elbow", "l_wrist"),
                             ("r_shoulder", "r_elbow"), ("r_elbow", "r_wrist"), ("l_hip", "l_knee"),
                             ("l_knee", "l_ankle"), ("r_hip", "r_knee"), ("r_knee", "r_ankle"),
                             ("l_ankle", "l_heel"), ("l_heel", "l_foot_index"), ("r_ankle", "r_heel"),
                             ("r_heel", "r_foot_index"), ("nose", "l_eye"), ("nose", "r_eye"))]


def _clock(ts: np.ndarray | None, n: int, fps: float) -> np.ndarray:
    if ts is not None and len(ts) == n:
        return np.asarray(ts, float) - float(ts[0])
    return np.arange(n) / fps


def first_contact(records, groups=("trunk", "head")) -> tuple[float, str]:
    """(t_start, group) of the earliest window-source record of ``groups`` (NaN, "" when none)."""
    hits = [r for r in records or [] if r.get("source", "window") == "window" and r.get("group") in groups]
    if not hits:
        return float("nan"), ""
    r = min(hits, key=lambda r: float(r["t_start"]))
    return float(r["t_start"]), str(r["group"])


def onset_table(index: pd.DataFrame, lab: pd.DataFrame, pose_dir, contacts_dir, timestamps: dict) -> pd.DataFrame:
    """One row per real clip: frames, pose share, annotated onset (s), first trunk/head contact (s) of the
    labeller's simulation, their difference, window label counts and flagged windows.

    Times are seconds after the clip's first decoded frame; a contact time (motion clock, frame / mean fps)
    is mapped to the decoded timestamp of its frame.
    """
    from .blazepose import load_pose

    rows = []
    for r in index[index.dataset != "simfall"].itertuples(index=False):
        pfile = paths.Path(pose_dir) / f"{r.traj_id}.npz"
        tr = load_pose(pfile) if pfile.exists() else None
        ts = timestamps.get(r.traj_id)
        n = int(r.n_frames)
        fps = tr.fps if tr is not None else float(r.fps)
        rel = _clock(ts, n, fps)
        onset = float(rel[int(r.fall_start)]) if r.fall and not pd.isna(r.fall_start) and int(r.fall_start) < n \
            else float("nan")
        cpath = paths.Path(contacts_dir) / f"{r.traj_id}.json"
        recs = paths.read_json(cpath)["records"] if cpath.exists() else None
        t_c, g_c = first_contact(recs)
        if np.isfinite(t_c):
            t_c = float(rel[min(int(round(t_c * fps)), n - 1)])
        w = lab[lab.traj_id == r.traj_id]
        counts = w["union"].value_counts().to_dict() if "union" in w else {}
        rows.append({"traj_id": r.traj_id, "fall": bool(r.fall), "frames": n,
                     "pose_share": tr.pose_share if tr is not None else float("nan"),
                     "onset_s": onset, "first_trunk_head_s": t_c, "first_group": g_c,
                     "contact_minus_onset_s": t_c - onset if np.isfinite(onset) else float("nan"),
                     "windows": len(w), "supported": int(counts.get(0, 0)), "trunk": int(counts.get(1, 0)),
                     "head": int(counts.get(2, 0)),
                     "flagged": int((w.label_flag.fillna("") != "").sum()) if "label_flag" in w else 0,
                     "no_pose": int(w.label_flag.fillna("").str.contains("no_pose").sum()) if "label_flag" in w else 0,
                     "has_contacts": recs is not None})
    return pd.DataFrame(rows)


def camera_of(diag: dict, width: int, height: int) -> dict:
    """The grounded camera as ``{"pos", "target", "fovy"}`` for :func:`pharl_lib.physics.labeller_view.render_retargeted`."""
    R = np.asarray(diag["rotation"])
    pos = np.array([0.0, 0.0, diag["camera_height_m"]])
    fwd = R @ np.array([0.0, 0.0, 1.0])
    hfov = np.radians(diag["hfov_deg"])
    fovy = float(np.degrees(2 * np.arctan(np.tan(hfov / 2) * height / width)))
    return {"pos": pos.tolist(), "target": (pos + 3.0 * fwd).tolist(), "fovy": fovy}


def draw_landmarks(ax, image_xy: np.ndarray, vis: np.ndarray, color="yellow"):
    for a, b in EDGES:
        i, j = _B[a], _B[b]
        if vis[i] > 0.3 and vis[j] > 0.3:
            ax.plot(image_xy[[i, j], 0], image_xy[[i, j], 1], "-", color=color, lw=1.0)
    ok = vis > 0.3
    ax.plot(image_xy[ok, 0], image_xy[ok, 1], ".", color="red", ms=2)


def plot_real_fall(video, track, motion, diag, records, windows: pd.DataFrame, onset_s: float | None = None,
                   k: int = 6, title: str = ""):
    """Frames with BlazePose landmarks, the humanoid retargeted to the grounded motion (rendered from the
    grounded camera), and the simulated contacts over the window labels."""
    from ..video import read_video
    from ..evaluation import plots
    from ..physics.retarget import retarget
    from ..physics.labeller_view import render_retargeted

    frames, ts = read_video(video)
    rel = ts - ts[0]
    times = np.linspace(0, rel[-1], k + 2)[1:-1]
    if onset_s is not None and np.isfinite(onset_s):
        times = np.clip(onset_s + np.linspace(-1.0, 2.0, k), 0, rel[-1])
    idx = np.clip(np.searchsorted(rel, times), 0, len(rel) - 1)
    rt = retarget(motion.joints, motion.conf, motion.fps, name=motion.name)
    H, W = frames.shape[1:3]
    scale = 240 / max(H, W)
    hw, hh = int(W * scale) // 2 * 2, int(H * scale) // 2 * 2
    hum = render_retargeted(rt, camera_of(diag, hw, hh), hw, hh)
    with plots.paper_style():
        fig = plots.plt.figure(figsize=(7.2, 4.6))
        gs = fig.add_gridspec(3, k, height_ratios=[1, 1, 1.3])
        for c, i in enumerate(idx):
            a = fig.add_subplot(gs[0, c])
            a.imshow(frames[i])
            if track.detected[i]:
                draw_landmarks(a, track.image[i], track.visibility[i])
            a.set_axis_off()
            a.set_title(f"{rel[i]:.1f} s", fontsize=7)
            b = fig.add_subplot(gs[1, c])
            b.imshow(hum[min(i, len(hum) - 1)])
            b.set_axis_off()
        ax = fig.add_subplot(gs[2, :])
        fi = (onset_s, rel[-1]) if onset_s is not None and np.isfinite(onset_s) else None
        plots.plot_contact_timeline(records, windows, label_col="union", duration_s=float(rel[-1]),
                                    fall_interval=fi, ax=ax,
                                    title="simulated contacts (annotated fall shaded), union window labels")
        fig.suptitle(title or "real video: BlazePose landmarks (top), retargeted humanoid from the grounded "
                     "camera (middle)", fontsize=8)
        fig.tight_layout()
    return fig


def summary_json(table: pd.DataFrame, pose_summary: pd.DataFrame) -> dict:
    return json.loads(json.dumps({
        "clips": int(len(table)), "pose_share_mean": float(table.pose_share.mean()),
        "frames": int(pose_summary.n_frames.sum()), "frames_with_pose": int(pose_summary.n_pose.sum()),
        "pose_frames_per_s": float(pose_summary.n_frames.sum() / pose_summary.seconds.sum())}))
