"""Profiles (``smoke``, ``cpu``, ``paper``) as plain dataclasses, and their validation.

One :class:`Config` object carries every setting a stage reads. ``load_config(profile)`` resolves a
named profile; the environment variable ``PHARL_PROFILE`` overrides the name a notebook passes, so
``PHARL_PROFILE=smoke pytest --nbval-lax notebooks`` runs every notebook small. Invalid values raise
:class:`ConfigError` naming the field (e.g. ``windows.length_s``).

Each section belongs to one part of the paper:
``simfall`` (built-in benchmark, DESIGN §5), ``data`` (§4.1 datasets and splits), ``windows`` and
``clips`` (§3.5 window construction), ``motion`` / ``physics`` (§3.4 outcome extraction), ``train``
(§3.3, §4.4), ``evaluation`` (§4.2).
"""
from __future__ import annotations

import copy
import dataclasses
import hashlib
import json
import os
from dataclasses import dataclass, field
from typing import Any

PROFILES = ("smoke", "cpu", "paper")
DEFAULT_PROFILE = "cpu"
DATASETS = ("simfall", "le2i", "urfd", "caucafall", "gmdcsa24")
# SimFall domains mirror the capture conditions of the four real datasets (docs/datasets.md).
SIMFALL_DOMAINS = ("caucafall", "gmdcsa24", "le2i", "urfd")


# Fields that change how fast a stage runs, never what it writes: left out of stage keys.
_NOT_HASHED = frozenset({"workers", "executor", "device", "amp", "channels_last"})


class ConfigError(ValueError):
    """A config value is invalid; the message names the field."""


@dataclass
class SimFallConfig:
    """Built-in synthetic fall benchmark generated with MuJoCo."""

    # domain -> [n_fall, n_no_fall]; the `paper` profile equals the paper's Table 1.
    counts: dict = field(default_factory=lambda: {
        "caucafall": [50, 50], "gmdcsa24": [79, 81], "le2i": [130, 60], "urfd": [60, 40]})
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
    split_fractions: list = field(default_factory=lambda: [438 / 550, 56 / 550, 56 / 550])
    split_seed: int = 0


@dataclass
class WindowConfig:
    """Fixed-length overlapping windows on each video's own clock."""

    length_s: float = 1.0
    stride_s: float = 0.5
    fps: float = 8.0            # frames per second sampled into each clip


@dataclass
class ClipConfig:
    """Decoded, resized window frames stored as a memory-mapped uint8 array."""

    width: int = 64
    height: int = 48


@dataclass
class MotionConfig:
    """3D motion given to the labeller (estimator-noise model for SimFall)."""

    noise_level: float = 1.0    # multiplies the default monocular-estimator noise model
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
    workers: int = 2
    executor: str = "local"                  # "local" processes or "dask://HOST:PORT" (pharl_lib/executors.py)
    seed: int = 0


@dataclass
class TrainConfig:
    """Encoder and optimisation (paper §4.4)."""

    width_mult: float = 0.25     # ResNet-18 channel multiplier (1.0 = standard ResNet-18)
    embed_dim: int = 128
    epochs: int = 10
    batch_size: int = 32
    lr: float = 1e-4
    weight_decay: float = 1e-4
    tau: float = 0.2             # trajectory-contrast temperature
    tau_p: float = 0.2           # physics-branch temperature
    lambda_phys: float = 1.0
    lambda_var: float = 1.0
    warmup_epochs: int = 2       # lambda_phys ramps up linearly over these epochs
    bank_size: int = 1024
    label_mode: str = "union"
    seeds: list = field(default_factory=lambda: [0, 1, 2])
    num_threads: int = 2
    device: str = "auto"         # cpu | cuda | cuda:N | auto (cuda when available); pharl_lib/learning/device.py
    amp: bool = True             # bf16 autocast on CUDA where supported (never on CPU)
    channels_last: bool = True   # channels-last convolutions on CUDA (never on CPU)


@dataclass
class EvalConfig:
    """Post-hoc evaluation (paper §4.2)."""

    bootstrap: int = 1000
    poa_pairs: int = 100000      # the paper's sampled POA estimate; the exact value is also reported
    knn_k: int = 10
    seed: int = 0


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

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    def section_hash(self, *sections: str, extra: Any = None) -> str:
        """Short stable hash of the named sections (and ``extra``), used to key stage folders."""
        payload = {s: {k: v for k, v in dataclasses.asdict(getattr(self, s)).items() if k not in _NOT_HASHED}
                   for s in sections}
        payload["extra"] = extra
        blob = json.dumps(payload, sort_keys=True, default=str).encode()
        return hashlib.sha256(blob).hexdigest()[:12]


