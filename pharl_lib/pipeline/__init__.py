"""The pipeline of docs/design.md §4, chained like make: each call builds what it needs that is missing.

    benchmark ─► windows ─► clips ───────────────────────────► train (+ embed, evaluate)
        └──────► motion ─► contacts ─► labels ─────────────────┘

- :mod:`.stages`: the data stages (benchmark, windows, motion, contacts, labels, clips), each keyed and cached;
- :mod:`.evaluation_world`: the development world every run is scored on (``cfg.eval_world``);
- :mod:`.runs`: training runs, their evaluation and paired comparisons;
- :mod:`.seal`: the freeze file and the access log that seal the report world;
- :mod:`.report`: the sealed report world the reported tables come from, and scoring on it;
- :mod:`.schedules`: Table 2's two schedules, the shared one and each method at its chosen cell;
- :mod:`.figure1`: one trajectory through every stage (the panels of Figure 1);
- :mod:`.box_geometry`: the person track's box geometry scored as a reference without an encoder;
- :mod:`.pose_geometry`: the estimated 3D pose, a small model on it scored as a reference without an encoder.

The notebooks and the command line call the names below as ``pipeline.<name>``.
"""
from __future__ import annotations

from .box_geometry import box_features, box_reference
from .evaluation_world import (EVAL_WORLD_SHARED, EvalWorldMismatch, check_eval_world, eval_world,
                               eval_world_config, eval_world_key, eval_world_settings)
from .figure1 import pick_trajectory, trajectory_panels
from .pose_geometry import POSE_FEATURES, pose_features, pose_reference
from .report import (REPORT_SPLIT, ReportWorld, evaluate_on_report, report_dir, report_run_scores,
                     report_world, report_world_config, report_worlds)
from .schedules import at_best, chosen_overrides
from .runs import (EVAL_SPLITS, EVAL_TARGETS, eval_dir, eval_key, eval_settings_key, evaluate_run, is_evaluated,
                   paired_table, run_dir, run_scores, stage_keys, train, train_seconds)
from .seal import FreezeError, SealRefused, check_seal, config_hash, current_declaration, declare, read_freeze
from .stages import (benchmark, clips, clips_key, contacts, contacts_dir, contacts_job, gt_labels, labels, labels_key,
                     motion, motion_dir, motion_source, read_contacts, read_windows, simfall_ground_truth,
                     video_path_fn, windows, world)

__all__ = ["EVAL_SPLITS", "EVAL_TARGETS", "EVAL_WORLD_SHARED", "POSE_FEATURES", "REPORT_SPLIT", "benchmark",
           "box_features", "box_reference", "check_eval_world", "check_seal", "clips", "clips_key", "config_hash",
           "contacts", "contacts_dir", "contacts_job", "current_declaration", "declare", "eval_dir", "eval_key",
           "eval_settings_key", "eval_world", "eval_world_config", "eval_world_key", "eval_world_settings",
           "evaluate_on_report", "evaluate_run", "EvalWorldMismatch", "FreezeError", "gt_labels", "is_evaluated",
           "labels", "labels_key", "motion", "motion_dir", "motion_source", "paired_table", "pick_trajectory",
           "pose_features", "pose_reference", "read_contacts", "read_freeze", "read_windows", "report_dir",
           "report_run_scores", "report_world", "report_world_config", "report_worlds", "at_best", "chosen_overrides", "ReportWorld", "run_dir", "run_scores",
           "SealRefused", "simfall_ground_truth", "stage_keys", "train", "train_seconds", "trajectory_panels",
           "video_path_fn", "windows", "world"]
