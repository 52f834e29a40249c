"""Profiles (``smoke``, ``cpu``, ``paper``) as plain dataclasses, and their validation.

One :class:`Config` object carries every setting a stage reads. ``load_config(profile)`` resolves a
named profile; the environment variable ``PHARL_PROFILE`` overrides the name a notebook passes, so
``PHARL_PROFILE=smoke pytest --nbval-lax notebooks`` runs every notebook small. ``sets`` (the command
line's repeatable ``--set section.field=value``) override single fields, each value parsed to the
field's type (:func:`parse_set`). Invalid values raise :class:`ConfigError` naming the field (e.g.
``windows.length_s``) and, for an unknown name, the allowed ones.

- :mod:`.sections`: the sections (one dataclass per part of the paper), :class:`Config`, the names a
  field may take, and what stage keys hash (:meth:`Config.section_hash`, :data:`NOT_HASHED`);
- :mod:`.profiles`: the profiles' overrides, :func:`load_config` and :func:`with_overrides`;
- :mod:`.checks`: :func:`validate`, every field's type and range;
- :mod:`.sets`: :func:`parse_set`, the ``--set`` items.

Every name is imported from here: ``from pharl_lib.config import Config, load_config``.
"""
from .checks import validate
from .profiles import load_config, resolve_profile, with_overrides
from .sections import (AUGMENT_PRESETS, CHECKPOINT_RULES, CLIP_CROPS, CROP_FITS, DATASETS, PERSON_SOURCES, SIMFALL_LOOKS, DEFAULT_PROFILE, EMBED_FEATURES,
                       HASHED_UNLESS_DEFAULT, LOSS_FORMS, LR_SCHEDULES, NOT_HASHED, PAPER_COUNTS, PHYS_ANCHORS,
                       PROBE_MIN_WINDOWS, PROFILES, SECTIONS, SIMFALL_DOMAINS, TRAIN_LABEL_COLUMNS, ClipConfig,
                       Config, ConfigError, DataConfig, EvalConfig, EvalWorldConfig, MotionConfig, PhysicsConfig,
                       SimFallConfig, TrainConfig, WindowConfig, hashed_fields)
from .sets import parse_set

__all__ = ["AUGMENT_PRESETS", "CHECKPOINT_RULES", "CLIP_CROPS", "DATASETS", "DEFAULT_PROFILE", "EMBED_FEATURES",
           "HASHED_UNLESS_DEFAULT", "CROP_FITS", "PERSON_SOURCES", "SIMFALL_LOOKS", "LOSS_FORMS", "LR_SCHEDULES", "NOT_HASHED", "PAPER_COUNTS", "PHYS_ANCHORS",
           "PROBE_MIN_WINDOWS", "PROFILES", "SECTIONS", "SIMFALL_DOMAINS", "TRAIN_LABEL_COLUMNS", "ClipConfig",
           "Config", "ConfigError", "DataConfig", "EvalConfig", "EvalWorldConfig", "MotionConfig", "PhysicsConfig",
           "SimFallConfig", "TrainConfig", "WindowConfig", "hashed_fields", "load_config", "parse_set",
           "resolve_profile", "validate", "with_overrides"]
