"""3D motion given to the physics labeller: the motion contract (docs/design.md §6), an estimator-noise model for
SimFall ground truth, and input checks. Estimators' skeletons (SMPL-24, BlazePose-33) are mapped onto the
contract's Human3.6M-17 joints by :mod:`pharl_lib.pose.skeletons`.

Contract (``motion/<id>.npz``): ``joints`` float32 (T, 17, 3), metres, world frame, z up, floor at z = 0,
Human3.6M-17 order (:data:`H36M_JOINTS`); ``conf`` float32 (T, 17) in [0, 1]; ``fps``; ``source``.
A dropped joint is NaN with conf 0.

Estimator-noise model (:func:`add_estimator_noise`), at ``noise_level = 1`` (components scale linearly):

* per-joint temporally correlated error (low-pass, ~0.25 s correlation) of 2.5 cm across the camera ray and
  6 cm along it (monocular depth is the weak direction);
* white per-frame jitter, 1 cm per axis;
* a slowly drifting root offset shared by all joints (Ornstein-Uhlenbeck, stationary 4 cm per horizontal axis
  and 1.5 cm vertically, 2 s time constant), i.e. world-grounding drift;
* dropped frames: bursts of 1-6 frames (about 2 % of frames) where every joint is NaN with conf 0, and single
  occluded joints (about 1 % of joint-frames).

Two components are off in the default model and on in the ``"blazepose"`` model (:data:`NOISE_MODELS`,
``motion.noise_model``), calibrated to the BlazePose label path on SimFall (docs/pose.md §9):

* **losing the person while down**: while the true pelvis is below ``down_height_m``, whole frames drop in
  bursts at rate ``down_drop_p`` (a detector misses a body lying on the floor);
* **a tilted ground plane**: the whole trajectory rotated by one draw of N(0, ``tilt_sd_deg``) degrees about a
  random horizontal axis through its first root position (the grounded "up" is off, so the further the
  body is from where it stood, the more its heights are off). A constant vertical offset would be removed by
  retargeting's floor alignment; a tilt is not.

They draw from their own random stream, so the default model's output is unchanged by their existence.

Measured (6 s of a standing-then-falling skeleton at 30 fps, camera 4 m away, mean of 5 seeds; the check is
``tests/test_motion.py::test_noise_mpjpe_scales``): MPJPE over visible joints **8.0 cm at noise_level = 1**
(0.5 -> 4.0 cm, 2 -> 15.9 cm: linear), in the range reported for monocular world-grounded estimators (5-10 cm).
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from . import paths
from .errors import PharlError
from .seeding import rng as make_rng

H36M_JOINTS = ("pelvis", "r_hip", "r_knee", "r_ankle", "l_hip", "l_knee", "l_ankle", "spine", "thorax",
               "neck", "head", "l_shoulder", "l_elbow", "l_wrist", "r_shoulder", "r_elbow", "r_wrist")
J = {n: i for i, n in enumerate(H36M_JOINTS)}
# (parent, child) bones of the H36M-17 tree
H36M_BONES = (("pelvis", "r_hip"), ("r_hip", "r_knee"), ("r_knee", "r_ankle"), ("pelvis", "l_hip"),
              ("l_hip", "l_knee"), ("l_knee", "l_ankle"), ("pelvis", "spine"), ("spine", "thorax"),
              ("thorax", "neck"), ("neck", "head"), ("thorax", "l_shoulder"), ("l_shoulder", "l_elbow"),
              ("l_elbow", "l_wrist"), ("thorax", "r_shoulder"), ("r_shoulder", "r_elbow"), ("r_elbow", "r_wrist"))
# Generous plausible bone-length ranges (m) for people of 1.0-2.1 m stature.
BONE_RANGES = {
    ("pelvis", "r_hip"): (0.04, 0.22), ("pelvis", "l_hip"): (0.04, 0.22),
    ("r_hip", "r_knee"): (0.22, 0.65), ("l_hip", "l_knee"): (0.22, 0.65),
    ("r_knee", "r_ankle"): (0.22, 0.65), ("l_knee", "l_ankle"): (0.22, 0.65),
    ("pelvis", "spine"): (0.06, 0.40), ("spine", "thorax"): (0.06, 0.40),
    ("thorax", "neck"): (0.02, 0.30), ("neck", "head"): (0.04, 0.35),
    ("thorax", "l_shoulder"): (0.06, 0.30), ("thorax", "r_shoulder"): (0.06, 0.30),
    ("l_shoulder", "l_elbow"): (0.15, 0.45), ("r_shoulder", "r_elbow"): (0.15, 0.45),
    ("l_elbow", "l_wrist"): (0.13, 0.40), ("r_elbow", "r_wrist"): (0.13, 0.40),
}


class MotionError(PharlError, ValueError):
    """Motion that violates the contract; the message names the trajectory/file and the reason."""


@dataclass
class Motion:
    joints: np.ndarray   # (T, 17, 3) float32
    conf: np.ndarray     # (T, 17) float32
    fps: float
    source: str
    name: str = ""

    @property
    def n_frames(self) -> int:
        return int(self.joints.shape[0])

    @property
    def duration_s(self) -> float:
        return self.n_frames / float(self.fps)


# ----------------------------------------------------------------------------------------------------------
# contract
# ----------------------------------------------------------------------------------------------------------
def validate_motion(joints, conf, fps, source="", name: str = "motion") -> Motion:
    """Check shapes, dtypes, ranges; return a :class:`Motion` (float32 copies). Raises :class:`MotionError`."""
    j = np.asarray(joints)
    if j.ndim != 3 or j.shape[1:] != (17, 3):
        raise MotionError(f"{name}: joints must have shape (T, 17, 3), got {j.shape}")
    if j.shape[0] < 1:
        raise MotionError(f"{name}: joints has no frames")
    c = np.asarray(conf)
    if c.shape != j.shape[:2]:
        raise MotionError(f"{name}: conf must have shape {j.shape[:2]}, got {c.shape}")
    if not np.issubdtype(j.dtype, np.floating) or not np.issubdtype(c.dtype, np.number):
        raise MotionError(f"{name}: joints must be floating point and conf numeric")
    if np.isinf(j).any():
        raise MotionError(f"{name}: joints contain inf")
    if np.isnan(c).any() or (c < 0).any() or (c > 1).any():
        raise MotionError(f"{name}: conf must be in [0, 1] without NaN")
    try:
        fps_f = float(np.asarray(fps))
    except (TypeError, ValueError) as e:
        raise MotionError(f"{name}: fps is not a number ({fps!r})") from e
    if not (fps_f > 0 and np.isfinite(fps_f)):
        raise MotionError(f"{name}: fps must be a positive number, got {fps!r}")
    finite = np.isfinite(j).all(-1)
    if finite.any() and np.nanmax(np.abs(j)) > 1e3:
        raise MotionError(f"{name}: joint coordinates exceed 1 km: not metres?")
    c = c.astype(np.float32).copy()
    c[~finite] = 0.0
    return Motion(j.astype(np.float32), c, fps_f, str(source), name)


def save_motion(path, joints, conf, fps, source) -> Path:
    """Validate and write ``motion/<id>.npz`` atomically."""
    path = Path(path)
    m = validate_motion(joints, conf, fps, source, name=path.name)
    paths.write_npz(path, joints=m.joints, conf=m.conf, fps=np.float64(m.fps), source=np.str_(m.source))
    return path


def load_motion(path) -> Motion:
    """Read and validate a motion file; :class:`MotionError` names the file and the reason."""
    path = Path(path)
    try:
        with np.load(path, allow_pickle=False) as z:
            missing = [k for k in ("joints", "conf", "fps") if k not in z.files]
            if missing:
                raise MotionError(f"{path.name}: missing arrays {missing}")
            joints, conf, fps = z["joints"], z["conf"], z["fps"]
            source = str(z["source"]) if "source" in z.files else ""
    except MotionError:
        raise
    except Exception as e:  # unreadable / truncated / not an npz
        raise MotionError(f"{path.name}: unreadable motion file ({type(e).__name__}: {e})") from e
    return validate_motion(joints, conf, fps, source, name=path.stem)


# ----------------------------------------------------------------------------------------------------------
# bad input: gaps and bone lengths
# ----------------------------------------------------------------------------------------------------------
def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """[start, end) runs of True in a 1-D bool array."""
    if not mask.any():
        return []
    d = np.diff(np.concatenate([[0], mask.astype(np.int8), [0]]))
    return list(zip(np.flatnonzero(d == 1).tolist(), np.flatnonzero(d == -1).tolist()))


def fill_gaps(joints, conf, fps, max_gap_s: float = 0.25, name: str = "motion", interp_conf: float = 0.5):
    """Interpolate missing joints (NaN or conf 0) over gaps of at most ``max_gap_s``; flag longer ones.

    Interior gaps are interpolated linearly, gaps touching either end are held at the nearest valid value.
    Filled entries get ``conf = interp_conf`` (scaled by the neighbours' confidence). Longer gaps stay NaN with
    conf 0 and are reported. Returns ``(joints, conf, report)`` with report entries
    ``{"traj", "kind": "gap_filled" | "long_gap" | "joint_missing", "joint", "start", "end", "reason"}``.
    """
    j = np.array(joints, dtype=np.float32, copy=True)
    c = np.array(conf, dtype=np.float32, copy=True)
    T = j.shape[0]
    max_gap = int(round(max_gap_s * float(fps)))
    report = []
    missing = ~np.isfinite(j).all(-1) | (c <= 0)
    j[missing] = np.nan
    c[missing] = 0.0
    t = np.arange(T)
    for k in range(j.shape[1]):
        miss = missing[:, k]
        if not miss.any():
            continue
        valid = np.flatnonzero(~miss)
        if len(valid) == 0:
            report.append({"traj": name, "kind": "joint_missing", "joint": H36M_JOINTS[k] if j.shape[1] == 17 else k,
                           "start": 0, "end": T, "reason": "joint never observed"})
            continue
        for s, e in _runs(miss):
            jn = H36M_JOINTS[k] if j.shape[1] == 17 else k
            if e - s > max_gap:
                report.append({"traj": name, "kind": "long_gap", "joint": jn, "start": s, "end": e,
                               "reason": f"{e - s} frames missing (> {max_gap} = {max_gap_s} s): left NaN"})
                continue
            for a in range(3):
                j[s:e, k, a] = np.interp(t[s:e], valid, j[valid, k, a])
            nb = [c[i, k] for i in (s - 1, e) if 0 <= i < T and not miss[i]]
            c[s:e, k] = interp_conf * (min(nb) if nb else 1.0)
            report.append({"traj": name, "kind": "gap_filled", "joint": jn, "start": s, "end": e,
                           "reason": f"{e - s} frames interpolated"})
    return j, c, report


def bone_lengths(joints) -> np.ndarray:
    """(T, 16) bone lengths of :data:`H36M_BONES` (NaN where a joint is missing)."""
    j = np.asarray(joints, dtype=np.float64)
    return np.stack([np.linalg.norm(j[:, J[b]] - j[:, J[a]], axis=-1) for a, b in H36M_BONES], axis=1)


def check_bones(joints, name: str = "motion", max_cv: float = 0.35, raise_error: bool = False) -> list[dict]:
    """Report implausible bone lengths: a median outside :data:`BONE_RANGES`, or a bone whose length varies
    too much over time (coefficient of variation > ``max_cv``). Entries ``{"traj", "kind": "bone_length",
    "bone", "median_m", "reason"}``; ``raise_error=True`` raises :class:`MotionError` on the first one."""
    L = bone_lengths(joints)
    report = []
    for i, bone in enumerate(H36M_BONES):
        li = L[:, i][np.isfinite(L[:, i])]
        bname = f"{bone[0]}-{bone[1]}"
        if len(li) == 0:
            report.append({"traj": name, "kind": "bone_length", "bone": bname, "median_m": float("nan"),
                           "reason": "never observed"})
            continue
        med = float(np.median(li))
        lo, hi = BONE_RANGES[bone]
        if not lo <= med <= hi:
            report.append({"traj": name, "kind": "bone_length", "bone": bname, "median_m": med,
                           "reason": f"median length {med:.3f} m outside plausible [{lo}, {hi}] m"})
        elif len(li) > 2 and med > 0:
            cv = float(np.std(li) / med)
            if cv > max_cv:
                report.append({"traj": name, "kind": "bone_length", "bone": bname, "median_m": med,
                               "reason": f"length varies over time (CV {cv:.2f} > {max_cv})"})
    if raise_error and report:
        r = report[0]
        raise MotionError(f"{name}: implausible bone {r['bone']}: {r['reason']}")
    return report


def prepare_motion(motion: Motion, max_gap_s: float = 0.25) -> tuple[Motion, list[dict]]:
    """Gap filling + bone checks, the labeller's input cleaning. Returns the cleaned motion and its report."""
    j, c, rep = fill_gaps(motion.joints, motion.conf, motion.fps, max_gap_s, motion.name)
    rep += check_bones(j, motion.name)
    return Motion(j, c, motion.fps, motion.source, motion.name), rep


# ----------------------------------------------------------------------------------------------------------
# frames and floor
# ----------------------------------------------------------------------------------------------------------
def y_up_to_z_up(joints) -> np.ndarray:
    """Rotate y-up (x right, y up, z toward the viewer) coordinates into z-up: (x, y, z) -> (x, -z, y)."""
    j = np.asarray(joints)
    return np.stack([j[..., 0], -j[..., 2], j[..., 1]], axis=-1)


def align_floor(joints, percentile: float = 5.0, ankle_height: float = 0.075) -> np.ndarray:
    """Shift z so the ``percentile``-th lowest ankle height sits ``ankle_height`` above z = 0."""
    j = np.array(joints, dtype=np.float32, copy=True)
    a = j[:, [J["r_ankle"], J["l_ankle"]], 2]
    low = np.nanmin(a, axis=1)
    low = low[np.isfinite(low)]
    if len(low):
        j[..., 2] -= np.percentile(low, percentile) - ankle_height
    return j


# ----------------------------------------------------------------------------------------------------------
# estimator-noise model
# ----------------------------------------------------------------------------------------------------------
NOISE_DEFAULTS = dict(
    lateral_m=0.025,     # correlated per-joint error across the camera ray
    depth_m=0.06,        # ... and along it
    corr_s=0.25,         # correlation time of the per-joint error
    jitter_m=0.01,       # white per-frame jitter per axis
    drift_xy_m=0.04,     # stationary std of the root drift per horizontal axis
    drift_z_m=0.015,     # ... vertically
    drift_tau_s=2.0,     # drift time constant
    drop_frame_p=0.02,   # fraction of frames dropped (in bursts)
    drop_burst=(1, 6),   # burst length range (frames)
    drop_joint_p=0.01,   # fraction of single joint-frames occluded
    down_drop_p=0.0,     # while the true pelvis is below down_height_m: fraction of frames dropped (in bursts)
    down_height_m=0.5,
    tilt_sd_deg=0.0,     # std of one ground-plane tilt per trajectory (the grounded up direction's error)
)
# named noise models (``motion.noise_model``): overrides of NOISE_DEFAULTS; "blazepose" is calibrated to the
# BlazePose label path's confusion on SimFall (pharl_lib/studies/calibrate_noise.py, docs/pose.md §9)
NOISE_MODELS = {"default": {}, "blazepose": {"down_drop_p": 0.6, "tilt_sd_deg": 20.0}}


def _ou(g: np.random.Generator, T: int, dim: int, std: float, tau_frames: float) -> np.ndarray:
    """Stationary Ornstein-Uhlenbeck process (T, dim) with the given std and time constant (frames)."""
    a = float(np.exp(-1.0 / max(tau_frames, 1e-6)))
    e = g.standard_normal((T, dim)) * std * np.sqrt(1 - a * a)
    x = np.empty((T, dim))
    x[0] = g.standard_normal(dim) * std
    for t in range(1, T):
        x[t] = a * x[t - 1] + e[t]
    return x


def add_estimator_noise(joints, fps, camera_pos, noise_level: float = 1.0, seed: int = 0, key=(),
                        conf=None, params: dict | None = None):
    """Ground-truth joints (T, 17, 3) -> what a monocular world-grounded estimator would return.

    ``camera_pos``: (3,) camera centre in the world frame (depth error is along each joint's camera ray).
    ``noise_level`` multiplies every error magnitude and the drop rates (0 = identity). Randomness comes from
    ``seeding.rng(seed, "estimator-noise", *key)``. Returns ``(joints float32, conf float32)``; dropped
    entries are NaN with conf 0. See the module docstring for the components and the measured MPJPE.
    """
    p = dict(NOISE_DEFAULTS, **(params or {}))
    j = np.asarray(joints, dtype=np.float64)
    T, K, _ = j.shape
    c = np.ones((T, K)) if conf is None else np.array(conf, dtype=np.float64, copy=True)
    key = key if isinstance(key, (tuple, list)) else (key,)
    g = make_rng(seed, "estimator-noise", *key)
    lv = float(noise_level)
    if lv <= 0:
        return j.astype(np.float32), c.astype(np.float32)
    fps = float(fps)
    cam = np.asarray(camera_pos, dtype=np.float64).reshape(3)
    # per-joint camera-ray frame: ray, and two orthonormal axes across it
    ray = j - cam
    ray /= np.maximum(np.linalg.norm(ray, axis=-1, keepdims=True), 1e-6)
    up = np.array([0.0, 0.0, 1.0])
    u = np.cross(ray, up)
    bad = np.linalg.norm(u, axis=-1) < 1e-6
    u[bad] = np.array([1.0, 0.0, 0.0])
    u /= np.linalg.norm(u, axis=-1, keepdims=True)
    v = np.cross(ray, u)
    corr = _ou(g, T, K * 3, 1.0, p["corr_s"] * fps).reshape(T, K, 3)
    err = (corr[..., :1] * p["lateral_m"] * u + corr[..., 1:2] * p["lateral_m"] * v
           + corr[..., 2:3] * p["depth_m"] * ray)
    err += g.standard_normal((T, K, 3)) * p["jitter_m"]
    drift = np.concatenate([_ou(g, T, 2, p["drift_xy_m"], p["drift_tau_s"] * fps),
                            _ou(g, T, 1, p["drift_z_m"], p["drift_tau_s"] * fps)], axis=1)
    out = j + lv * (err + drift[:, None, :])
    # confidence: lower where the (unknown to the labeller) error is large, with randomness
    mag = np.linalg.norm(lv * err, axis=-1)
    c = c * np.clip(1.0 - mag / (6 * max(p["depth_m"] * lv, 1e-6)) + 0.05 * g.standard_normal((T, K)), 0.05, 1.0)
    # dropped frames in bursts, and single occluded joints
    p_frame = min(0.5, p["drop_frame_p"] * lv)
    lo, hi = p["drop_burst"]
    mean_burst = (lo + hi) / 2
    starts = g.random(T) < p_frame / mean_burst
    drop = np.zeros(T, bool)
    for s in np.flatnonzero(starts):
        drop[s:s + int(g.integers(lo, hi + 1))] = True
    occl = g.random((T, K)) < min(0.5, p["drop_joint_p"] * lv)
    occl |= drop[:, None]
    if p["down_drop_p"] > 0 or p["tilt_sd_deg"] > 0:      # own stream: the default model's draws stay as they are
        g2 = make_rng(seed, "estimator-noise-down", *key)
        tilt = np.deg2rad(lv * p["tilt_sd_deg"] * g2.standard_normal())
        axis = g2.uniform(0.0, 2 * np.pi)
        a = np.array([np.cos(axis), np.sin(axis), 0.0])               # horizontal rotation axis
        pivot = np.array([*j[0, H36M_JOINTS.index("pelvis"), :2], 0.0])
        K_ = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
        R = np.eye(3) + np.sin(tilt) * K_ + (1 - np.cos(tilt)) * K_ @ K_     # Rodrigues
        out = (out - pivot) @ R.T + pivot
        down = j[:, H36M_JOINTS.index("pelvis"), 2] < p["down_height_m"]
        p_down = min(0.9, p["down_drop_p"] * lv)
        for s in np.flatnonzero(down & (g2.random(T) < p_down / mean_burst)):
            occl[s:s + int(g2.integers(lo, hi + 1))] = True
    out[occl] = np.nan
    c[occl] = 0.0
    return out.astype(np.float32), np.clip(c, 0, 1).astype(np.float32)


def mpjpe(pred, gt) -> float:
    """Mean per-joint position error (m) over entries finite in both."""
    d = np.linalg.norm(np.asarray(pred, np.float64) - np.asarray(gt, np.float64), axis=-1)
    return float(np.nanmean(d))


def noisy_motion_from_gt(joints_gt, fps, camera_pos, motion_cfg, traj_id: str) -> Motion:
    """SimFall ground truth -> the labeller's motion (source ``simfall-gt+noise``), seeded per trajectory."""
    j, c = add_estimator_noise(joints_gt, fps, camera_pos, motion_cfg.noise_level, motion_cfg.seed, (traj_id,),
                               params=NOISE_MODELS[getattr(motion_cfg, "noise_model", "default")])
    return validate_motion(j, c, fps, "simfall-gt+noise", name=traj_id)
