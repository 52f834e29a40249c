"""Pose-stage errors against ground-truth H36M-17 joints (SimFall), used by ``pharl_lib/studies/pose_simfall.py``.

- ``mpjpe_root_m``: per-frame pelvis-aligned MPJPE (the skeleton's shape and orientation error) after the
  per-trajectory yaw alignment below, over frames and joints present in the estimate; also split into
  frames where the true pelvis is above :data:`UPRIGHT_PELVIS_M` (``_upright``) and below it (``_down``:
  falling, sitting, lying);
- ``mpjpe_world_m``: MPJPE after one rigid motion per trajectory about the vertical (a yaw and a
  horizontal shift, fitted by least squares over all frames: the world frame's heading and origin are
  arbitrary for a monocular estimate) and no vertical change (z = 0 is the floor in both);
- ``root_height_err_m``: mean |pelvis z - ground-truth pelvis z|, no alignment;
- ``impact_speed_*``: the peak downward speed (m/s) of the pelvis and of the head over the trajectory,
  from central differences of the gap-filled joints lightly smoothed (:data:`SPEED_SMOOTH_S`), estimate and
  ground truth, and their difference.
"""
from __future__ import annotations

import numpy as np

from ..motion import J

SPEED_SMOOTH_S = 0.1
UPRIGHT_PELVIS_M = 0.6


def _mean_rows(d: np.ndarray, rows: np.ndarray) -> float:
    return float(np.nanmean(d[rows])) if rows.any() and np.isfinite(d[rows]).any() else float("nan")


def yaw_align(pred: np.ndarray, gt: np.ndarray) -> np.ndarray:
    """``pred`` (T, 17, 3) rotated about z and shifted in x, y to best fit ``gt`` (finite entries)."""
    ok = np.isfinite(pred).all(-1) & np.isfinite(gt).all(-1)
    if ok.sum() < 3:
        return pred.copy()
    P, Q = pred[ok][:, :2], gt[ok][:, :2]
    mp, mq = P.mean(0), Q.mean(0)
    H = (P - mp).T @ (Q - mq)
    U, _, Vt = np.linalg.svd(H)
    R = Vt.T @ U.T
    if np.linalg.det(R) < 0:
        Vt[-1] *= -1
        R = Vt.T @ U.T
    out = pred.copy()
    out[..., :2] = (pred[..., :2] - mp) @ R.T + mq
    return out


def _smooth(x: np.ndarray, fps: float, s: float) -> np.ndarray:
    k = max(1, int(round(s * fps)))
    if k <= 1:
        return x
    ker = np.ones(k) / k
    pad = np.pad(x, (k // 2, k - 1 - k // 2), mode="edge")
    return np.convolve(pad, ker, mode="valid")


def peak_down_speed(z: np.ndarray, fps: float) -> float:
    """Largest downward speed (m/s, positive) of a height series (NaN gaps interpolated)."""
    z = np.asarray(z, float)
    ok = np.isfinite(z)
    if ok.sum() < 3:
        return float("nan")
    t = np.arange(len(z))
    z = np.interp(t, t[ok], z[ok])
    v = np.gradient(_smooth(z, fps, SPEED_SMOOTH_S)) * fps
    return float(max(0.0, -v.min()))


def pose_errors(pred: np.ndarray, gt: np.ndarray, fps: float) -> dict:
    """The errors of the module docstring for one trajectory (``pred`` NaN where missing)."""
    pred, gt = np.asarray(pred, float), np.asarray(gt, float)
    if pred.shape != gt.shape:
        raise ValueError(f"pred {pred.shape} and gt {gt.shape} differ")
    ok = np.isfinite(pred).all(-1)
    frames = ok[:, J["pelvis"]]
    aligned = yaw_align(pred, gt)
    rel_p = aligned - aligned[:, J["pelvis"]:J["pelvis"] + 1]
    rel_g = gt - gt[:, J["pelvis"]:J["pelvis"] + 1]
    d_rel = np.linalg.norm(rel_p - rel_g, axis=-1)[:, 1:]
    d_root = d_rel[frames]
    d_world = np.linalg.norm(aligned - gt, axis=-1)
    upright = gt[:, J["pelvis"], 2] > UPRIGHT_PELVIS_M
    out = {"frames": int(len(gt)), "pose_frames": int(frames.sum()),
           "mpjpe_root_m": float(np.nanmean(d_root)) if d_root.size else float("nan"),
           "mpjpe_world_m": float(np.nanmean(d_world[ok])) if ok.any() else float("nan"),
           "mpjpe_root_upright_m": _mean_rows(d_rel, frames & upright),
           "mpjpe_root_down_m": _mean_rows(d_rel, frames & ~upright),
           "root_height_err_m": float(np.nanmean(np.abs(pred[frames, J["pelvis"], 2] - gt[frames, J["pelvis"], 2])))
           if frames.any() else float("nan")}
    for joint in ("pelvis", "head"):
        sp, sg = peak_down_speed(pred[:, J[joint], 2], fps), peak_down_speed(gt[:, J[joint], 2], fps)
        out[f"impact_speed_{joint}_est"] = sp
        out[f"impact_speed_{joint}_gt"] = sg
        out[f"impact_speed_{joint}_err"] = sp - sg
    return out
