"""Profiles (``smoke``, ``cpu``, ``paper``) as plain dataclasses, and their validation.

One :class:`Config` object carries every setting a stage reads. ``load_config(profile)`` resolves a
named profile; the environment variable ``PHARL_PROFILE`` overrides the name a notebook passes, so
``PHARL_PROFILE=smoke pytest --nbval-lax notebooks`` runs every notebook small. ``sets`` (the command
line's repeatable ``--set section.field=value``) override single fields, each value parsed to the
field's type (:func:`parse_set`). Invalid values raise :class:`ConfigError` naming the field (e.g.
``windows.length_s``) and, for an unknown name, the allowed ones.

Each section belongs to one part of the paper:
``simfall`` (built-in benchmark, docs/design.md §5), ``data`` (§4.1 datasets and splits), ``windows`` and
``clips`` (§3.5 window construction), ``motion`` / ``physics`` (§3.4 outcome extraction), ``train``
(§3.3, §4.4), ``evaluation`` (§4.2).
"""
from __future__ import annotations

import copy
import dataclasses
import json
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable

from .errors import PharlError
from .keys import digest
from .outcomes import LABEL_MODES

PROFILES = ("smoke", "cpu", "paper")
DEFAULT_PROFILE = "cpu"
DATASETS = ("simfall", "le2i", "urfd", "caucafall", "gmdcsa24")
# SimFall domains mirror the capture conditions of the four real datasets (docs/datasets.md).
SIMFALL_DOMAINS = ("caucafall", "gmdcsa24", "le2i", "urfd")
# The paper's Table 1: [falls, no-falls] per domain, 550 trajectories (split 438 / 56 / 56 by trajectory)
PAPER_COUNTS = {"caucafall": [50, 50], "gmdcsa24": [79, 81], "le2i": [130, 60], "urfd": [60, 40]}


# a run trains on a pipeline label mode, or on SimFall's ground truth (the `pharl-gt` reference)
TRAIN_LABEL_COLUMNS = LABEL_MODES + tuple(f"gt_{m}" for m in LABEL_MODES)
CLIP_CROPS = ("full", "person")
AUGMENT_PRESETS = ("default", "strong", "posture")   # the presets of learning.views.VIEW_PRESETS
LR_SCHEDULES = ("constant", "cosine")                 # learning.train.lr_at
LOSS_FORMS = ("sum", "out")                           # objectives.multi_positive_nce
PHYS_ANCHORS = ("contact", "all")                     # objectives.build_relations (train.phys_anchors)
CHECKPOINT_RULES = ("min_val_loss", "last_epoch")      # learning.train.train_run: which epoch is best.pt

# Fields that change how fast a stage runs, never what it writes: left out of stage keys.
NOT_HASHED = frozenset({"workers", "num_threads", "executor", "device", "amp", "channels_last",
                        "fill_uninitialized", "malloc_keep_mib"})
# Fields added after caches existed, left out of stage keys while they hold the value that reproduces what
# the stage did before them, so that adding an option re-keys nothing (any other value keys the stage).
HASHED_UNLESS_DEFAULT = {"noise_model": "default", "ik_iters": 12, "ik_iters_first": 60, "features": "z",
                         "pd_gain_scale": 1.0}


# what evaluation.features may score: the unit-norm embedding z (paper §4.2), or the backbone's features h
EMBED_FEATURES = ("z", "h")

PROBE_MIN_WINDOWS = 500   # the least evaluation.probe_max_windows: 100 per grouped-CV fold of the probes


class ConfigError(PharlError, ValueError):
    """A config value is invalid; the message names the field."""


@dataclass
class SimFallConfig:
    """Built-in synthetic fall benchmark generated with MuJoCo."""

    # domain -> [n_fall, n_no_fall]; the `cpu` and `paper` profiles use the paper's Table 1 (PAPER_COUNTS)
    counts: dict = field(default_factory=lambda: copy.deepcopy(PAPER_COUNTS))
    width: int = 128            # rendered video width (px); height follows the domain's aspect ratio
    duration_s: float = 6.0     # nominal trajectory length (s); scenarios vary around it
    sim_dt: float = 0.002       # MuJoCo timestep (s)
    workers: int = 2            # generator processes
    executor: str = "local"     # "local" processes or "dask://HOST:PORT" (pharl_lib/executors.py)
    max_retries: int = 3        # unstable simulations are retried with a new seed
    seed: int = 0


