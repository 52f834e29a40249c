"""The evaluation world (docs/design.md §10): a separate SimFall draw that every run is scored on.

It is built by the same stages as the training world, with SimFall's generator seed and counts from
``cfg.eval_world``, so its labels come from the same pipeline; it carries SimFall's ``gt_<mode>`` ground
truth too. A run may only be scored on windows built with its own labelling, window and clip settings.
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
    """A run and an evaluation world (or two label tables) were built with different settings."""


# settings a run and its evaluation world must share (the world differs only in its seed and counts)
EVAL_WORLD_SHARED = ("motion", "physics", "windows", "clips")
_SIMFALL_OWN = ("seed", "counts", "workers")


def eval_world_config(cfg: Config) -> Config:
    """The evaluation world's config: ``cfg`` with SimFall's generator seed and counts from ``cfg.eval_world``."""
    w = copy.deepcopy(cfg)
    w.simfall.seed = int(cfg.eval_world.seed)
    w.simfall.counts = copy.deepcopy(cfg.eval_world.counts)
    w.data.datasets = ["simfall"]
    return w


def eval_world_settings(cfg: Config | dict) -> dict:
    """What an evaluation world's windows and labels depend on besides its own seed and counts."""
    d = cfg if isinstance(cfg, dict) else cfg.to_dict()
    out = {k: hashed_fields(d[k]) for k in EVAL_WORLD_SHARED}
    out["simfall"] = {k: v for k, v in hashed_fields(d["simfall"]).items() if k not in _SIMFALL_OWN}
    return out


def check_eval_world(run_cfg: Config | dict, world_cfg: Config | dict, what: str = "evaluation world") -> None:
    """Refuse to score a run on windows (an evaluation world, or labels) built with other labelling,
    window or clip settings than the run's; the message names both configurations and the fields."""
    a, b = eval_world_settings(run_cfg), eval_world_settings(world_cfg)
    diff = sorted(f"{sec}.{k}" for sec in a for k in set(a[sec]) | set(b[sec]) if a[sec].get(k) != b[sec].get(k))
    if diff:
        raise EvalWorldMismatch(
            f"{what} (settings {stage_key(b)}) was built with other settings than the run "
            f"(settings {stage_key(a)}): {', '.join(diff[:8])}{' ...' if len(diff) > 8 else ''}")


def eval_world(cfg: Config, progress: bool = True) -> tuple[Config, pd.DataFrame, np.ndarray]:
    """The evaluation world of ``cfg``: ``(its config, labelled windows with split 'world', clips)``."""
    wcfg = eval_world_config(cfg)
    check_eval_world(cfg, wcfg)
    index, lab = world(wcfg, progress)
    arr = clips(wcfg, index, lab)
    return wcfg, lab.assign(split="world"), arr


def eval_world_key(cfg: Config) -> str:
    """Identifies an evaluation world: its seed, counts and every shared setting."""
    return stage_key("world", cfg.to_dict()["eval_world"], eval_world_settings(cfg))
