"""The one cache-key helper: every folder under ``artifacts/`` and every cached result is named by a
:func:`digest` of what produced it, most through :func:`stage_key` of the config sections a stage reads
and its inputs' keys, so a change re-runs exactly what it invalidates (``pipeline.stage_keys`` lists the
stages; ``tests/test_pipeline.py`` holds the contract)."""
from __future__ import annotations

import hashlib
import json
from typing import TYPE_CHECKING

if TYPE_CHECKING:   # pandas is imported where a table is hashed: the pose environment (pose/worker.py) has none
    import pandas as pd


def digest(*chunks: str | bytes, n: int = 12) -> str:
    """The first ``n`` hex digits of the sha256 of the concatenated ``chunks`` (text as UTF-8)."""
    h = hashlib.sha256()
    for c in chunks:
        h.update(c.encode() if isinstance(c, str) else c)
    return h.hexdigest()[:n]


def stage_key(*parts) -> str:
    """Short stable hash of JSON-serialisable ``parts`` (sorted keys; the same in every process)."""
    return digest(json.dumps(parts, sort_keys=True, default=str))


def frame_key(df: pd.DataFrame) -> int:
    """Content hash of a table's rows (pandas' row hash summed), order-insensitive within its columns."""
    import pandas as pd

    return pd.util.hash_pandas_object(df, index=False).sum().item()


def index_key(index: pd.DataFrame) -> str:
    """Identity of a trajectory index: its trajectories, splits and frame counts."""
    return stage_key("benchmark", frame_key(index[["traj_id", "split", "n_frames"]]))
