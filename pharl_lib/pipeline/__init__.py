"""The pipeline of docs/design.md §4, chained like make: each call builds what it needs that is missing.

    benchmark ─► windows ─► clips ───────────────────────────► train (+ embed, evaluate)
        └──────► motion ─► contacts ─► labels ─────────────────┘

- :mod:`.stages`: the data stages (benchmark, windows, motion, contacts, labels, clips), each keyed and cached;
- :mod:`.evaluation_world`: the evaluation world every run is scored on;
- :mod:`.runs`: training runs, their evaluation and paired comparisons;
- :mod:`.panels`: one trajectory through every stage (Figure 1) and the box-geometry reference.

The notebooks and the command line call the names below as ``pipeline.<name>``. Each submodule is
imported on the first use of one of its names, so a data-stage command does not import the learning and
evaluation libraries.
"""
from __future__ import annotations

import importlib

_NAMES = {
    "stages": ("benchmark", "clips", "clips_key", "contacts", "contacts_dir", "contacts_job", "gt_labels",
               "labels", "labels_key", "motion", "motion_dir", "motion_source", "read_contacts", "read_windows",
               "simfall_ground_truth", "video_path_fn", "windows"),
    "evaluation_world": ("EVAL_WORLD_SHARED", "EvalWorldMismatch", "check_eval_world", "eval_world",
                         "eval_world_config", "eval_world_key", "eval_world_settings"),
    "runs": ("EVAL_SPLITS", "EVAL_TARGETS", "eval_dir", "eval_key", "eval_settings_key", "evaluate_run",
             "is_evaluated", "paired_table", "run_dir", "run_scores", "stage_keys", "train", "train_seconds"),
    "panels": ("box_features", "box_reference", "pick_trajectory", "trajectory_panels"),
}
_HOME = {name: module for module, names in _NAMES.items() for name in names}
__all__ = sorted(_HOME)


def __getattr__(name: str):
    if name in _NAMES:
        return importlib.import_module(f"{__name__}.{name}")
    if name not in _HOME:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(f"{__name__}.{_HOME[name]}"), name)
    globals()[name] = value      # later look-ups skip this function
    return value


def __dir__():
    return sorted([*globals(), *_HOME, *_NAMES])
