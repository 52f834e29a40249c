"""The profiles ``smoke``, ``cpu`` and ``paper``: overrides of the section defaults, and
:func:`load_config`, which resolves one (``PHARL_PROFILE`` wins), applies overrides, ``--set`` items and
the dataset-root environment variables, and validates the result.
"""
from __future__ import annotations

import copy
import dataclasses
import os
from typing import Any, Iterable

from .checks import validate
from .sections import DATASETS, DEFAULT_PROFILE, PROFILES, SECTIONS, Config, ConfigError, unknown_name
from .sets import parse_set, set_field

# Overrides per profile, applied on top of the dataclass defaults (the `cpu` values but for its training levers
# and labelling settings).
_PROFILE_OVERRIDES: dict[str, dict] = {
    "smoke": {
        "simfall": {"counts": {"caucafall": [2, 2], "gmdcsa24": [2, 2], "le2i": [2, 2], "urfd": [2, 2]},
                    "width": 64, "duration_s": 4.0},
        "windows": {"fps": 4.0},
        "clips": {"width": 32, "height": 24},
        "train": {"width_mult": 0.125, "epochs": 2, "batch_size": 16, "bank_size": 128,
                  "warmup_epochs": 1, "seeds": [0]},
        "evaluation": {"bootstrap": 50, "poa_pairs": 2000},
        "eval_world": {"counts": {"caucafall": [1, 1], "gmdcsa24": [1, 1], "le2i": [2, 1], "urfd": [1, 1]}},
    },
    # The learning study's choices (pharl_lib/studies/learning.py, selection world; docs/design.md §9). They
    # sit here, not in the defaults, so the `paper` profile keeps the paper's lr 1e-4, tau_p 0.2, contact
    # anchors of Eq. 6, physics warm-up and minimum-validation-loss checkpoint.
    # The labelling settings of the label study (docs/pose.md §7, two selection worlds, generator seeds 2000
    # and 2001): a 4 ms timestep and 6 IK iterations per frame (1.7x faster labelling, the same macro-F1
    # once the head-clearance check is on) and that check at 0.2 m. The paper states none of them.
    # The transfer study's choices (pharl_lib/studies/transfer.py, docs/transfer.md; chosen on the SimFall
    # selection world and the 14 real selection clips only): SimFall filmed by the real clips' measured
    # camera, everyday-dressed people of varied build, patterned rooms; every crop inside its frame, and
    # real-video crops from the pose stage's 2D landmarks.
    "cpu": {
        "simfall": {"camera": "matched", "people": "everyday", "textures": "patterned"},
        "clips": {"person_source": "pose", "crop_fit": "inside"},
        "physics": {"sim_dt": 0.004, "ik_iters": 6, "ik_iters_first": 30, "head_clearance_m": 0.2},
        "train": {"lr": 1e-3, "lr_schedule": "cosine", "lr_warmup_frac": 0.1, "tau_p": 0.1,
                  "checkpoint": "last_epoch", "phys_anchors": "all", "lambda_phys": 25.0, "warmup_epochs": 0},
    },
    # The paper's scale, and the paper's text wherever it states a setting (docs/deviations.md lists each,
    # tests/test_paper_profile.py quotes the line): continuations start at rest ("Zero-velocity
    # initialization"), no posture weld and the full frame (it describes neither a weld nor a crop: "raw RGB
    # clips"), the threshold of 0.0 N·s, lr 1e-4, tau = tau_p = 0.2, Eq. 6's contact anchors with a physics
    # warm-up, 100 epochs, the minimum-validation-loss checkpoint and the final epoch's reported beside it.
    # The rest (views, widths, frames, bank, lambda_phys, the warm-up's length) the paper does not state.
    "paper": {
        "simfall": {"width": 320, "duration_s": 8.0},
        "windows": {"fps": 16.0},
        "clips": {"width": 112, "height": 112, "crop": "full"},
        "physics": {"boundary_velocity": "zero", "posture_hold": 0.0, "impulse_threshold": 0.0,
                    "head_clearance_m": 0.0},
        "train": {"width_mult": 1.0, "epochs": 100, "batch_size": 64, "bank_size": 4096,
                  "warmup_epochs": 10, "seeds": [0, 1, 2], "num_threads": 16,
                  "lr": 1e-4, "lr_schedule": "constant", "lr_warmup_frac": 0.0, "tau": 0.2, "tau_p": 0.2,
                  "checkpoint": "min_val_loss", "phys_anchors": "contact", "phys_form": "sum", "traj_pos_dt_s": 0.0},
        "evaluation": {"checkpoints": ["best", "final"], "knn_k": 10},
    },
}


def _apply(obj: Any, overrides: dict, where: str) -> None:
    for key, value in overrides.items():
        name = f"{where}.{key}" if where else key
        if not hasattr(obj, key) or (isinstance(obj, Config) and key not in SECTIONS and key != "profile"):
            raise unknown_name(name, obj)
        current = getattr(obj, key)
        if dataclasses.is_dataclass(current) and isinstance(value, dict):
            _apply(current, value, name)
        else:
            setattr(obj, key, copy.deepcopy(value))


def with_overrides(cfg: Config, overrides: dict) -> Config:
    """A copy of ``cfg`` with ``overrides`` (nested like :func:`load_config`'s) applied, validated."""
    out = copy.deepcopy(cfg)
    _apply(out, overrides, "")
    return validate(out)


def resolve_profile(profile: str | None = None) -> str:
    """The profile name in force: ``PHARL_PROFILE`` wins over the argument, which wins over ``cpu``."""
    name = os.environ.get("PHARL_PROFILE") or profile or DEFAULT_PROFILE
    if name not in PROFILES:
        raise ConfigError(f"invalid config field 'profile': {name!r} is not one of {PROFILES}")
    return name


def load_config(profile: str | None = None, overrides: dict | None = None,
                sets: Iterable[str] = ()) -> Config:
    """Resolve a named profile (``PHARL_PROFILE`` overrides it), apply ``overrides``, then ``sets``
    (``["train.epochs=3", ...]``, see :func:`parse_set`), and validate.

    Dataset roots are filled from ``PHARL_DATA_<NAME>`` environment variables and external motion folders
    from ``PHARL_MOTION_<NAME>`` (a ``--set data.roots.X`` / ``data.motion_roots.X`` wins over them).
    """
    name = resolve_profile(profile)
    cfg = Config(profile=name)
    _apply(cfg, _PROFILE_OVERRIDES[name], "")
    if overrides:
        _apply(cfg, overrides, "")
    for ds in DATASETS:
        env = os.environ.get(f"PHARL_DATA_{ds.upper()}")
        if env:
            cfg.data.roots[ds] = env
        env = os.environ.get(f"PHARL_MOTION_{ds.upper()}")
        if env and ds != "simfall":
            cfg.data.motion_roots[ds] = env
    for item in sets:
        set_field(cfg, *parse_set(item, cfg))
    return validate(cfg)
