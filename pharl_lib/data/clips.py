"""Clip cache: every window's frames decoded, resized and stored in one memory-mapped uint8 array.

``clips.npy`` has shape (N_windows, F, H, W, 3) RGB, row i = ``windows`` row i, F = ``length_s * fps``,
H × W = ``clips.height × clips.width``. Each video is decoded **once**, frames resized at decode time
(:func:`pharl_lib.video.iter_frames`, ``lazy=True``: the resize and RGB conversion run only for
frames some window sample uses); a frame is written straight into every (window, sample) slot it is
the nearest frame of, so only the previous and the current decoded frame are in memory.
The selection equals :func:`pharl_lib.data.windows.window_frame_indices` on the decoded timestamps.

Atomic and resumable: the array is filled in ``.clips.partial.npy`` (``np.lib.format.open_memmap``)
with a per-window status file (``.clips.status.npy``: 0 pending, 1 ok, 2 failed) saved, after a
flush of the array, every ``CHECKPOINT_S`` seconds at a video boundary; a killed run resumes at the
first video not checkpointed; the finished array is renamed onto
``clips.npy``. Unreadable videos are recorded in ``clips_report.csv`` and their windows get
``clip_ok = False`` in ``clips_windows.csv`` (their rows stay zero); the batch goes on.

With ``clips.crop = "person"`` each window is cut around the person instead of showing the whole frame
(:func:`fill_video_crops`, :mod:`pharl_lib.data.person_box`): the video is decoded whole, the person is
tracked by background subtraction, and each window's crop box goes to ``clips_windows.csv``
(``crop_x0 .. crop_y1``, source pixels) and each video's per-frame boxes to ``boxes/<traj_id>.npz``.
A video where the track never finds the person (an empty room, a uniform frame) is no error: its boxes
are the whole frame, and its windows' crops that frame grown by the margin (edge pixels repeat; kept so
that clips stay byte-identical to earlier caches). ``clips_windows.csv`` then also holds
``person_found`` (the share of a window's clip frames where the track found the person) and
``clip_flag`` (``"no_person"`` where it found the person in none of them; the crop is then around the
whole frame, or, when the person is found elsewhere in the video, the nearest detection's box);
``clips.json`` counts ``windows_without_person`` and ``videos_without_person`` (videos with no
detection at all, each also a ``whole_frame`` row of ``clips_report.csv``).
"""
from __future__ import annotations

import json
import os
import time
from pathlib import Path

import numpy as np
import pandas as pd

from ..keys import digest
from ..outcomes import LABEL_MODES
from ..paths import write_csv, write_json
from ..video import VideoError, iter_frames
from .windows import n_clip_frames

CLIPS_FILE = "clips.npy"
CHECKPOINT_S = 2.0      # flush the array + save the status at most this often (and at the end)


def _key(windows: pd.DataFrame, F: int, H: int, W: int, crop: tuple = ("full",)) -> str:
    chunks = [f"{F},{H},{W},{len(windows)}"]
    if tuple(crop) != ("full",):
        chunks.append(repr(tuple(crop)))
    chunks += ["\n".join(map(str, windows[c].tolist())) for c in ("window_id", "traj_id", "start_s")]
    return digest(*chunks, n=16)


def _save_status(path: Path, status: np.ndarray) -> None:
    tmp = path.with_name(path.name + ".tmp.npy")
    np.save(tmp, status)
    os.replace(tmp, path)


def _call_path_fn(fn, row) -> Path:
    return Path(fn(row))


def fill_video_clips(out: np.ndarray, rows: np.ndarray, starts: np.ndarray, path: Path, F: int, fps: float,
                     size: tuple[int, int]) -> int:
    """Decode ``path`` once and write the nearest frame of each sample time into ``out[rows[w], j]``.

    Sample j of window w is at ``starts[w] + j / fps`` seconds after the first frame. Returns the number
    of decoded frames. Raises :class:`VideoError` when the video cannot be decoded.
    """
    t = (starts[:, None] + np.arange(F)[None, :] / fps).ravel()          # (W*F,)
    slot_row = np.repeat(rows, F)
    slot_j = np.tile(np.arange(F), len(rows))
    order = np.argsort(t, kind="stable")
    t, slot_row, slot_j = t[order], slot_row[order], slot_j[order]
    p = 0
    n = len(t)
    prev_frame = None
    prev_rel = None
    t_first = None
    i = -1
    for i, (ts, frame) in enumerate(iter_frames(path, size, lazy=True)):
        if t_first is None:
            t_first = ts
        rel = ts - t_first
        while p < n and t[p] <= rel:
            use_prev = prev_frame is not None and (t[p] - prev_rel) <= (rel - t[p])
            out[slot_row[p], slot_j[p]] = prev_frame() if use_prev else frame()
            p += 1
        prev_frame, prev_rel = frame, rel
        if p >= n:
            break
    if prev_frame is None:
        raise VideoError(f"{path}: no frame could be decoded")
    while p < n:                      # samples after the last frame take the last frame
        out[slot_row[p], slot_j[p]] = prev_frame()
        p += 1
    return i + 1