@dataclass
class DataConfig:
    """Which datasets make the unified benchmark, and how it is split."""

    datasets: list = field(default_factory=lambda: ["simfall"])
    roots: dict = field(default_factory=dict)  # dataset -> root; PHARL_DATA_<NAME> overrides
    motion_roots: dict = field(default_factory=dict)  # dataset -> folder of <traj_id>.npz; PHARL_MOTION_<NAME>
    split_fractions: list = field(default_factory=lambda: [438 / 550, 56 / 550, 56 / 550])
    split_seed: int = 0


@dataclass
class WindowConfig:
    """Fixed-length overlapping windows on each video's own clock."""

    length_s: float = 1.0
    stride_s: float = 0.5
    fps: float = 4.0            # frames per second sampled into each clip (cpu: 4, set by the lever study)


@dataclass
class ClipConfig:
    """Decoded, resized window frames stored as a memory-mapped uint8 array."""

    width: int = 64
    height: int = 48
    crop: str = "person"        # "person": a per-window box around the person (the lever study); "full": the frame
    crop_margin: float = 0.25   # person crop: margin around the window's union box, per side (fraction)
    crop_min_frac: float = 0.35  # person crop: at least this fraction of the frame height


@dataclass
class MotionConfig:
    """3D motion given to the labeller (estimator-noise model for SimFall)."""

    noise_level: float = 1.0    # multiplies the monocular-estimator noise model's magnitudes and drop rates
    noise_model: str = "default"  # or "blazepose": calibrated to the BlazePose path (pharl_lib/motion.py)
    seed: int = 0


@dataclass
class PhysicsConfig:
    """Retargeting, simulation and window-label construction (paper §3.4)."""

    sim_dt: float = 0.002
    horizon_s: float = 0.5                   # continuation horizon from every window boundary
    boundary_velocity: str = "finite-difference"  # or "zero" (the paper's choice)
    impulse_threshold: float = 0.0           # N·s; the paper's 0.0, or a calibrated value
    perturbations: int = 0                   # K perturbed simulations combined by majority
    friction: float = 1.0
    solref_timeconst: float = 0.02
    posture_hold: float = 0.15               # s, weak posture weld while the reference is settled (0 = off)
    posture_floor: float = -0.10             # m, that weld's target puts the lowest geom this far below the floor
    posture_max_speed: float = 0.5           # m/s, the weld acts only while the reference root is slower
    # m; a head contact counts only where the labeller's input motion (gap-filled, retarget's floor shift
    # applied) brings the head joint this close to the floor within 0.1 s of the contact (0 = off, every head
    # contact counts: the paper, and the default; the `cpu` profile uses 0.2). docs/pose.md §7 measured it.
    head_clearance_m: float = 0.0
    # IK iterations per video frame (Levenberg-Marquardt steps of retarget.fit_joints, warm-started from the
    # previous frame) and on the first fitted frame (from the restarts); benchmarks/physics_levers.py
    ik_iters: int = 12
    ik_iters_first: int = 60
    # multiplies every PD actuator's kp and kv in the labeller's simulation (tracking and continuations); the
    # perturbed runs scale it further. benchmarks/label_study.py --ceiling measured it (docs/pose.md §8)
    pd_gain_scale: float = 1.0
    workers: int = 2
    executor: str = "local"                  # "local" processes or "dask://HOST:PORT" (pharl_lib/executors.py)
    seed: int = 0


