"""Shared pieces of the real-dataset readers: index columns, the read report, video scanning, layout errors.

Conventions used by every reader (docs/design.md §5):

- ``video`` is relative to the dataset root (POSIX separators); the index holds no absolute path.
- ``fps`` is measured from the decoded timestamps (frames / span), so variable-frame-rate clips get
  their true mean rate; the container's nominal rate is kept in ``meta["nominal_fps"]``.
- ``n_frames`` is the number of frames OpenCV actually decodes (not ``CAP_PROP_FRAME_COUNT``).
- ``fall_start`` / ``fall_end`` are 0-based frame indices on the decoded video, half-open
  ``[fall_start, fall_end)`` like windows' ``[t0, t1)``; NaN when unknown. What the annotation said in
  its own units is kept in ``meta``.
- Problems are recorded as report rows ``(dataset, file, reason, action)`` with action in
  ``{skipped, repaired, assumed}``; one bad file never stops the others.
"""
from __future__ import annotations

import json
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from ...errors import PharlError
from ...video import VideoError, iter_frames, probe_video

INDEX_COLUMNS = ["traj_id", "dataset", "subject", "video", "fps", "n_frames", "width", "height",
                 "fall", "fall_start", "fall_end", "split", "meta"]
REPORT_COLUMNS = ["dataset", "file", "reason", "action"]
ACTIONS = ("skipped", "repaired", "assumed")
VIDEO_EXTS = (".avi", ".mp4", ".mov", ".mkv", ".mpg", ".mpeg")


class LayoutError(PharlError, ValueError):
    """A dataset root matches none of the layouts a reader knows; the message lists those tried."""


class Report:
    """Collects report rows; ``frame()`` gives the report DataFrame."""

    def __init__(self, dataset: str, root: Path):
        self.dataset = dataset
        self.root = Path(root)
        self.rows: list[dict] = []

    def add(self, file, reason: str, action: str) -> None:
        if action not in ACTIONS:
            raise ValueError(f"report action {action!r} not in {ACTIONS}")
        self.rows.append({"dataset": self.dataset, "file": self.rel(file) if file is not None else "",
                          "reason": reason, "action": action})

    def rel(self, path) -> str:
        p = Path(path)
        try:
            return p.relative_to(self.root).as_posix()
        except ValueError:
            return p.as_posix() if not p.is_absolute() else p.name

    def frame(self) -> pd.DataFrame:
        return pd.DataFrame(self.rows, columns=REPORT_COLUMNS)


@dataclass
class VideoScan:
    """What decoding a video once tells: its own clock and size."""

    timestamps: np.ndarray            # float64 (T,) seconds, decoder timestamps
    width: int
    height: int
    nominal_fps: float
    container_frames: int
    notes: list = field(default_factory=list)

    @property
    def n_frames(self) -> int:
        return int(len(self.timestamps))

    @property
    def fps(self) -> float:
        ts = self.timestamps
        if len(ts) >= 2 and ts[-1] > ts[0]:
            return float((len(ts) - 1) / (ts[-1] - ts[0]))
        return float(self.nominal_fps or 0.0)

    @property
    def duration_s(self) -> float:
        """Time covered by the frames: last timestamp plus one mean frame period, from the first."""
        ts = self.timestamps
        if len(ts) == 0:
            return 0.0
        step = 1.0 / self.fps if self.fps > 0 else 0.0
        return float(ts[-1] - ts[0] + step)

    @property
    def vfr(self) -> bool:
        """Variable frame rate: frame intervals spread by more than 10 % of their median."""
        d = np.diff(self.timestamps)
        if len(d) < 2:
            return False
        med = float(np.median(d))
        return bool(med > 0 and (d.max() - d.min()) > 0.1 * med)

    def frame_at(self, t_s: float) -> int:
        """Index of the first frame whose timestamp (relative to the first frame) is >= ``t_s`` (clamped)."""
        rel = self.timestamps - self.timestamps[0]
        return int(min(np.searchsorted(rel, t_s - 1e-6, side="left"), self.n_frames))