def fill_video_crops(out: np.ndarray, rows: np.ndarray, starts: np.ndarray, path: Path, F: int, fps: float,
                     size: tuple[int, int], margin: float, min_frac: float, pose=None,
                     fit: str = "pad") -> tuple[np.ndarray, dict]:
    """Person-centred clips: decode ``path`` whole, track the person (:mod:`.person_box`), cut each
    window's frames to one crop box and resize to ``size`` = (width, height), into ``out[rows[w], j]``.

    Returns ``(crop_boxes (W, 4) in source pixels, track)`` where ``track`` is
    :func:`~pharl_lib.data.person_box.track_person`'s output plus the decoded ``timestamps``. When the
    track finds the person in no frame, its boxes are the whole frame and every crop is that box grown by
    ``margin`` (a crop larger than the frame is centred on it, edge pixels repeat; with ``fit="inside"`` it
    shrinks to the frame instead, :func:`~pharl_lib.data.person_box.window_crop_box`).

    ``pose`` (a :class:`~pharl_lib.pose.blazepose.PoseTrack` of the same video, or None): the boxes come from
    its 2D landmarks (:func:`~pharl_lib.data.person_box.landmark_boxes`) where it has a pose, from the
    background-subtraction track elsewhere (:func:`~pharl_lib.data.person_box.merge_tracks`; ``track`` then
    also holds ``source``: 2 landmarks, 1 background subtraction, 0 the nearest frame with either). A pose
    track with no pose in any frame gives whole-frame windows (``found`` all False, so they are flagged).
    """
    from .person_box import crop_resize, landmark_boxes, merge_tracks, track_person, window_crop_box
    from .windows import nearest_frames

    ts, frames = [], []
    for t, f in iter_frames(path):
        ts.append(t)
        frames.append(f)
    if not frames:
        raise VideoError(f"{path}: no frame could be decoded")
    frames = np.stack(frames)                                            # (T, H0, W0, 3)
    ts = np.asarray(ts, float)
    track = track_person(frames)
    rel = ts - ts[0]
    H0, W0 = frames.shape[1:3]
    if pose is not None and not np.asarray(pose.detected).any():     # the pose found no one: whole frames
        track = {"boxes": np.tile([0.0, 0.0, float(W0), float(H0)], (len(ts), 1)), "found": np.zeros(len(ts), bool),
                 "area": np.zeros(len(ts)), "threshold": track.get("threshold", np.nan),
                 "source": np.zeros(len(ts), np.int8)}
    elif pose is not None:
        lm = landmark_boxes(pose.image, pose.visibility, pose.detected, W0, H0)
        if len(lm["found"]) != len(ts):            # another decode of the video: match frames by time
            pts = np.asarray(pose.timestamps, float)
            k = nearest_frames(pts - pts[0], rel) if len(pts) else np.zeros(0, int)
            lm = {"boxes": lm["boxes"][k], "found": lm["found"][k]} if len(pts) else \
                {"boxes": np.zeros((len(ts), 4)), "found": np.zeros(len(ts), bool)}
        track = merge_tracks(lm, track)
    crops = np.zeros((len(rows), 4))
    for w, (r, s0) in enumerate(zip(rows, starts)):
        idx = nearest_frames(rel, s0 + np.arange(F) / fps)               # (F,) decoded frame per sample
        crops[w] = window_crop_box(track["boxes"][idx], (W0, H0), size[0] / size[1], margin, min_frac, fit)
        for j, k in enumerate(idx):
            out[r, j] = crop_resize(frames[k], crops[w], size)
    track["timestamps"] = ts
    return crops, track


def window_person_share(track: dict, starts: np.ndarray, F: int, fps: float) -> np.ndarray:
    """Per window (start ``starts[w]`` s after the first frame): the share of its ``F`` clip frames
    (sampled at ``fps``) where ``track`` (:func:`fill_video_crops`'s, with ``timestamps``) found the person."""
    from .windows import nearest_frames

    ts = np.asarray(track["timestamps"], float)
    found = np.asarray(track["found"], bool)
    rel = ts - ts[0]
    return np.array([found[nearest_frames(rel, s0 + np.arange(F) / fps)].mean() for s0 in np.asarray(starts, float)],
                    dtype=float).reshape(-1)