# Overrides per profile, applied on top of the dataclass defaults (which are the `cpu` values).
_PROFILE_OVERRIDES: dict[str, dict] = {
    "smoke": {
        "simfall": {"counts": {"caucafall": [2, 2], "gmdcsa24": [2, 2], "le2i": [2, 2], "urfd": [2, 2]},
                    "width": 64, "duration_s": 4.0},
        "windows": {"fps": 4.0},
        "clips": {"width": 32, "height": 24},
        "train": {"width_mult": 0.125, "epochs": 2, "batch_size": 16, "bank_size": 128,
                  "warmup_epochs": 1, "seeds": [0]},
        "evaluation": {"bootstrap": 50, "poa_pairs": 2000},
    },
    "cpu": {
        "simfall": {"counts": {"caucafall": [13, 13], "gmdcsa24": [20, 20], "le2i": [32, 16], "urfd": [16, 10]}},
    },
    "paper": {
        "simfall": {"width": 320, "duration_s": 8.0},
        "windows": {"fps": 16.0},
        "clips": {"width": 112, "height": 112},
        "train": {"width_mult": 1.0, "epochs": 100, "batch_size": 64, "bank_size": 4096,
                  "warmup_epochs": 10, "seeds": [0, 1, 2], "num_threads": 16},
    },
}


def _apply(obj: Any, overrides: dict, where: str) -> None:
    for key, value in overrides.items():
        name = f"{where}.{key}" if where else key
        if not hasattr(obj, key):
            raise ConfigError(f"unknown config field '{name}'")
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
    for sec_name in ("simfall", "data", "windows", "clips", "motion", "physics", "train", "evaluation"):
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
    w = cfg.windows
    _check(w.length_s > 0, "windows.length_s", "must be > 0")
    _check(0 < w.stride_s <= w.length_s * 4, "windows.stride_s", "must be > 0")
    _check(w.fps > 0 and float(w.length_s * w.fps).is_integer(), "windows.fps",
           "length_s * fps must be a whole number of frames")
    _check(cfg.clips.width >= 8 and cfg.clips.height >= 8, "clips.width", "clip size must be at least 8x8")
    _check(cfg.motion.noise_level >= 0, "motion.noise_level", "must be >= 0")
    p = cfg.physics
    _check(p.boundary_velocity in ("zero", "finite-difference"), "physics.boundary_velocity",
           f"{p.boundary_velocity!r} is not 'zero' or 'finite-difference'")
    _check(p.horizon_s >= 0, "physics.horizon_s", "must be >= 0")
    _check(p.impulse_threshold >= 0, "physics.impulse_threshold", "must be >= 0")
    _check(p.perturbations >= 0, "physics.perturbations", "must be >= 0")
    t = cfg.train
    _check(0 < t.width_mult <= 4, "train.width_mult", "must be in (0, 4]")
    _check(t.epochs >= 1, "train.epochs", "must be >= 1")
    _check(t.batch_size >= 4, "train.batch_size", "must be >= 4")
    _check(t.lr > 0, "train.lr", "must be > 0")
    _check(t.tau > 0 and t.tau_p > 0, "train.tau", "temperatures must be > 0")
    _check(t.label_mode in ("union", "window", "continuation", "trajectory"), "train.label_mode",
           f"{t.label_mode!r} is not a label mode")
    _check(len(t.seeds) >= 1, "train.seeds", "at least one seed")
    _check(t.device in ("cpu", "cuda", "auto") or t.device.startswith("cuda:"), "train.device",
           f"{t.device!r} is not cpu, cuda, cuda:N or auto")
    _check(cfg.evaluation.bootstrap >= 0, "evaluation.bootstrap", "must be >= 0")
    return cfg


def resolve_profile(profile: str | None = None) -> str:
    """The profile name in force: ``PHARL_PROFILE`` wins over the argument, which wins over ``cpu``."""
    name = os.environ.get("PHARL_PROFILE") or profile or DEFAULT_PROFILE
    if name not in PROFILES:
        raise ConfigError(f"invalid config field 'profile': {name!r} is not one of {PROFILES}")
    return name


def load_config(profile: str | None = None, overrides: dict | None = None) -> Config:
    """Resolve a named profile (``PHARL_PROFILE`` overrides it), apply ``overrides``, validate.

    Dataset roots are filled from ``PHARL_DATA_<NAME>`` environment variables.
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
    return validate(cfg)
