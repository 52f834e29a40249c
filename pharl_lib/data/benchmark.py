"""The unified benchmark: SimFall and/or the four public datasets in one trajectory index with splits.

``build_benchmark(cfg)`` reads every dataset in ``cfg.data.datasets`` (roots from ``cfg.data.roots``,
which ``load_config`` fills from ``PHARL_DATA_<NAME>``; SimFall's index from the generator), adds a
``root`` column naming the data root each ``video`` is relative to (``"simfall"`` or the dataset name,
never an absolute path), assigns trajectory-level splits (:mod:`pharl_lib.data.splits`) and writes
``index.csv`` plus one ``report_<dataset>.csv`` per real dataset and ``timestamps.npz`` (each real
video's decoded timestamps, keyed by traj_id, for exact windows on variable-frame-rate clips:
``make_windows(index, cfg.windows, load_timestamps(...))``) into ``paths.stage_dir("benchmark", key)``
(also in ``index.attrs["benchmark_dir"]``). The key hashes the ``data`` config section, the roots' names
and the SimFall index, so changing any of them rebuilds; an existing ``index.csv`` is reused.
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd

from .. import paths
from ..errors import PharlError
from ..keys import digest
from .readers import read_dataset
from .readers.common import INDEX_COLUMNS, REPORT_COLUMNS
from .splits import assign_splits

READER_VERSION = 1
INDEX_FILE = "index.csv"
TIMESTAMPS_FILE = "timestamps.npz"


class BenchmarkError(PharlError, ValueError):
    """A dataset of the benchmark cannot be located or read; the message names it."""


def _simfall_index(cfg, simfall_index):
    if simfall_index is not None:
        return simfall_index.copy()
    try:
        from ..simfall.generate import load_simfall_index
    except ImportError as exc:
        raise BenchmarkError("data.datasets includes 'simfall' but pharl_lib.simfall.generate is not "
                             f"available ({exc}); pass simfall_index=") from exc
    return load_simfall_index(cfg)


def _frame_hash(df: pd.DataFrame) -> str:
    return digest(df.to_csv(index=False))


def benchmark_key(cfg, simfall_index: pd.DataFrame | None = None, reader_options: dict | None = None) -> str:
    extra = {"reader_version": READER_VERSION, "roots": {k: str(cfg.data.roots.get(k, ""))
                                                          for k in cfg.data.datasets if k != "simfall"},
             "simfall": _frame_hash(simfall_index) if simfall_index is not None else None,
             "options": reader_options or {}}
    return cfg.section_hash("data", extra=extra)


def _normalise(df: pd.DataFrame, dataset: str, root_key: str) -> pd.DataFrame:
    df = df.copy()
    for c in INDEX_COLUMNS:
        if c not in df.columns:
            df[c] = "" if c in ("subject", "split", "meta") else np.nan
    if "head_contact" not in df.columns:
        df["head_contact"] = np.nan
    df["dataset"] = df["dataset"].fillna(dataset)
    df["root"] = root_key
    df["meta"] = df["meta"].map(lambda m: m if isinstance(m, str) else json.dumps(m if isinstance(m, dict) else {}))
    cols = INDEX_COLUMNS + ["head_contact", "root"]
    return df[cols + [c for c in df.columns if c not in cols]]


def build_benchmark(cfg, simfall_index: pd.DataFrame | None = None, reader_options: dict | None = None,
                    force: bool = False) -> pd.DataFrame:
    """Build (or reuse) the benchmark index with splits; see the module docstring.

    ``reader_options``: {dataset: {option: value}} passed to the readers (e.g. ``{"le2i": {"counting":
    "paper"}}``). Raises :class:`BenchmarkError` when a dataset's root is not configured.
    """
    reader_options = reader_options or {}
    datasets = list(cfg.data.datasets)
    sim = _simfall_index(cfg, simfall_index) if "simfall" in datasets else None
    for ds in datasets:
        if ds != "simfall" and not cfg.data.roots.get(ds):
            raise BenchmarkError(f"data.roots.{ds} is not set: point PHARL_DATA_{ds.upper()} at the {ds} root")
    key = benchmark_key(cfg, sim, reader_options)
    out_dir = paths.stage_dir("benchmark", key)
    index_path = out_dir / INDEX_FILE
    if index_path.exists() and not force:
        out = load_index(index_path)
        out.attrs["benchmark_dir"] = str(out_dir)
        return out
    parts = []
    timestamps: dict[str, np.ndarray] = {}
    for ds in datasets:
        if ds == "simfall":
            parts.append(_normalise(sim, "simfall", "simfall"))
            continue
        idx, rep = read_dataset(ds, cfg.data.roots[ds], timestamps=timestamps, **reader_options.get(ds, {}))
        paths.write_csv(out_dir / f"report_{ds}.csv", rep.reindex(columns=REPORT_COLUMNS))
        parts.append(_normalise(idx, ds, ds))
    paths.write_npz(out_dir / TIMESTAMPS_FILE, **{k: np.asarray(v, np.float64) for k, v in timestamps.items()})
    index = pd.concat(parts, ignore_index=True) if parts else pd.DataFrame(columns=INDEX_COLUMNS)
    dup = index["traj_id"][index["traj_id"].duplicated()]
    if len(dup):
        raise BenchmarkError(f"traj_id not unique across datasets: {sorted(set(dup))[:5]}")
    index = assign_splits(index, cfg.data.split_fractions, cfg.data.split_seed)
    paths.write_csv(index_path, index)
    index.attrs["benchmark_dir"] = str(out_dir)
    paths.write_json(out_dir / "benchmark.json", {
        "key": key, "datasets": datasets, "n": int(len(index)),
        "counts": {ds: {"total": int((index.dataset == ds).sum()),
                        "fall": int(index.fall[index.dataset == ds].astype(bool).sum())} for ds in datasets},
        "splits": index["split"].value_counts().to_dict(), "split_groups": index.attrs.get("split_groups", {}),
        "reader_options": reader_options})
    return index


def load_index(path) -> pd.DataFrame:
    """Read an ``index.csv`` with its column types (``fall`` bool, frame columns nullable ints)."""
    df = pd.read_csv(path, keep_default_na=True, dtype={"subject": str, "split": str, "video": str, "root": str})
    df["subject"] = df["subject"].fillna("")
    df["split"] = df["split"].fillna("")
    df["fall"] = df["fall"].astype(str).str.lower().isin(["true", "1", "1.0"])
    for c in ("fall_start", "fall_end"):
        df[c] = pd.to_numeric(df[c], errors="coerce").astype("Int64")
    return df


def video_path(row, cfg) -> Path:
    """Absolute path of a benchmark row's video: its ``root`` key resolved through ``cfg.data.roots``
    (SimFall: ``cfg.data.roots['simfall']`` when set, else the generator's output folder)."""
    key = row.get("root", None) if hasattr(row, "get") else row["root"]
    if not isinstance(key, str) or not key:
        key = row["dataset"]
    root = cfg.data.roots.get(key)
    if not root and key == "simfall":
        from ..simfall.generate import simfall_root

        root = simfall_root(cfg)
    if not root:
        raise BenchmarkError(f"no data root for {key!r} (set data.roots.{key} / PHARL_DATA_{key.upper()})")
    return Path(root) / str(row["video"])


def load_timestamps(path) -> dict[str, np.ndarray]:
    """{traj_id: decoded timestamps (s)} from a benchmark folder's ``timestamps.npz`` (or the file)."""
    path = Path(path)
    if path.is_dir():
        path = path / TIMESTAMPS_FILE
    if not path.exists():
        return {}
    with np.load(path) as z:
        return {k: z[k] for k in z.files}
