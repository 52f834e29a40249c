"""Validation of a whole :class:`~.sections.Config`: every field's type against its default's, then every
range and vocabulary; :class:`~.sections.ConfigError` names the first bad field.
"""
from __future__ import annotations

import dataclasses
from pathlib import Path

from .sections import (AUGMENT_PRESETS, CHECKPOINT_RULES, CLIP_CROPS, CROP_FITS, DATASETS, EMBED_FEATURES, LOSS_FORMS,
                       LR_SCHEDULES, PERSON_SOURCES, PHYS_ANCHORS, PROBE_MIN_WINDOWS, PROFILES, SECTIONS, SIMFALL_DOMAINS, SIMFALL_LOOKS,
                       TRAIN_LABEL_COLUMNS, Config, ConfigError)


def _check(cond: bool, name: str, why: str) -> None:
    if not cond:
        raise ConfigError(f"invalid config field '{name}': {why}")


def validate(cfg: Config) -> Config:
    """Check every field's type and range; raise :class:`ConfigError` naming the first bad field."""
    _check(cfg.profile in PROFILES, "profile", f"{cfg.profile!r} is not one of {PROFILES}")
    for sec_name in SECTIONS:
        sec = getattr(cfg, sec_name)
        for f in dataclasses.fields(sec):
            v = getattr(sec, f.name)
            default = f.default if f.default is not dataclasses.MISSING else f.default_factory()
            name = f"{sec_name}.{f.name}"
            if isinstance(default, bool):
                _check(isinstance(v, bool), name, f"expected a bool, got {v!r}")
            elif isinstance(default, (int, float)):
                _check(isinstance(v, (int, float)) and not isinstance(v, bool), name, f"expected a number, got {v!r}")
                _check(v == v and abs(v) != float("inf"), name, "must be finite")
                if isinstance(default, int) and not isinstance(default, bool):
                    _check(float(v).is_integer(), name, f"expected an integer, got {v!r}")
            elif isinstance(default, (list, dict, str)):
                _check(isinstance(v, type(default)), name, f"expected {type(default).__name__}, got {v!r}")
    s = cfg.simfall
    _check(set(s.counts) <= set(SIMFALL_DOMAINS), "simfall.counts", f"domains must be among {SIMFALL_DOMAINS}")
    for dom, c in s.counts.items():
        _check(isinstance(c, (list, tuple)) and len(c) == 2 and all(isinstance(x, int) and x >= 0 for x in c),
               f"simfall.counts.{dom}", f"expected [n_fall, n_no_fall] of non-negative ints, got {c!r}")
    _check(s.width >= 16, "simfall.width", "must be at least 16 px")
    _check(s.duration_s >= 2.0, "simfall.duration_s", "must be at least 2 s")
    _check(0 < s.sim_dt <= 0.01, "simfall.sim_dt", "must be in (0, 0.01] s")
    _check(s.workers >= 1, "simfall.workers", "must be >= 1")
    for name, allowed in SIMFALL_LOOKS.items():
        _check(getattr(s, name) in allowed, f"simfall.{name}", f"{getattr(s, name)!r} is not one of {allowed}")
    for name, spec in (("simfall.executor", s.executor), ("physics.executor", cfg.physics.executor)):
        _check(spec == "local" or spec.startswith("dask://"), name, f"{spec!r} is not 'local' or 'dask://HOST:PORT'")
    d = cfg.data
    _check(len(d.datasets) > 0 and set(d.datasets) <= set(DATASETS), "data.datasets",
           f"{d.datasets!r}: each must be one of {DATASETS}")
    _check(len(d.split_fractions) == 3 and all(f > 0 for f in d.split_fractions)
           and abs(sum(d.split_fractions) - 1) < 1e-6, "data.split_fractions", "three positive fractions summing to 1")
    for ds, folder in d.motion_roots.items():
        if ds not in d.datasets:
            continue
        where = f"PHARL_MOTION_{ds.upper()}={folder}"
        _check(ds != "simfall", "data.motion_roots", "SimFall's motion comes from its ground truth, not a folder")
        _check(Path(folder).is_dir(), f"data.motion_roots.{ds}", f"{where}: no such folder")
        _check(any(Path(folder).glob("*.npz")), f"data.motion_roots.{ds}",
               f"{where}: no motion files (<traj_id>.npz) in the folder")
    w = cfg.windows
    _check(w.length_s > 0, "windows.length_s", "must be > 0")
    _check(0 < w.stride_s <= w.length_s * 4, "windows.stride_s", "must be > 0")
    _check(w.fps > 0 and float(w.length_s * w.fps).is_integer(), "windows.fps",
           "length_s * fps must be a whole number of frames")
    _check(cfg.clips.width >= 8 and cfg.clips.height >= 8, "clips.width", "clip size must be at least 8x8")
    _check(cfg.clips.crop in CLIP_CROPS, "clips.crop", f"{cfg.clips.crop!r} is not one of {CLIP_CROPS}")
    _check(0 <= cfg.clips.crop_margin <= 2, "clips.crop_margin", "must be in [0, 2]")
    _check(0 < cfg.clips.crop_min_frac <= 1, "clips.crop_min_frac", "must be in (0, 1]")
    _check(cfg.clips.person_source in PERSON_SOURCES, "clips.person_source",
           f"{cfg.clips.person_source!r} is not one of {PERSON_SOURCES}")
    _check(cfg.clips.crop_fit in CROP_FITS, "clips.crop_fit", f"{cfg.clips.crop_fit!r} is not one of {CROP_FITS}")
    _check(set(cfg.eval_world.counts) <= set(SIMFALL_DOMAINS), "eval_world.counts", f"domains must be among {SIMFALL_DOMAINS}")
    _check(cfg.eval_world.seed != cfg.simfall.seed, "eval_world.seed",
           f"the evaluation world needs its own generator seed (simfall.seed is also {cfg.simfall.seed})")
    _check(cfg.motion.noise_level >= 0, "motion.noise_level", "must be >= 0")
    from ..motion import NOISE_MODELS
    _check(cfg.motion.noise_model in NOISE_MODELS, "motion.noise_model",
           f"{cfg.motion.noise_model!r} is not one of {tuple(NOISE_MODELS)}")
    p = cfg.physics
    _check(p.boundary_velocity in ("zero", "finite-difference"), "physics.boundary_velocity",
           f"{p.boundary_velocity!r} is not 'zero' or 'finite-difference'")
    _check(p.horizon_s >= 0, "physics.horizon_s", "must be >= 0")
    _check(p.impulse_threshold >= 0, "physics.impulse_threshold", "must be >= 0")
    _check(p.perturbations >= 0, "physics.perturbations", "must be >= 0")
    _check(p.head_clearance_m >= 0, "physics.head_clearance_m", "must be >= 0 (0 = off)")
    _check(int(p.ik_iters) == p.ik_iters and p.ik_iters >= 1, "physics.ik_iters", "must be a whole number >= 1")
    _check(int(p.ik_iters_first) == p.ik_iters_first and p.ik_iters_first >= 1, "physics.ik_iters_first",
           "must be a whole number >= 1")
    _check(p.pd_gain_scale > 0, "physics.pd_gain_scale", "must be > 0")
    t = cfg.train
    _check(0 < t.width_mult <= 4, "train.width_mult", "must be in (0, 4]")
    _check(t.epochs >= 1, "train.epochs", "must be >= 1")
    _check(t.batch_size >= 4, "train.batch_size", "must be >= 4")
    _check(t.lr > 0, "train.lr", "must be > 0")
    _check(t.tau > 0, "train.tau", "must be > 0")
    _check(t.tau_p > 0, "train.tau_p", "must be > 0")
    _check(t.lambda_phys >= 0, "train.lambda_phys", "must be >= 0")
    _check(t.lambda_var >= 0, "train.lambda_var", "must be >= 0")
    _check(t.warmup_epochs >= 0, "train.warmup_epochs", "must be >= 0")
    _check(t.lr_schedule in LR_SCHEDULES, "train.lr_schedule", f"{t.lr_schedule!r} is not one of {LR_SCHEDULES}")
    _check(0 <= t.lr_warmup_frac < 1, "train.lr_warmup_frac", f"must be in [0, 1), got {t.lr_warmup_frac}")
    _check(t.traj_pos_dt_s >= 0, "train.traj_pos_dt_s", f"must be >= 0 s (0 = every window of the trajectory), "
           f"got {t.traj_pos_dt_s}")
    _check(t.phys_form in LOSS_FORMS, "train.phys_form", f"{t.phys_form!r} is not one of {LOSS_FORMS}")
    _check(t.phys_anchors in PHYS_ANCHORS, "train.phys_anchors", f"{t.phys_anchors!r} is not one of {PHYS_ANCHORS}")
    _check(t.checkpoint in CHECKPOINT_RULES, "train.checkpoint", f"{t.checkpoint!r} is not one of {CHECKPOINT_RULES}")
    _check(t.bt_dim >= 0, "train.bt_dim", f"must be >= 0 (0 = train.embed_dim), got {t.bt_dim}")
    _check(t.bt_batch_size == 0 or t.bt_batch_size >= 4, "train.bt_batch_size",
           f"must be 0 (= train.batch_size) or >= 4, got {t.bt_batch_size}")
    _check(t.bt_lambda >= 0, "train.bt_lambda", f"must be >= 0 (0 = 1/D), got {t.bt_lambda}")
    _check(t.label_mode in TRAIN_LABEL_COLUMNS, "train.label_mode",
           f"{t.label_mode!r} is not one of {TRAIN_LABEL_COLUMNS}")
    _check(t.var_on in ("p", "z"), "train.var_on", f"{t.var_on!r} is not 'p' or 'z'")
    _check(t.augment in AUGMENT_PRESETS, "train.augment", f"{t.augment!r} is not one of {AUGMENT_PRESETS}")
    _check(len(t.seeds) >= 1 and all(isinstance(x, int) and not isinstance(x, bool) for x in t.seeds),
           "train.seeds", f"expected a non-empty list of integers, got {t.seeds!r}")
    _check(isinstance(t.device, str) and (t.device in ("cpu", "cuda", "auto") or t.device.startswith("cuda:")),
           "train.device", f"{t.device!r} is not cpu, cuda, cuda:N or auto")
    _check(1 <= t.num_threads <= 1024, "train.num_threads", f"must be in [1, 1024] threads, got {t.num_threads}")
    _check(0 <= t.malloc_keep_mib <= 32, "train.malloc_keep_mib",
           f"must be in [0, 32] MiB (glibc caps the mmap threshold at 32 MiB; 0 = off), got {t.malloc_keep_mib}")
    _check(cfg.evaluation.bootstrap >= 0, "evaluation.bootstrap", "must be >= 0")
    _check(cfg.evaluation.probe_max_windows == 0 or cfg.evaluation.probe_max_windows >= PROBE_MIN_WINDOWS,
           "evaluation.probe_max_windows", f"must be 0 (the whole train split) or >= {PROBE_MIN_WINDOWS} windows, "
           f"got {cfg.evaluation.probe_max_windows}")
    ck = cfg.evaluation.checkpoints
    _check(isinstance(ck, list) and "best" in ck and set(ck) <= {"best", "final"}, "evaluation.checkpoints",
           f"{ck!r}: a list with 'best' and optionally 'final'")
    _check(cfg.evaluation.features in EMBED_FEATURES, "evaluation.features",
           f"{cfg.evaluation.features!r} is not 'z' (the embedding) or 'h' (the backbone's features)")
    return cfg


