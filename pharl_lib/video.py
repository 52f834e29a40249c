"""Video I/O with OpenCV: the one reader path for SimFall and real videos alike.

Frames are returned RGB uint8 (T, H, W, 3). Time comes from the decoder's own timestamps, so videos
with a variable frame rate are timed correctly.
"""
from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from .errors import PharlError


class VideoError(PharlError, IOError):
    """A video cannot be opened or decoded; the message names the file and the reason."""


def write_video(path: Path | str, frames: np.ndarray, fps: float) -> None:
    """Write RGB uint8 frames (T, H, W, 3) as an mp4 (codec mp4v)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    t, h, w, _ = frames.shape
    tmp = path.with_name(f".{path.stem}.tmp{path.suffix}")
    writer = cv2.VideoWriter(str(tmp), cv2.VideoWriter_fourcc(*"mp4v"), float(fps), (w, h))
    if not writer.isOpened():
        raise VideoError(f"{path}: OpenCV could not open a writer")
    for f in frames:
        writer.write(cv2.cvtColor(f, cv2.COLOR_RGB2BGR))
    writer.release()
    tmp.replace(path)


def probe_video(path: Path | str) -> dict:
    """Container metadata: fps, n_frames (as the container reports it), width, height."""
    cap = cv2.VideoCapture(str(path))
    if not cap.isOpened():
        raise VideoError(f"{path}: cannot open video")
    try:
        return {
            "fps": float(cap.get(cv2.CAP_PROP_FPS)),
            "n_frames": int(cap.get(cv2.CAP_PROP_FRAME_COUNT)),
            "width": int(cap.get(cv2.CAP_PROP_FRAME_WIDTH)),
            "height": int(cap.get(cv2.CAP_PROP_FRAME_HEIGHT)),
        }
    finally:
        cap.release()


class LazyFrame:
    """A decoded frame whose resize + RGB conversion runs only when called (then cached).

    Yielded by ``iter_frames(..., lazy=True)`` so a consumer that needs few of the decoded frames
    (the clip cache) pays the conversion only for those; ``frame()`` equals the eager frame exactly.
    """

    __slots__ = ("_bgr", "_size", "_rgb")

    def __init__(self, bgr: np.ndarray, size):
        self._bgr, self._size, self._rgb = bgr, size, None

    def __call__(self) -> np.ndarray:
        if self._rgb is None:
            self._rgb = _to_rgb(self._bgr, self._size)
            self._bgr = None
        return self._rgb


def _to_rgb(bgr: np.ndarray, size) -> np.ndarray:
    if size is not None and (bgr.shape[1], bgr.shape[0]) != tuple(size):
        bgr = cv2.resize(bgr, tuple(size), interpolation=cv2.INTER_AREA)
    return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)


def iter_frames(path: Path | str, size: tuple[int, int] | None = None, lazy: bool = False):
    """Yield (timestamp_s, RGB frame) for each decoded frame; ``size`` = (width, height) resizes.

    ``lazy=True`` yields (timestamp_s, :class:`LazyFrame`) instead: call it for the frame.
    """
    cap = cv2.VideoCapture(str(path))
    if not cap.isOpened():
        raise VideoError(f"{path}: cannot open video")
    fps = cap.get(cv2.CAP_PROP_FPS) or 0.0
    i = 0
    try:
        while True:
            ok, bgr = cap.read()
            if not ok:
                break
            ts = cap.get(cv2.CAP_PROP_POS_MSEC) / 1000.0
            if (ts <= 0 and i > 0) or not np.isfinite(ts):
                ts = i / fps if fps > 0 else float(i)
            yield ts, (LazyFrame(bgr, size) if lazy else _to_rgb(bgr, size))
            i += 1
    finally:
        cap.release()
    if i == 0:
        raise VideoError(f"{path}: no frame could be decoded")


def read_video(path: Path | str, size: tuple[int, int] | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Decode a whole video: (frames uint8 (T, H, W, 3) RGB, timestamps float64 (T,) in seconds)."""
    ts, frames = [], []
    for t, f in iter_frames(path, size):
        ts.append(t)
        frames.append(f)
    return np.stack(frames), np.asarray(ts, dtype=np.float64)


def sample_frames(path: Path | str, k: int = 6, start_s: float = 0.0, end_s: float | None = None):
    """``k`` frames evenly spread over [start_s, end_s] of a video: (frames (k, H, W, 3), times (k,))."""
    frames, ts = read_video(path)
    end_s = ts[-1] if end_s is None else min(end_s, ts[-1])
    want = np.linspace(start_s, end_s, k)
    idx = np.clip(np.searchsorted(ts, want), 0, len(ts) - 1)
    return frames[idx], ts[idx]