@dataclass
class TrainConfig:
    """Encoder and optimisation (paper §4.4)."""

    width_mult: float = 0.25     # ResNet-18 channel multiplier (1.0 = standard ResNet-18)
    embed_dim: int = 128
    epochs: int = 2              # cpu: 2 on the 550-trajectory world, 308 steps (the learning study; docs/design.md §9)
    batch_size: int = 32
    lr: float = 1e-4
    weight_decay: float = 1e-4
    tau: float = 0.2             # trajectory-contrast temperature
    tau_p: float = 0.2           # physics-branch temperature
    lambda_phys: float = 1.0
    lambda_var: float = 1.0
    warmup_epochs: int = 1       # lambda_phys ramps up linearly over these epochs
    lr_schedule: str = "constant"  # "constant" (lr throughout) | "cosine" (linear warm-up, then cosine decay to 0)
    lr_warmup_frac: float = 0.0  # share of all steps the lr ramps up linearly over (either schedule)
    traj_pos_dt_s: float = 0.0   # trajectory positives: windows within this many s of the anchor (0 = every
                                 # window of the trajectory, Eq. 1/5 read literally; > 0 a documented deviation)
    phys_form: str = "sum"       # L_physics form: "sum" (sum inside the log, Eq. 7) | "out" (SupCon's L_out)
    phys_anchors: str = "contact"  # L_physics anchors: "contact" (Trunk/Head, Eq. 6 read literally) | "all" (every
                                 # labelled window, Supported too, with exact-class positives; a documented deviation)
    checkpoint: str = "min_val_loss"  # the weights scored as "best": "min_val_loss" (the paper's) | "last_epoch"
    bank_size: int = 1024
    label_mode: str = "union"
    var_on: str = "z"            # where L_var acts: "z" sqrt(D) * z (the lever study), "p" pre-normalisation projections
    augment: str = "posture"     # view augmentation preset (AUGMENT_PRESETS; learning.views.VIEW_PRESETS);
                                 # "posture" keeps the body's aspect ratio (the lever study; docs/design.md §9)
    seeds: list = field(default_factory=lambda: [0, 1, 2])
    # Where and how fast a run trains, never what it learns (NOT_HASHED; pharl_lib/learning/device.py,
    # benchmarks/README.md):
    num_threads: int = 2         # torch threads per process (make runs: 2 processes x 1)
    device: str = "auto"         # cpu | cuda | cuda:N | auto (cuda when available)
    amp: bool = True             # bf16 autocast on CUDA where supported (never on CPU)
    channels_last: bool = True   # NHWC convolutions, on CUDA and on the CPU (float32 round-off vs NCHW)
    fill_uninitialized: bool = False  # NaN-fill new tensors under deterministic mode (a debugging guard)
    malloc_keep_mib: int = 32    # glibc keeps freed blocks up to this size: no page faults per step (0 = off)


@dataclass
class EvalWorldConfig:
    """The evaluation world (docs/design.md §10): a second SimFall draw that training never sees.

    Its own generator seed gives it its own rooms, camera mounts and actors; every other SimFall,
    motion, physics, window and clip setting is the training world's, so it is labelled by the same
    pipeline. All its trajectories are test trajectories (split ``world``).
    """

    seed: int = 1000
    counts: dict = field(default_factory=lambda: {
        "caucafall": [28, 28], "gmdcsa24": [43, 43], "le2i": [70, 32], "urfd": [33, 23]})


@dataclass
class EvalConfig:
    """Post-hoc evaluation (paper §4.2)."""

    bootstrap: int = 1000
    poa_pairs: int = 100000      # the paper's sampled POA estimate; the exact value is also reported
    knn_k: int = 10
    seed: int = 0
    # The probes are fitted on at most this many train windows: a seeded subsample stratified by class and
    # fall, every trajectory kept as a CV group (metrics.probe_subsample), so the probes' cost does not grow
    # with the training world. Above the `cpu` profile's 1,232 train windows; 0 = the whole train split.
    probe_max_windows: int = 1500
    workers: int = 2             # processes for the paired bootstrap (pipeline.paired_table); not hashed
    # checkpoints embedded and scored; "best" (lowest validation loss) is the one every table reports.
    # Add "final" to score the last epoch's weights too (it doubles the evaluation's cost).
    checkpoints: list = field(default_factory=lambda: ["best"])
    # what is scored: "z" the unit-norm embedding (paper §4.2), or "h" the backbone's pooled features before
    # the projection head (unit norm), where self-supervised methods are usually read out; a study lever
    features: str = "z"


