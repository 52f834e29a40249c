"""The config sections: one dataclass per part of the paper, :class:`Config` holding them all, and what
stage keys hash of them (:meth:`Config.section_hash`, :func:`hashed_fields`).

Each section belongs to one part of the paper:
``simfall`` (built-in benchmark, docs/design.md §5), ``data`` (§4.1 datasets and splits), ``windows`` and
``clips`` (§3.5 window construction), ``motion`` / ``physics`` (§3.4 outcome extraction), ``train``
(§3.3, §4.4), ``evaluation`` (§4.2), ``eval_world`` (the development world, docs/design.md §10). The values
here are the defaults; a profile (:mod:`.profiles`) overrides some of them. Beside the sections stand the
names a field may take (the vocabularies :mod:`.checks` checks against).
"""
from __future__ import annotations

import copy
import dataclasses
import json
from dataclasses import dataclass, field
from typing import Any

from ..errors import PharlError
from ..keys import digest
from ..outcomes import LABEL_MODES

PROFILES = ("smoke", "cpu", "paper")       # their overrides of these defaults are in .profiles
DEFAULT_PROFILE = "cpu"
DATASETS = ("simfall", "le2i", "urfd", "caucafall", "gmdcsa24")
# SimFall domains mirror the capture conditions of the four real datasets (docs/datasets.md).
SIMFALL_DOMAINS = ("caucafall", "gmdcsa24", "le2i", "urfd")
# The paper's Table 1: [falls, no-falls] per domain, 550 trajectories (split 438 / 56 / 56 by trajectory)
PAPER_COUNTS = {"caucafall": [50, 50], "gmdcsa24": [79, 81], "le2i": [130, 60], "urfd": [60, 40]}


# a run trains on a pipeline label mode, or on SimFall's ground truth (the `pharl-gt` reference)
TRAIN_LABEL_COLUMNS = LABEL_MODES + tuple(f"gt_{m}" for m in LABEL_MODES)
CLIP_CROPS = ("full", "person")
PERSON_SOURCES = ("background", "pose")             # clips.person_source: data.clips, data.person_box
CROP_FITS = ("pad", "inside")                       # clips.crop_fit: data.person_box.window_crop_box
# SimFall's looks (simfall.camera / people / textures / lighting / degrade): "v1" / "none" render as SimFall
# always did; the others are the transfer study's levers (docs/transfer.md)
SIMFALL_LOOKS = {"camera": ("v1", "matched"), "people": ("v1", "everyday"), "textures": ("v1", "patterned"),
                 "lighting": ("v1", "varied"), "degrade": ("none", "video")}
AUGMENT_PRESETS = ("default", "strong", "posture", "posture-colour")   # learning.views.VIEW_PRESETS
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
                         "pd_gain_scale": 1.0, "bt_dim": 0, "bt_batch_size": 0, "bt_lambda": 0.0, "spec_key": "",
                         "camera": "v1", "people": "v1", "textures": "v1", "lighting": "v1", "degrade": "none",
                         "person_source": "background", "crop_fit": "pad"}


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
    # the look of the renders (SIMFALL_LOOKS; each lever draws from its own random stream, so one lever
    # moves nothing the others draw): the gmdcsa24 domain's camera as the real clips' grounding measures it;
    # everyday clothing, skin tones and builds; patterned floors, walls, fabrics and wall fittings; exposure
    # and colour casts; a camera's focus blur, white balance and compression
    camera: str = "v1"
    people: str = "v1"
    textures: str = "v1"
    lighting: str = "v1"
    degrade: str = "none"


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
    # person crop: where the person's boxes come from on real video ("pose": the pose stage's 2D landmarks,
    # background subtraction where a frame has no pose; SimFall, which has no pose stage, always uses
    # background subtraction), and what a crop larger than the frame does ("pad": it stays centred and edge
    # pixels repeat; "inside": it shrinks to fit the frame)
    person_source: str = "background"
    crop_fit: str = "pad"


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
    # previous frame) and on the first fitted frame (from the restarts); pharl_lib/studies/physics_levers.py
    ik_iters: int = 12
    ik_iters_first: int = 60
    # multiplies every PD actuator's kp and kv in the labeller's simulation (tracking and continuations); the
    # perturbed runs scale it further. python -m pharl_lib.studies.label_study --ceiling measured it (docs/pose.md §8)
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
    # Barlow Twins' own settings (the `bt` method only; learning/baselines/bt.py). 0 keeps what they were
    # derived from before they were fields: D = embed_dim, B = batch_size, lambda = 1/D.
    bt_dim: int = 0              # D, the BN projector's output dimension (0 = embed_dim)
    bt_batch_size: int = 0       # B, Barlow Twins' batch size (0 = batch_size)
    bt_lambda: float = 0.0       # lambda, the redundancy term's weight (0 = 1/D)
    # Not a setting: learning.train.method_view writes here the digest of a method spec that uses a trainer
    # hook added after the first runs (its own head, a momentum encoder, pinned train settings), so its runs
    # move to a folder of their own; "" for every other spec. A value given here is replaced.
    spec_key: str = ""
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
    """The development world (docs/design.md §10; the section keeps its first name, the evaluation world):
    a second SimFall draw that training never sees.

    Its own generator seed gives it its own rooms, camera mounts and actors; every other SimFall,
    motion, physics, window and clip setting is the training world's, so it is labelled by the same
    pipeline. All its trajectories are test trajectories (split ``world``). The sealed report world
    (pharl_lib/pipeline/report.py) has the same counts and the freeze file's seed.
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
    # fall, every trajectory kept as a CV group (probes.probe_subsample), so the probes' cost does not grow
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


SECTIONS = ("simfall", "data", "windows", "clips", "motion", "physics", "train", "evaluation", "eval_world")


def field_names(obj: Any) -> list[str]:
    return [f.name for f in dataclasses.fields(obj)]


def unknown_name(name: str, obj: Any) -> ConfigError:
    """The error for an unknown field ``name`` of ``obj`` (a Config or a section), listing the allowed ones."""
    if isinstance(obj, Config):
        return ConfigError(f"unknown config section '{name}'; sections: {', '.join(SECTIONS)}")
    return ConfigError(f"unknown config field '{name}'; fields of {name.rpartition('.')[0]}: "
                       f"{', '.join(field_names(obj))}")
