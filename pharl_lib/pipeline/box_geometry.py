"""The person track's box geometry as a reference row without any encoder: the evaluation protocol on
the clip stage's person boxes (:func:`box_reference`, the table ``03_box_geometry_reference``)."""
from __future__ import annotations

import numpy as np
import pandas as pd

from .. import paths
from ..config import Config
from ..data.person_box import BOX_FEATURES, window_box_features
from ..evaluation.metrics import MetricError
from ..evaluation.protocol import evaluate
from .evaluation_world import eval_world
from .runs import EVAL_TARGETS
from .stages import benchmark, clips_key, given, world


def box_features(cfg: Config, lab: pd.DataFrame, index: pd.DataFrame | None = None) -> np.ndarray:
    """The person track's geometry per window (:func:`pharl_lib.data.person_box.window_box_features`),
    read from the clip stage's ``boxes/``: a reference without any encoder. Needs ``clips.crop="person"``."""
    index = given(index, benchmark, cfg, progress=False)
    folder = paths.stage_dir("clips", clips_key(cfg, index)) / "boxes"
    if not folder.is_dir():
        raise FileNotFoundError(f"{folder}: no person tracks (build clips with clips.crop='person')")
    heights = index.set_index("traj_id")["height"]
    out = np.full((len(lab), len(BOX_FEATURES)), np.nan)
    for tid, rows in lab.groupby("traj_id", sort=False).indices.items():
        f = folder / f"{tid}.npz"
        if f.exists():
            w = lab.iloc[rows]
            out[rows] = window_box_features(np.load(f)["boxes"], w.t0, w.t1, float(heights[tid]))
    return out


def box_reference(cfg: Config, targets=EVAL_TARGETS, splits=("world", "test"), on=None) -> dict:
    """The evaluation protocol on the person track's geometry alone (:func:`box_features`, standardised on
    the train split), no encoder: ``{target: {split: evaluate(...) result}}``. It measures how much of the
    ordinal signal the person crop's box already carries before any pixel is encoded. With ``on`` a report
    world (:func:`.report.report_world`, opened for ``"box-geometry"``) its windows replace the
    development world's, and split ``world`` reads ``report``."""
    index, lab, wcfg, wlab, splits = reference_worlds(cfg, "box-geometry", splits, on)
    both = pd.concat([lab, wlab], ignore_index=True)
    z = np.concatenate([box_features(cfg, lab, index), box_features(wcfg, wlab)])     # (N, F)
    tr = (both.split == "train").to_numpy()
    sd = z[tr].std(0)
    z = (z - z[tr].mean(0)) / np.where(sd > 0, sd, 1.0)
    return score_reference(cfg, z, both, targets, splits)


def reference_worlds(cfg: Config, name: str, splits, on=None):
    """What a reference row without an encoder (``name``) is fitted and scored on: the training world's
    ``(index, windows)``, the scored world's ``(config, windows)`` (the development world, or the report
    world ``on`` after its check that ``name`` may be scored) and ``splits`` with ``world`` read as the
    report world's split there."""
    index, lab = world(cfg, progress=False)
    if on is None:
        wcfg, wlab, _ = eval_world(cfg, progress=False)
    else:
        on.require(cfg, name)
        wcfg, wlab, _ = on
        splits = tuple(on.split if s == "world" else s for s in splits)
    return index, lab, wcfg, wlab, splits


def score_reference(cfg: Config, z: np.ndarray, both: pd.DataFrame, targets, splits, extra: dict | None = None) -> dict:
    """The evaluation protocol on a reference row's features ``z`` (N, F) of the windows ``both``:
    ``{target: {split: result}}``, a split it cannot score holding ``{"error": ...}``; ``extra`` is added to
    every entry."""
    extra = extra or {}
    out = {}
    for target in [t for t in targets if t in both.columns]:
        out[target] = {}
        for split in splits:
            try:
                r = evaluate(z, both, target, cfg.evaluation, cfg.evaluation.seed, test_split=split, strict=False)
            except MetricError as exc:
                out[target][split] = {"error": str(exc), **extra}
                continue
            r.pop("scores", None)
            out[target][split] = {**r, **extra}
    return out
