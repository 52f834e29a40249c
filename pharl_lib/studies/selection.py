"""What the training studies share: the selection world's seed, the labelling they were measured with, and
the nested merge of their overrides (:mod:`.levers` and :mod:`.learning` build on these; neither imports the
other)."""
from __future__ import annotations

import copy

# The selection world: a SimFall draw with its own generator seed, used only to choose settings, never for
# the numbers the artifact reports (those come from the evaluation world, ``eval_world.seed``).
SELECTION_WORLD_SEED = 2000

# The labelling both training studies were measured with: the dataclass defaults, from before the `cpu`
# profile took the label study's settings (docs/pose.md §7), pinned so that their rows stay reproducible.
STUDY_LABELLING = {"physics": {"sim_dt": 0.002, "ik_iters": 12, "ik_iters_first": 60, "head_clearance_m": 0.0}}


def deep_merge(a: dict, b: dict) -> dict:
    """A copy of ``a`` with ``b`` merged in: nested dicts merge key by key, any other value of ``b`` replaces
    ``a``'s (``b``'s values are not copied)."""
    out = copy.deepcopy(a)
    for k, v in b.items():
        out[k] = deep_merge(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else v
    return out