def crop_settings(clips_cfg) -> tuple:
    """The crop settings a clip cache is cut with (part of its key): ``("full",)`` or ``("person", margin,
    min_frac)``, plus the person source and fit where they are not the defaults that cut older caches."""
    crop = str(getattr(clips_cfg, "crop", "full"))
    if crop == "full":
        return ("full",)
    out = (crop, float(clips_cfg.crop_margin), float(clips_cfg.crop_min_frac))
    source, fit = getattr(clips_cfg, "person_source", "background"), getattr(clips_cfg, "crop_fit", "pad")
    return out + ((str(source), str(fit)) if (source, fit) != ("background", "pad") else ())


def build_clip_cache(windows: pd.DataFrame, index: pd.DataFrame, cfg, out_dir, video_path_fn, pose_tracks=None) -> Path:
    """Fill ``out_dir/clips.npy`` for ``windows`` (see the module docstring); returns its path.

    ``video_path_fn(index_row) -> path`` locates a trajectory's video (e.g.
    ``lambda r: benchmark.video_path(r, cfg)``). ``pose_tracks(traj_id)``: that video's pose track
    (:class:`~pharl_lib.pose.blazepose.PoseTrack`) or None; with ``clips.person_source = "pose"`` its 2D
    landmarks place the person crops (a video without one falls back to background subtraction).
    """
    from tqdm.auto import tqdm

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    W, H = int(cfg.clips.width), int(cfg.clips.height)
    F = n_clip_frames(cfg.windows)
    fps = float(cfg.windows.fps)
    windows = windows.reset_index(drop=True)
    N = len(windows)
    crop = str(getattr(cfg.clips, "crop", "full"))
    crop_args = crop_settings(cfg.clips)
    fit = str(getattr(cfg.clips, "crop_fit", "pad"))
    use_pose = crop != "full" and getattr(cfg.clips, "person_source", "background") == "pose" and pose_tracks is not None
    key = _key(windows, F, H, W, crop_args)
    final = out_dir / CLIPS_FILE
    info_path = out_dir / "clips.json"
    if final.exists() and info_path.exists():
        try:
            if json.loads(info_path.read_text()).get("key") == key:
                return final
        except ValueError:
            pass
    partial = out_dir / ".clips.partial.npy"
    status_path = out_dir / ".clips.status.npy"
    pkey_path = out_dir / ".clips.partial.json"
    shape = (N, F, H, W, 3)
    resume = (partial.exists() and status_path.exists() and pkey_path.exists()
              and json.loads(pkey_path.read_text()).get("key") == key)
    if resume:
        mm = np.lib.format.open_memmap(partial, mode="r+")
        status = np.load(status_path)
        if mm.shape != shape or status.shape != (N,):
            resume = False
            del mm
    if not resume:
        mm = np.lib.format.open_memmap(partial, mode="w+", dtype=np.uint8, shape=shape)
        status = np.zeros(N, dtype=np.int8)
        _save_status(status_path, status)
        write_json(pkey_path, {"key": key, "shape": list(shape)})
    report_path = out_dir / ".clips.partial_report.csv"
    report = pd.read_csv(report_path).to_dict("records") if resume and report_path.exists() else []
    by_traj = {r["traj_id"]: r for _, r in index.iterrows()}
    groups = windows.groupby("traj_id", sort=False).indices
    pending = [tid for tid, rows in groups.items() if (status[rows] == 0).any()]
    boxes_dir = out_dir / "boxes"
    crop_path = out_dir / ".clips.partial_crops.npy"
    crops = np.load(crop_path) if resume and crop_path.exists() else np.full((N, 4), np.nan)
    person = np.full(N, np.nan)        # share of each window's clip frames with the person found (crop != "full")
    last_ckpt = time.monotonic()
    for tid in tqdm(pending, desc="clips", unit="video", disable=None):
        rows = np.asarray(groups[tid], dtype=np.int64)
        row = by_traj.get(tid)
        if row is None:
            report.append({"dataset": str(windows.loc[rows[0], "dataset"]), "file": "", "traj_id": tid,
                           "reason": "trajectory not in the index", "action": "skipped"})
            status[rows] = 2
            _save_status(status_path, status)
            write_csv(report_path, pd.DataFrame(report, columns=["dataset", "file", "traj_id", "reason", "action"]))
            continue
        try:
            path = _call_path_fn(video_path_fn, row)
            starts = windows.loc[rows, "start_s"].to_numpy(dtype=float)
            if crop == "full":
                fill_video_clips(mm, rows, starts, path, F, fps, (W, H))
            else:
                pose = pose_tracks(tid) if use_pose else None
                crops[rows], track = fill_video_crops(mm, rows, starts, path, F, fps, (W, H),
                                                      *crop_args[1:3], pose=pose, fit=fit)
                boxes_dir.mkdir(exist_ok=True)
                np.savez(boxes_dir / f"{tid}.npz", **track)
                person[rows] = window_person_share(track, starts, F, fps)
            status[rows] = 1
        except Exception as exc:  # noqa: BLE001 (any decoder failure: record, go on)
            reason = str(exc).split(": ", 1)[-1] if isinstance(exc, VideoError) else f"{type(exc).__name__}: {exc}"
            report.append({"dataset": row["dataset"], "file": str(row["video"]), "traj_id": tid,
                           "reason": f"unreadable video: {reason}", "action": "skipped"})
            mm[rows] = 0
            status[rows] = 2
            write_csv(report_path, pd.DataFrame(report, columns=["dataset", "file", "traj_id", "reason", "action"]))
        if time.monotonic() - last_ckpt >= CHECKPOINT_S:
            mm.flush()
            if crop != "full":
                np.save(crop_path, crops)
            _save_status(status_path, status)
            last_ckpt = time.monotonic()
    mm.flush()
    del mm
    failed = set(windows.loc[status == 2, "traj_id"])
    report = list({r["traj_id"]: r for r in report if r["traj_id"] in failed}.values())
    ok = status == 1
    # the windows' identity and clip status; not their labels, which the clips key does not hash (a cache
    # built under other labelling settings would otherwise carry stale label columns)
    wout = windows.drop(columns=[c for c in windows.columns if c in _LABEL_COLUMNS or c.startswith("gt_")])
    wout["clip_ok"] = ok
    info = {}
    if crop != "full":
        for j, c in enumerate(("crop_x0", "crop_y0", "crop_x1", "crop_y1")):
            wout[c] = crops[:, j]
        _fill_person_share(person, ok, windows, boxes_dir, F, fps)   # videos done before a resume
        no_person = ok & (person == 0)
        wout["person_found"] = person.round(4)
        wout["clip_flag"] = np.where(no_person, "no_person", "")
        nobody = [tid for tid, rows in groups.items() if ok[rows].all() and (person[rows] == 0).all()
                  and not _found_any(boxes_dir / f"{tid}.npz")]
        for tid in nobody:     # the person is in no frame of the video: every crop is the whole frame
            row = by_traj[tid]
            report.append({"dataset": row["dataset"], "file": str(row["video"]), "traj_id": tid,
                           "reason": "no person found in any frame: its windows' crops are the whole frame "
                                     "(clip_flag no_person)", "action": "whole_frame"})
        info = {"windows_without_person": int(no_person.sum()), "videos_without_person": len(nobody)}
    write_csv(out_dir / "clips_windows.csv", wout)
    write_csv(out_dir / "clips_report.csv",
              pd.DataFrame(report, columns=["dataset", "file", "traj_id", "reason", "action"]))
    os.replace(partial, final)
    write_json(info_path, {"key": key, "shape": list(shape), "F": F, "fps": fps, "n_ok": int(ok.sum()),
                           "n_failed": int((~ok).sum()), "bytes": int(final.stat().st_size), **info})
    for p in (status_path, pkey_path, report_path, crop_path):
        if p.exists():
            p.unlink()
    return final