@dataclass
class Config:
    profile: str = DEFAULT_PROFILE
    simfall: SimFallConfig = field(default_factory=SimFallConfig)
    data: DataConfig = field(default_factory=DataConfig)
    windows: WindowConfig = field(default_factory=WindowConfig)
    clips: ClipConfig = field(default_factory=ClipConfig)
    motion: MotionConfig = field(default_factory=MotionConfig)
    physics: PhysicsConfig = field(default_factory=PhysicsConfig)
    train: TrainConfig = field(default_factory=TrainConfig)
    evaluation: EvalConfig = field(default_factory=EvalConfig)
    eval_world: EvalWorldConfig = field(default_factory=EvalWorldConfig)

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    def section_hash(self, *sections: str, extra: Any = None) -> str:
        """Short stable hash of the named sections (and ``extra``), used to key stage folders
        (:func:`hashed_fields` of each)."""
        payload = {s: hashed_fields(dataclasses.asdict(getattr(self, s))) for s in sections}
        payload["extra"] = extra
        return digest(json.dumps(payload, sort_keys=True, default=str))


def hashed_fields(values: dict) -> dict:
    """A section's ``values`` (as a dict) less the :data:`NOT_HASHED` fields and the
    :data:`HASHED_UNLESS_DEFAULT` fields at their default: what stage keys hash."""
    return {k: v for k, v in values.items()
            if k not in NOT_HASHED and not (k in HASHED_UNLESS_DEFAULT and v == HASHED_UNLESS_DEFAULT[k])}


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
    "cpu": {
        "physics": {"sim_dt": 0.004, "ik_iters": 6, "ik_iters_first": 30, "head_clearance_m": 0.2},
        "train": {"lr": 1e-3, "lr_schedule": "cosine", "lr_warmup_frac": 0.1, "tau_p": 0.1,
                  "checkpoint": "last_epoch", "phys_anchors": "all", "lambda_phys": 25.0, "warmup_epochs": 0},
    },
    "paper": {
        "simfall": {"width": 320, "duration_s": 8.0},
        "windows": {"fps": 16.0},
        "clips": {"width": 112, "height": 112},
        "train": {"width_mult": 1.0, "epochs": 100, "batch_size": 64, "bank_size": 4096,
                  "warmup_epochs": 10, "seeds": [0, 1, 2], "num_threads": 16},
    },
}


SECTIONS = ("simfall", "data", "windows", "clips", "motion", "physics", "train", "evaluation", "eval_world")


def _field_names(obj: Any) -> list[str]:
    return [f.name for f in dataclasses.fields(obj)]


def _unknown(name: str, obj: Any) -> ConfigError:
    """The error for an unknown field ``name`` of ``obj`` (a Config or a section), listing the allowed ones."""
    if isinstance(obj, Config):
        return ConfigError(f"unknown config section '{name}'; sections: {', '.join(SECTIONS)}")
    return ConfigError(f"unknown config field '{name}'; fields of {name.rpartition('.')[0]}: "
                       f"{', '.join(_field_names(obj))}")


def _apply(obj: Any, overrides: dict, where: str) -> None:
    for key, value in overrides.items():
        name = f"{where}.{key}" if where else key
        if not hasattr(obj, key) or (isinstance(obj, Config) and key not in SECTIONS and key != "profile"):
            raise _unknown(name, obj)
        current = getattr(obj, key)
        if dataclasses.is_dataclass(current) and isinstance(value, dict):
            _apply(current, value, name)
        else:
            setattr(obj, key, copy.deepcopy(value))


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
    _check(set(cfg.eval_world.counts) <= set(SIMFALL_DOMAINS), "eval_world.counts", f"domains must be among {SIMFALL_DOMAINS}")
    _check(cfg.eval_world.seed != cfg.simfall.seed, "eval_world.seed",
           f"the evaluation world needs its own generator seed (simfall.seed is also {cfg.simfall.seed})")
    _check(cfg.motion.noise_level >= 0, "motion.noise_level", "must be >= 0")
    from .motion import NOISE_MODELS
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


