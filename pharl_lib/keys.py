"""The one stage-key helper: every stage folder under ``artifacts/`` is named by :func:`stage_key` of what
the stage reads (config sections, its inputs' keys), so a change re-runs exactly what it invalidates
(``pipeline.stage_keys`` lists them; ``tests/test_pipeline.py`` holds the contract)."""
from __future__ import annotations

import hashlib
import json

import pandas as pd


def stage_key(*parts) -> str:
    """Short stable hash of JSON-serialisable ``parts`` (sorted keys; the same in every process)."""
    return hashlib.sha256(json.dumps(parts, sort_keys=True, default=str).encode()).hexdigest()[:12]


def index_key(index: pd.DataFrame) -> str:
    """Identity of a trajectory index: its trajectories, splits and frame counts."""
    return stage_key("benchmark", pd.util.hash_pandas_object(index[["traj_id", "split", "n_frames"]],
                                                             index=False).sum().item())
