"""Runs scored on real video (notebook 07): the sim-to-real scorecard of :mod:`pharl_lib.evaluation.sim_to_real`.

A run is trained on its benchmark (SimFall by default). Its real world is every real dataset whose root is
set (``PHARL_DATA_<DATASET>``), built by the same stages with the run's own motion, labelling, window and clip
settings: BlazePose gives the motion, the physics pipeline the labels, and the clips are cut as the run's
clips were. Each run embeds the real windows once (its ``best`` checkpoint, cached beside its evaluation under
``real/<key>/``) and is scored along its own severity axis (the evaluation's, fitted on its training world's
train split) and along axes refitted on the real labels, leaving one subject out.
"""
from __future__ import annotations

import copy
from pathlib import Path

import numpy as np
import pandas as pd

from .. import paths
from ..config import Config
from ..errors import PharlError
from ..evaluation import sim_to_real as S
from ..keys import frame_key, stage_key
from .runs import eval_dir, train
from .stages import benchmark, clips, clips_key, labels

REAL_DATASETS = ("le2i", "urfd", "caucafall", "gmdcsa24")


class NoRealData(PharlError, LookupError):
    """No real dataset's root is set, or none of them has a labelled window."""


def real_datasets(cfg: Config) -> list[str]:
    """The real datasets whose root is set in ``cfg`` (``PHARL_DATA_<DATASET>``) and exists."""
    return [d for d in REAL_DATASETS if cfg.data.roots.get(d) and Path(cfg.data.roots[d]).is_dir()]


def real_config(cfg: Config, datasets=None) -> Config:
    """``cfg`` with the real ``datasets`` (default: every one present) as its benchmark."""
    ds = list(real_datasets(cfg) if datasets is None else datasets)
    if not ds:
        raise NoRealData("no real dataset root is set (PHARL_DATA_LE2I, PHARL_DATA_URFD, PHARL_DATA_CAUCAFALL, "
                         "PHARL_DATA_GMDCSA24)")
    out = copy.deepcopy(cfg)
    out.data.datasets = ds
    return out


def real_world(cfg: Config, datasets=None, progress: bool = False) -> tuple[Config, pd.DataFrame, np.ndarray]:
    """``(its config, labelled real windows with their clip's subject, clips)`` under ``cfg``'s settings."""
    rcfg = real_config(cfg, datasets)
    index = benchmark(rcfg, progress)
    lab = labels(rcfg, index, progress)
    arr = clips(rcfg, index, lab)
    subj = dict(zip(index.traj_id.astype(str), index.subject.astype(str)))
    lab = lab.assign(subject=lab.traj_id.astype(str).map(subj))
    lab.attrs["clips_key"] = clips_key(rcfg, index)
    return rcfg, lab, arr


def _real_key(lab: pd.DataFrame, target: str) -> str:
    return stage_key("real", lab.attrs.get("clips_key", ""), frame_key(lab[["window_id", "traj_id", target]]))


def run_real_scores(cfg: Config, method: str, seed: int, lab: pd.DataFrame, arr, target: str = "union",
                    progress: bool = False) -> tuple[S.RealScores, list[str]]:
    """One run's scores on the real windows ``lab`` / ``arr`` (trained and evaluated first when missing).

    The embedding is cached in ``<evaluation>/real/<key>/embeddings_best.npy``; the run's own axis is its
    evaluation's ``best.<target>.train.axis``."""
    from ..learning.inference import embed_clips, load_encoder

    train(cfg, method, seed, progress=progress)
    edir = eval_dir(cfg, method, seed)
    metrics = paths.read_json(edir / "metrics.json")
    axis = np.asarray(metrics["best"][target]["train"]["axis"], np.float64)
    out = edir / "real" / _real_key(lab, target)
    f = out / "embeddings_best.npy"
    if f.exists():
        z = np.load(f)
    else:
        model = load_encoder(edir.parent.parent / "best.pt", cfg.train.device)
        z = embed_clips(model, arr, features=cfg.evaluation.features)                # (N_real, D)
        out.mkdir(parents=True, exist_ok=True)
        with paths.atomic_path(f) as tmp:
            np.save(tmp, z)
    return S.real_scores(f"{method}/{seed}", z, lab, axis, target)


def scorecard_rows(cfg: Config, methods, seeds=None, datasets=None, target: str = "union", n_boot: int | None = None,
                   world=None) -> tuple[pd.DataFrame, dict]:
    """One row per (method, seed): every scorecard metric with its clip-bootstrap interval; and the runs'
    :class:`~pharl_lib.evaluation.sim_to_real.RealScores` by method (for :func:`paired_rows`)."""
    seeds = list(cfg.train.seeds) if seeds is None else list(seeds)
    n_boot = cfg.evaluation.bootstrap if n_boot is None else n_boot
    _, lab, arr = real_world(cfg, datasets) if world is None else world
    if not (pd.to_numeric(lab[target]) > 0).any():
        raise NoRealData(f"the real windows of {', '.join(sorted(set(lab.dataset)))} have no contact window "
                         f"in '{target}': the scorecard is undefined")
    rows, runs = [], {}
    for m in methods:
        for s in seeds:
            r, _ = run_real_scores(cfg, m, s, lab, arr, target)
            runs.setdefault(m, []).append(r)
            card = S.scorecard(r, n_boot, cfg.evaluation.seed)
            row = {"method": m, "seed": s, "windows": card["n_windows"], "clips": card["n_clips"]}
            for k in S.METRICS:
                row.update({k: card[k]["value"], f"{k}_lo": card[k]["lo"], f"{k}_hi": card[k]["hi"]})
            rows.append(row)
    return pd.DataFrame(rows), runs


def paired_rows(runs: dict, method: str, others, n_boot: int = 1000, seed: int = 0) -> pd.DataFrame:
    """``method`` − each of ``others`` on every scorecard metric (seed means, shared clip resamples)."""
    out = [S.paired_clip_bootstrap(runs[method], runs[o], n_boot, seed).assign(method=method, other=o)
           for o in others if o != method]
    cols = ["method", "other", "metric", "a_mean", "b_mean", "delta", "lo", "hi"]
    return pd.concat(out, ignore_index=True)[cols] if out else pd.DataFrame(columns=cols)
