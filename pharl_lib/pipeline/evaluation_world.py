"""The development world (docs/design.md §10): a separate SimFall draw that every run is scored on while
the artifact is developed (split ``world``). The reported tables come from the sealed report world
(:mod:`.report`), drawn by the same functions with another seed.

It is built by the same stages as the training world, with SimFall's generator seed and counts from
``cfg.eval_world`` (the config section and the functions keep their first name, the evaluation world, so no
key changes), so its labels come from the same pipeline; it carries SimFall's ``gt_<mode>`` ground truth
too. A run may only be scored on windows built with its own labelling, window and clip settings.
"""
from __future__ import annotations

import copy

import numpy as np
import pandas as pd

from ..config import Config, hashed_fields
from ..errors import PharlError
from ..keys import stage_key
from .stages import clips, world


class EvalWorldMismatch(PharlError, ValueError):
    """A run and a scored world (development or report; or two label tables) were built with different
    settings."""


# settings a run and the worlds it is scored on must share (a world differs only in its seed and counts)
EVAL_WORLD_SHARED = ("motion", "physics", "windows", "clips")
_SIMFALL_OWN = ("seed", "counts", "workers")


def eval_world_config(cfg: Config) -> Config:
    """The development world's config: ``cfg`` with SimFall's generator seed and counts from ``cfg.eval_world``."""
    w = copy.deepcopy(cfg)
    w.simfall.seed = int(cfg.eval_world.seed)
    w.simfall.counts = copy.deepcopy(cfg.eval_world.counts)
    w.data.datasets = ["simfall"]
    return w


def eval_world_settings(cfg: Config | dict) -> dict:
    """What a scored world's windows and labels depend on besides its own seed and counts."""
    d = cfg if isinstance(cfg, dict) else cfg.to_dict()
    out = {k: hashed_fields(d[k]) for k in EVAL_WORLD_SHARED}
    out["simfall"] = {k: v for k, v in hashed_fields(d["simfall"]).items() if k not in _SIMFALL_OWN}
    return out


def check_eval_world(run_cfg: Config | dict, world_cfg: Config | dict, what: str = "development world") -> None:
    """Refuse to score a run on windows (a development or report world, or labels) built with other labelling,
    window or clip settings than the run's; the message names both configurations and the fields."""
    a, b = eval_world_settings(run_cfg), eval_world_settings(world_cfg)
    diff = sorted(f"{sec}.{k}" for sec in a for k in set(a[sec]) | set(b[sec]) if a[sec].get(k) != b[sec].get(k))
    if diff:
        raise EvalWorldMismatch(
            f"{what} (settings {stage_key(b)}) was built with other settings than the run "
            f"(settings {stage_key(a)}): {', '.join(diff[:8])}{' ...' if len(diff) > 8 else ''}")


def eval_world(cfg: Config, progress: bool = True) -> tuple[Config, pd.DataFrame, np.ndarray]:
    """The development world of ``cfg``: ``(its config, labelled windows with split 'world', clips)``."""
    wcfg = eval_world_config(cfg)
    check_eval_world(cfg, wcfg)
    index, lab = world(wcfg, progress)
    arr = clips(wcfg, index, lab)
    return wcfg, lab.assign(split="world"), arr


def eval_world_key(cfg: Config) -> str:
    """Identifies the development world: its seed, counts and every shared setting."""
    return stage_key("world", cfg.to_dict()["eval_world"], eval_world_settings(cfg))
