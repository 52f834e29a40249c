"""The windows of one run as the trainer reads them: integer codes per clip row, the train and val rows,
and the per-batch metadata the objective takes.

Row i of the codes is window i of ``windows.csv`` and row i of the clip cache; a batch is an array of
those rows (``sampler.TrajectoryBatchSampler``).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd
import torch

from ..config import Config
from ..seeding import rng
from .methods import MethodSpec
from .phase import phase_buckets, phase_partners


@dataclass
class RunData:
    """What :func:`prepare_data` reads from a run's windows, one entry per clip row."""
    traj: np.ndarray        # (N,) int64 trajectory codes
    label: np.ndarray       # (N,) int64 physics labels (-1 unknown)
    window_ids: np.ndarray  # (N,) object, windows.csv window_id (for messages)
    train_rows: np.ndarray
    val_rows: np.ndarray
    phase: np.ndarray | None = None   # (N,) temporal-phase bucket (phase_view methods only)
    times: torch.Tensor | None = None  # (N,) float window start in s (the objective's time-limited positives)


def prepare_data(cfg: Config, clips, windows: pd.DataFrame, spec: MethodSpec) -> RunData:
    """The :class:`RunData` of ``windows`` for ``spec``: trajectory codes, the label column ``spec`` trains
    on (``-1`` where unknown), the train and val rows, phase buckets for a phase-view method and window
    start times. ``clips`` (N, ...) or None (no clips: metadata only). Raises ``ValueError`` naming the
    missing column or split."""
    w = windows.reset_index(drop=True)
    if clips is not None and len(w) != len(clips):
        raise ValueError(f"clips has {len(clips)} rows but windows has {len(w)} (row i must be window i)")
    for col in ("split", "traj_id"):
        if col not in w.columns:
            raise ValueError(f"windows has no '{col}' column")
    traj, _ = pd.factorize(w["traj_id"].astype(str), sort=True)
    mode = spec.label_column(cfg.train)
    if mode in w.columns:
        label = pd.to_numeric(w[mode], errors="coerce").fillna(-1).astype(np.int64).to_numpy()
    elif spec.uses_labels:
        raise ValueError(f"method {spec.name!r} needs physics labels but windows has no '{mode}' column")
    else:
        label = np.full(len(w), -1, np.int64)
    wid = (w["window_id"] if "window_id" in w.columns else pd.Series(np.arange(len(w)))).to_numpy()
    split = w["split"].astype(str).to_numpy()
    train_rows, val_rows = np.flatnonzero(split == "train"), np.flatnonzero(split == "val")
    if len(train_rows) == 0:
        raise ValueError("windows has no 'train' split rows")
    phase = phase_buckets(w) if spec.phase_view else None
    if cfg.train.traj_pos_dt_s > 0 and "start_s" not in w.columns:
        raise ValueError(f"train.traj_pos_dt_s = {cfg.train.traj_pos_dt_s} needs the windows' 'start_s' column")
    times = torch.tensor(w["start_s"].to_numpy(np.float64)) if "start_s" in w.columns else None   # (N,) copy
    return RunData(traj.astype(np.int64), label, wid, train_rows, val_rows, phase, times)


def batch_meta(rows: np.ndarray, data: RunData) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """(traj, label, window) codes (B,) of a batch ``rows`` (B,); the window code is the clip row index."""
    return (torch.from_numpy(data.traj[rows]), torch.from_numpy(data.label[rows]),
            torch.from_numpy(rows.astype(np.int64)))


def draw_third(spec: MethodSpec, data: RunData, rows: np.ndarray, seed: int, *key) -> np.ndarray | None:
    """The phase-bucket partner table (N,) of ``rows`` for a ``phase_view`` method (None otherwise)."""
    if not spec.phase_view:
        return None
    return phase_partners(rows, data.traj, data.phase, rng(seed, "phase-view", *key))
