"""Fixed-length overlapping windows on each video's own clock (docs/design.md §8, paper §3.5).

A window k of a trajectory covers ``[start_s, end_s) = [k * stride_s, k * stride_s + length_s)``
seconds after the video's first frame, and the frames ``[t0, t1)`` whose timestamps fall in it
(``t0`` = first frame at or after ``start_s``, ``t1`` = first frame at or after ``end_s``). Windows
are kept while ``end_s <= duration``; a video shorter than one window gets a single window at 0.

Time comes from the decoded timestamps when ``make_windows`` is given them (``timestamps`` =
{traj_id: seconds}); otherwise from the index (``meta["duration_s"]`` and ``fps``, i.e. a constant
clock, which the readers measured from the decoded timestamps). A window's clip has
``F = length_s * fps`` frames: sample j is at ``start_s + j / fps`` and takes the decoded frame
nearest in time (:func:`window_frame_indices`, ties to the earlier frame), so variable-frame-rate
videos are resampled on their own clock.
"""
from __future__ import annotations

import json

import numpy as np
import pandas as pd

WINDOW_COLUMNS = ["window_id", "traj_id", "t0", "t1", "start_s", "end_s", "split", "fall", "dataset"]


def n_clip_frames(wcfg) -> int:
    """F, the number of frames sampled into each window's clip."""
    return int(round(wcfg.length_s * wcfg.fps))


def _duration(row, ts: np.ndarray | None) -> float:
    if ts is not None and len(ts):
        rel = np.asarray(ts, dtype=float) - float(ts[0])
        step = float(np.median(np.diff(rel))) if len(rel) > 1 else (1.0 / float(row["fps"]) if row["fps"] else 0.0)
        return float(rel[-1] + step)
    meta = row.get("meta", None)
    if isinstance(meta, str) and meta:
        try:
            d = json.loads(meta).get("duration_s")
            if d:
                return float(d)
        except ValueError:
            pass
    return float(row["n_frames"]) / float(row["fps"])


def _frames_at(times: np.ndarray, row, ts: np.ndarray | None) -> np.ndarray:
    """First frame at or after each time (clamped to n_frames)."""
    n = int(row["n_frames"])
    if ts is not None and len(ts):
        rel = np.asarray(ts, dtype=float) - float(ts[0])
        return np.minimum(np.searchsorted(rel, times - 1e-9, side="left"), len(rel))
    fps = float(row["fps"])
    return np.minimum(np.ceil(times * fps - 1e-6).astype(np.int64), n)


def make_windows(index: pd.DataFrame, wcfg, timestamps: dict | None = None) -> pd.DataFrame:
    """One row per window (columns :data:`WINDOW_COLUMNS` + ``in_fall``: overlaps the fall interval).

    ``timestamps``: {traj_id: decoded timestamps}; when None and ``index.attrs["benchmark_dir"]`` is
    set (an index from :func:`pharl_lib.data.benchmark.build_benchmark`), that folder's
    ``timestamps.npz`` is used. Trajectories without timestamps use the index's constant clock.
    """
    if timestamps is None and index.attrs.get("benchmark_dir"):
        from .benchmark import load_timestamps
        timestamps = load_timestamps(index.attrs["benchmark_dir"])
    out = []
    L, S = float(wcfg.length_s), float(wcfg.stride_s)
    for _, row in index.iterrows():
        ts = None if timestamps is None else timestamps.get(row["traj_id"])
        dur = _duration(row, ts)
        n_win = int(np.floor((dur - L) / S + 1e-9)) + 1 if dur >= L - 1e-9 else 1
        n_win = max(n_win, 1)
        starts = np.arange(n_win) * S
        ends = starts + L
        t0 = _frames_at(starts, row, ts)
        t1 = np.maximum(_frames_at(ends, row, ts), np.minimum(t0 + 1, int(row["n_frames"])))
        fs, fe = row.get("fall_start"), row.get("fall_end")
        known = fs is not None and fe is not None and not pd.isna(fs) and not pd.isna(fe)
        for k in range(n_win):
            rec = {"window_id": f"{row['traj_id']}-w{k:04d}", "traj_id": row["traj_id"],
                   "t0": int(t0[k]), "t1": int(t1[k]), "start_s": round(float(starts[k]), 6),
                   "end_s": round(float(ends[k]), 6), "split": row.get("split", ""),
                   "fall": bool(row["fall"]), "dataset": row["dataset"]}
            rec["in_fall"] = bool(known and t0[k] < int(fe) and int(fs) < t1[k])
            out.append(rec)
    df = pd.DataFrame(out, columns=WINDOW_COLUMNS + ["in_fall"])
    return df


def window_frame_indices(window_row, timestamps: np.ndarray, wcfg) -> np.ndarray:
    """Decoded-frame index (int64, (F,)) for each of the window's F sample times, nearest by timestamp.

    ``timestamps``: the video's decoded timestamps (s); times are taken relative to its first frame.
    """
    ts = np.asarray(timestamps, dtype=float)
    if len(ts) == 0:
        raise ValueError("window_frame_indices: empty timestamps")
    rel = ts - ts[0]
    F = n_clip_frames(wcfg)
    t = float(window_row["start_s"]) + np.arange(F) / float(wcfg.fps)
    return nearest_frames(rel, t)


def nearest_frames(rel: np.ndarray, t: np.ndarray) -> np.ndarray:
    """For sorted times ``rel`` (T,), the index nearest to each query in ``t``; ties to the earlier."""
    i = np.searchsorted(rel, t, side="left")
    i = np.clip(i, 0, len(rel) - 1)
    prev = np.clip(i - 1, 0, len(rel) - 1)
    take_prev = (i > 0) & ((t - rel[prev]) <= (rel[i] - t))
    return np.where(take_prev, prev, i).astype(np.int64)
