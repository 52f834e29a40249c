"""Temporal-phase buckets and the SimSiam third view (paper §4.3: "one additional motion-equivalent view
sampled from a coarse temporal-phase bucket (early/mid/late)").

The paper fixes the three buckets and that the extra view comes from the anchor's bucket; it does not
say how the bucket is computed nor what "motion-equivalent" means beyond it. This project's choice
(docs/objectives.md §4, marked there as inferred):

- bucket = tertile of the window centre's normalised time on its trajectory: ``u = (centre - first
  start) / (last end - first start)`` over the trajectory's windows, ``bucket = min(2, floor(3 u))``
  (0 early, 1 mid, 2 late). The trajectory's own clock is used, not an impact frame, because every
  dataset has one and no-fall trajectories have no impact;
- the third view is a *different* window of the same trajectory in the same bucket, drawn uniformly
  within the same split; a window alone in its bucket uses itself (a third augmentation of the anchor).

Partners are drawn once per epoch for every row (a pure function of ``(seed, key, epoch)``), so a
resumed run sees the same third views.
"""
from __future__ import annotations

import numpy as np
import pandas as pd

EARLY, MID, LATE = 0, 1, 2


def phase_buckets(windows: pd.DataFrame) -> np.ndarray:
    """(N,) int64 bucket per window row (0 early / 1 mid / 2 late) from ``traj_id``, ``start_s``, ``end_s``."""
    missing = [c for c in ("traj_id", "start_s", "end_s") if c not in windows.columns]
    if missing:
        raise ValueError(f"temporal-phase buckets need window columns {missing} (have {list(windows.columns)})")
    w = windows.reset_index(drop=True)
    start = w["start_s"].to_numpy(float)                                   # (N,)
    end = w["end_s"].to_numpy(float)                                       # (N,)
    g = w.groupby(w["traj_id"].astype(str))
    lo = g["start_s"].transform("min").to_numpy(float)                     # (N,) trajectory's first start
    hi = g["end_s"].transform("max").to_numpy(float)                       # (N,) trajectory's last end
    span = np.where(hi > lo, hi - lo, 1.0)
    u = np.where(hi > lo, (0.5 * (start + end) - lo) / span, 0.5)          # (N,) centre in [0, 1]
    return np.minimum(2, np.floor(3 * np.clip(u, 0.0, 1.0))).astype(np.int64)


def phase_partners(rows: np.ndarray, traj: np.ndarray, phase: np.ndarray, g: np.random.Generator) -> np.ndarray:
    """Partner row per row of ``rows``: another row of the same trajectory and bucket (itself if none).

    ``rows``: (n,) global row indices of one split; ``traj``, ``phase``: (N,) codes of all rows. Returns
    an (N,) int64 table (``-1`` outside ``rows``) so a batch's partners are ``table[batch_rows]``.
    """
    rows = np.asarray(rows, dtype=np.int64)
    table = np.full(len(traj), -1, dtype=np.int64)                           # (N,)
    if len(rows) == 0:
        return table
    key = traj[rows] * 3 + phase[rows]                                     # (n,) one code per (trajectory, bucket)
    order = np.argsort(key, kind="stable")
    sorted_key = key[order]
    bounds = np.flatnonzero(np.diff(sorted_key)) + 1
    for grp in np.split(order, bounds):                                    # local indices of one bucket
        members = rows[grp]                                                # (m,) global rows
        m = len(members)
        if m == 1:
            table[members] = members
            continue
        # uniform over the other m - 1 members: draw in [0, m-1) and skip the row itself
        pick = g.integers(0, m - 1, size=m)                                # (m,)
        pick = pick + (pick >= np.arange(m))
        table[members] = members[pick]
    return table