def _found_any(path: Path) -> bool:
    with np.load(path) as z:
        return bool(z["found"].any())


def _fill_person_share(person: np.ndarray, ok: np.ndarray, windows: pd.DataFrame, boxes_dir: Path, F: int,
                       fps: float) -> None:
    """``person`` of the ok windows still NaN (their video was cut before a resume), from ``boxes/``."""
    todo = ok & np.isnan(person)
    for tid, rows in windows[todo].groupby("traj_id", sort=False).indices.items():
        rows = np.flatnonzero(todo)[rows]
        with np.load(boxes_dir / f"{tid}.npz") as z:
            track = {"timestamps": z["timestamps"], "found": z["found"]}
        person[rows] = window_person_share(track, windows.loc[rows, "start_s"].to_numpy(float), F, fps)


_LABEL_COLUMNS = (*LABEL_MODES, "label_flag")


def load_clips(path) -> np.memmap:
    """The cache read-only, memory-mapped: uint8 (N_windows, F, H, W, 3). ``path`` = file or its folder."""
    path = Path(path)
    if path.is_dir():
        path = path / CLIPS_FILE
    if not path.exists():
        raise FileNotFoundError(f"{path}: clip cache not built")
    return np.load(path, mmap_mode="r")


def load_clip_status(out_dir) -> pd.DataFrame:
    """``clips_windows.csv``: the windows with their ``clip_ok`` flag."""
    return pd.read_csv(Path(out_dir) / "clips_windows.csv")
