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
import warnings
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


def _read_cached(f: Path) -> np.ndarray | None:
    """A cached embedding, or None when it is absent or unreadable (then it is recomputed, with a warning)."""
    if not f.exists():
        return None
    try:
        return np.load(f)
    except (EOFError, ValueError, OSError) as err:
        warnings.warn(f"{f}: unreadable cached embedding ({type(err).__name__}: {err}); recomputing it")
        return None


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
    z = _read_cached(f)
    if z is None:
        model = load_encoder(edir.parent.parent / "best.pt", cfg.train.device)
        z = embed_clips(model, arr, features=cfg.evaluation.features)                # (N_real, D)
        out.mkdir(parents=True, exist_ok=True)
        with paths.atomic_path(f) as tmp, open(tmp, "wb") as fh:
            np.save(fh, z)
    return S.real_scores(f"{method}/{seed}", z, lab, axis, target)


def scorecard_rows(cfg: Config, methods, seeds=None, datasets=None, target: str = "union", n_boot: int | None = None,
                   world=None, configs: dict[str, Config] | None = None) -> tuple[pd.DataFrame, dict]:
    """One row per (method, seed): every scorecard metric with its clip-bootstrap interval; and the runs'
    :class:`~pharl_lib.evaluation.sim_to_real.RealScores` by method (for :func:`paired_rows`).

    ``configs`` maps a method to the config its runs train under (e.g. its chosen cell of the tuning grid,
    :func:`~pharl_lib.pipeline.schedules.at_best`); the others train under ``cfg``. The real windows are
    ``cfg``'s either way (a cell changes training settings only)."""
    seeds = list(cfg.train.seeds) if seeds is None else list(seeds)
    n_boot = cfg.evaluation.bootstrap if n_boot is None else n_boot
    _, lab, arr = real_world(cfg, datasets) if world is None else world
    if not (pd.to_numeric(lab[target]) > 0).any():
        raise NoRealData(f"the real windows of {', '.join(sorted(set(lab.dataset)))} have no contact window "
                         f"in '{target}': the scorecard is undefined")
    rows, runs = [], {}
    for m in methods:
        for s in seeds:
            r, _ = run_real_scores((configs or {}).get(m, cfg), m, s, lab, arr, target)
            runs.setdefault(m, []).append(r)
            card = S.scorecard(r, n_boot, cfg.evaluation.seed)
            row = {"method": m, "seed": s, "windows": card["n_windows"], "clips": card["n_clips"]}
            for k in S.METRICS:
                row.update({k: card[k]["value"], f"{k}_lo": card[k]["lo"], f"{k}_hi": card[k]["hi"]})
            rows.append(row)
    return pd.DataFrame(rows), runs


def summary_rows(runs: dict, n_boot: int = 1000, seed: int = 0) -> pd.DataFrame:
    """One row per method of ``runs`` (as :func:`scorecard_rows` returns them): every scorecard metric's
    seed mean with its interval over clip resamples (:func:`~pharl_lib.evaluation.sim_to_real.seed_mean_bootstrap`)."""
    rows = []
    for m, rs in runs.items():
        b = S.seed_mean_bootstrap(rs, n_boot, seed)
        row = {"method": m, "seeds": len(rs)}
        for k in S.METRICS:
            row.update({k: b[k]["value"], f"{k}_lo": b[k]["lo"], f"{k}_hi": b[k]["hi"]})
        rows.append(row)
    return pd.DataFrame(rows)


def paired_rows(runs: dict, method: str, others, n_boot: int = 1000, seed: int = 0) -> pd.DataFrame:
    """``method`` − each of ``others`` on every scorecard metric (seed means, shared clip resamples)."""
    out = [S.paired_clip_bootstrap(runs[method], runs[o], n_boot, seed).assign(method=method, other=o)
           for o in others if o != method]
    cols = ["method", "other", "metric", "a_mean", "b_mean", "delta", "lo", "hi"]
    return pd.concat(out, ignore_index=True)[cols] if out else pd.DataFrame(columns=cols)


# ------------------------------------------------------------------------ fine-tuning on a few real videos

FINETUNE = {"epochs": 10, "lr": 1e-4, "lr_schedule": "cosine", "lr_warmup_frac": 0.1, "checkpoint": "last_epoch"}


def _fold_axis(z: np.ndarray, y: np.ndarray) -> np.ndarray | None:
    """Eq. 8's axis on one fold's training windows (Head, else Trunk-or-Head, against Supported)."""
    from ..evaluation.metrics import severity_axis

    if (y == 2).any() and (y == 0).any():
        return severity_axis(z, y)
    if (y > 0).any() and (y == 0).any():
        return severity_axis(z, np.where(y > 0, 2, 0))
    return None


def finetune_scores(cfg: Config, method: str, seed: int, lab: pd.DataFrame, arr, start: str = "simfall",
                    target: str = "union", train_overrides: dict | None = None) -> S.RealScores:
    """A method trained on the real windows themselves, leaving one subject out: for each subject, a run on the
    other subjects' windows (their physics labels; no human label), starting from the SimFall run of ``cfg``
    (``start="simfall"``: fine-tuning) or from the seed's initial weights (``start="scratch"``: real only),
    scored on the held-out subject along the axis of its own training windows. Returns the pooled scores
    (``s_own`` = ``s_loso``: every window scored by a run that never saw its subject).

    Runs live in ``artifacts/finetune/<key>/<method>/<seed>/<subject>``; :data:`FINETUNE` (plus
    ``train_overrides``) is their schedule."""
    from ..learning.inference import embed_clips
    from ..learning.train import train_run
    from ..learning.inference import load_encoder
    from ..learning.views import VIEW_PRESETS

    if start not in ("simfall", "scratch"):
        raise ValueError(f"start must be 'simfall' or 'scratch', got {start!r}")
    tcfg = copy.deepcopy(cfg)
    for k, v in {**FINETUNE, **(train_overrides or {})}.items():
        setattr(tcfg.train, k, v)
    init = None
    if start == "simfall":
        train(cfg, method, seed, progress=False)
        src = eval_dir(cfg, method, seed).parent.parent
        init = (src / "best.pt", f"{paths.read_json(src / 'run.json')['config_hash']}/best")
    y = pd.to_numeric(lab[target]).to_numpy().astype(int)
    subject = lab["subject"].astype(str).to_numpy()
    key = stage_key("finetune", _real_key(lab, target), start, init[1] if init else "", tcfg.section_hash("train"))
    s = np.full(len(lab), np.nan)
    for g in sorted(set(subject)):
        fold = lab.assign(split=np.where(subject == g, "test", "train"))
        rdir = paths.artifacts_root() / "finetune" / key / method / str(seed) / g
        train_run(tcfg, arr, fold, method, seed, rdir, progress=False, view_cfg=VIEW_PRESETS[tcfg.train.augment],
                  init=init)
        model = load_encoder(rdir / "final.pt", tcfg.train.device)
        z = embed_clips(model, arr, features=cfg.evaluation.features)                   # (N_real, D)
        tr = subject != g
        axis = _fold_axis(z[tr], y[tr])
        if axis is not None:
            s[subject == g] = z[subject == g] @ axis
    fall = lab["fall"].astype(str).str.lower().isin(["true", "1", "1.0"]).to_numpy()
    return S.RealScores(f"{method}/{seed}/{start}", lab["window_id"].astype(str).to_numpy(),
                        lab["traj_id"].astype(str).to_numpy(), y, fall, s, s.copy())