def scan_video(path: Path | str) -> VideoScan:
    """Decode ``path`` once (frames resized tiny, then dropped) to get its true frame count and clock.

    Raises :class:`VideoError` (naming the file) when it cannot be opened or yields no frame. A video
    whose decoded count falls short of the container's count is returned with a note (truncated).
    """
    path = Path(path)
    if not path.is_file():
        raise VideoError(f"{path}: file not found")
    if path.stat().st_size == 0:
        raise VideoError(f"{path}: empty file")
    meta = probe_video(path)
    ts = []
    try:
        for t, _ in iter_frames(path, lazy=True):     # lazy: frames never converted
            ts.append(t)
    except VideoError:
        raise
    except Exception as exc:  # OpenCV errors mid-stream: keep what was decoded
        if not ts:
            raise VideoError(f"{path}: decode failed ({exc})") from exc
        notes = [f"decode stopped after {len(ts)} frames ({exc})"]
    else:
        notes = []
    if meta["width"] <= 0 or meta["height"] <= 0:
        raise VideoError(f"{path}: no frame size in the container")
    scan = VideoScan(np.asarray(ts, dtype=np.float64), meta["width"], meta["height"], meta["fps"],
                     meta["n_frames"], notes)
    if scan.container_frames > 0 and scan.n_frames < scan.container_frames - 1:
        scan.notes.append(f"truncated: decoded {scan.n_frames} of {scan.container_frames} frames "
                          f"the container announces; using the decoded count")
    return scan


def scan_or_report(path: Path, report: Report) -> VideoScan | None:
    """``scan_video`` that records an unreadable video as ``skipped`` and a truncated one as ``repaired``."""
    try:
        scan = scan_video(path)
    except VideoError as exc:
        report.add(path, f"unreadable video: {str(exc).split(': ', 1)[-1]}", "skipped")
        return None
    for note in scan.notes:
        report.add(path, note, "repaired")
    return scan


def video_row(*, traj_id: str, dataset: str, subject: str, video: str, scan: VideoScan, fall: bool,
              fall_start=None, fall_end=None, meta: dict | None = None) -> dict:
    """One trajectory-index row from a scan; ``meta`` gets the clock facts (nominal fps, duration, VFR)."""
    m = dict(meta or {})
    m.setdefault("nominal_fps", round(float(scan.nominal_fps), 4))
    m.setdefault("duration_s", round(scan.duration_s, 4))
    m.setdefault("vfr", scan.vfr)
    m.setdefault("t_first", round(float(scan.timestamps[0]), 6))
    m.setdefault("container_frames", int(scan.container_frames))
    return {
        "traj_id": traj_id, "dataset": dataset, "subject": subject, "video": video,
        "fps": round(scan.fps, 6), "n_frames": scan.n_frames, "width": scan.width, "height": scan.height,
        "fall": bool(fall),
        "fall_start": np.nan if fall_start is None else int(fall_start),
        "fall_end": np.nan if fall_end is None else int(fall_end),
        "split": "", "meta": json.dumps(m, sort_keys=True, default=_json_default),
        "_ts": scan.timestamps,
    }


def index_frame(rows: list[dict], timestamps: dict | None = None) -> pd.DataFrame:
    """Rows → index DataFrame (sorted by traj_id); each row's decoded timestamps go into ``timestamps``
    ({traj_id: array}) when a dict is given."""
    if timestamps is not None:
        timestamps.update({r["traj_id"]: r["_ts"] for r in rows if "_ts" in r})
    df = pd.DataFrame(rows, columns=INDEX_COLUMNS)
    if len(df):
        df = df.sort_values("traj_id", kind="stable").reset_index(drop=True)
    df["fall"] = df["fall"].astype(bool)
    for c in ("fall_start", "fall_end"):
        df[c] = df[c].astype("Int64") if len(df) else df[c].astype("Int64")
    df["n_frames"] = df["n_frames"].astype(int)
    df["width"] = df["width"].astype(int)
    df["height"] = df["height"].astype(int)
    df["subject"] = df["subject"].fillna("").astype(str)
    df["split"] = df["split"].fillna("").astype(str)
    dup = df["traj_id"][df["traj_id"].duplicated()]
    if len(dup):
        raise ValueError(f"duplicate traj_id in the index: {sorted(set(dup))[:5]}")
    return df


def natural_key(s: str):
    """Sort key that orders embedded numbers numerically (``Subject.2`` before ``Subject.10``)."""
    return [int(t) if t.isdigit() else t.lower() for t in re.split(r"(\d+)", s)]


def norm_name(s: str) -> str:
    """Folder-name normal form: lower case, runs of spaces/underscores/dots/hyphens removed."""
    return re.sub(r"[\s_.\-]+", "", s.strip().lower())


def rel_posix(path: Path, root: Path) -> str:
    return Path(path).relative_to(root).as_posix()


def check_root(root, dataset: str) -> Path:
    root = Path(root)
    if not root.is_dir():
        raise LayoutError(f"{dataset} root {root} is not a directory")
    return root


def _json_default(o):
    if isinstance(o, np.integer):
        return int(o)
    if isinstance(o, np.floating):
        return float(o)
    if isinstance(o, np.bool_):
        return bool(o)
    if isinstance(o, (np.ndarray,)):
        return o.tolist()
    return str(o)