def resolve_profile(profile: str | None = None) -> str:
    """The profile name in force: ``PHARL_PROFILE`` wins over the argument, which wins over ``cpu``."""
    name = os.environ.get("PHARL_PROFILE") or profile or DEFAULT_PROFILE
    if name not in PROFILES:
        raise ConfigError(f"invalid config field 'profile': {name!r} is not one of {PROFILES}")
    return name


_TRUE, _FALSE = ("true", "1", "yes", "on"), ("false", "0", "no", "off")


def _parse_value(text: str, default: Any, name: str, item: str) -> Any:
    """``text`` as the type of ``default`` (a field's default value); ConfigError naming ``name`` if it is not."""
    def bad(expected: str) -> ConfigError:
        return ConfigError(f"invalid config field '{name}' (--set {item}): expected {expected}, got {text!r}")

    def json_or_str(t: str) -> Any:
        try:
            return json.loads(t)
        except ValueError:
            return t

    if isinstance(default, bool):
        if text.strip().lower() not in _TRUE + _FALSE:
            raise bad("true or false")
        return text.strip().lower() in _TRUE
    if isinstance(default, int):
        try:
            return int(text)
        except ValueError:
            raise bad("an integer") from None
    if isinstance(default, float):
        try:
            return float(text)
        except ValueError:
            raise bad("a number") from None
    if isinstance(default, list):
        if text.strip().startswith("["):
            value = json_or_str(text)
            if not isinstance(value, list):
                raise bad("a JSON list or comma-separated values")
            return value
        return [json_or_str(v.strip()) for v in text.split(",") if v.strip()]
    if isinstance(default, dict):
        value = json_or_str(text)
        if not isinstance(value, dict):
            raise bad('a JSON object, e.g. {"key": value}')
        return value
    return text


def parse_set(item: str, cfg: Config | None = None) -> tuple[tuple[str, ...], Any]:
    """Parse one ``section.field=value`` (or ``section.field.key=value`` for a dict field such as
    ``simfall.counts.le2i=[3,3]``) into ``(path, value)``, the value typed like the field in ``cfg``.

    Booleans take true/false/1/0/yes/no; lists take JSON (``[0, 1]``) or comma-separated values
    (``simfall,le2i``); dicts and a dict's entries take JSON. Raises :class:`ConfigError` naming the
    field, and listing the allowed sections or fields when a name is unknown.
    """
    cfg = cfg or Config()
    key, sep, text = item.partition("=")
    path = tuple(p.strip() for p in key.split("."))
    if not sep or len(path) < 2 or not all(path):
        raise ConfigError(f"--set expects section.field=value, got {item!r}; sections: {', '.join(SECTIONS)}")
    sec_name, fname = path[0], path[1]
    if sec_name not in SECTIONS:
        raise _unknown(sec_name, cfg)
    sec = getattr(cfg, sec_name)
    if fname not in _field_names(sec):
        raise _unknown(f"{sec_name}.{fname}", sec)
    default = getattr(sec, fname)
    name = ".".join(path)
    if len(path) == 2:
        return path, _parse_value(text, default, name, item)
    if len(path) == 3 and isinstance(default, dict):
        sample = next(iter(default.values()), "")
        if isinstance(sample, str):                    # e.g. data.roots.le2i=/data/le2i
            return path, text
        try:
            return path, json.loads(text)
        except ValueError:
            raise ConfigError(f"invalid config field '{name}' (--set {item}): expected JSON like "
                              f"{json.dumps(sample)}, got {text!r}") from None
    raise ConfigError(f"--set {item}: '{sec_name}.{fname}' is a {type(default).__name__}, not a dict; "
                      f"use --set {sec_name}.{fname}=value")


def _set(cfg: Config, path: tuple[str, ...], value: Any) -> None:
    sec = getattr(cfg, path[0])
    if len(path) == 2:
        setattr(sec, path[1], copy.deepcopy(value))
    else:
        getattr(sec, path[1])[path[2]] = copy.deepcopy(value)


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
        _set(cfg, *parse_set(item, cfg))
    return validate(cfg)
