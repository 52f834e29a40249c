"""Reference motion for the labeller's simulation: the retargeted motion prepared as a clean rollout target.

Smoothing (root position, hinge angles, sign-aligned root quaternion), finite-difference velocities,
the frames where the root may be assisted (:func:`upright_frames`), PD hinge targets, and moving a pose
onto or out of the floor. Used by :mod:`pharl_lib.physics.rollout`.
"""
from __future__ import annotations

import numpy as np

import pharl_lib  # noqa: F401  (MUJOCO_GL before mujoco)
import mujoco

from . import retarget as RT


def smooth(x: np.ndarray, sigma_frames: float) -> np.ndarray:
    if sigma_frames <= 0 or len(x) < 3:
        return x
    from scipy.ndimage import gaussian_filter1d

    return gaussian_filter1d(x, sigma_frames, axis=0, mode="nearest")


def smooth_reference(model, qpos: np.ndarray, sigma_frames: float) -> np.ndarray:
    """Gaussian smoothing of root position, hinge angles and (sign-aligned) root quaternion."""
    q = qpos.copy()
    quat = q[:, 3:7].copy()
    for t in range(1, len(quat)):
        if quat[t] @ quat[t - 1] < 0:
            quat[t] *= -1
    q[:, 3:7] = quat
    q = smooth(q, sigma_frames)
    q[:, 3:7] /= np.linalg.norm(q[:, 3:7], axis=1, keepdims=True)
    return q


def reference_velocity(model, qpos: np.ndarray, fps: float) -> np.ndarray:
    """(T, nv) central finite differences of qpos via ``mj_differentiatePos`` (one-sided at the ends)."""
    T = len(qpos)
    v = np.zeros((T, model.nv))
    if T < 2:
        return v
    fwd = np.zeros((T - 1, model.nv))
    for t in range(T - 1):
        mujoco.mj_differentiatePos(model, fwd[t], 1.0 / fps, qpos[t], qpos[t + 1])
    v[0], v[-1] = fwd[0], fwd[-1]
    v[1:-1] = 0.5 * (fwd[:-1] + fwd[1:])
    return v


def upright_frames(qpos: np.ndarray, hip_height: float, fps: float, max_sink: float = 0.4) -> np.ndarray:
    """(T,) bool: the frames where the root may be assisted - the reference pelvis is not sinking faster than
    ``max_sink`` m/s and is either high (> 0.8 x standing hip height, trunk tilt < 60 deg: standing, bending)
    or upright at seat height (> 0.45 x hip height, tilt < 30 deg: sitting, kneeling). Falling, lying and
    sitting on the floor are left unassisted."""
    z = qpos[:, 2]
    x, y = qpos[:, 4], qpos[:, 5]
    up_z = 1 - 2 * (x * x + y * y)   # z component of the pelvis z axis (unit quaternion)
    tilt = np.degrees(np.arccos(np.clip(up_z, -1, 1)))
    vz = np.gradient(z) * fps if len(z) > 1 else np.zeros_like(z)
    high = (z > 0.8 * hip_height) & (tilt < 60.0)
    seated = (z > 0.45 * hip_height) & (tilt < 30.0)
    return (vz > -max_sink) & (high | seated)


def hinge_targets(model, qpos: np.ndarray) -> np.ndarray:
    adr = model.jnt_qposadr[model.actuator_trnid[:, 0]]
    lo, hi = model.actuator_ctrlrange[:, 0], model.actuator_ctrlrange[:, 1]
    return np.clip(qpos[:, adr], lo, hi)


def lift_out_of_floor(model, data, qpos: np.ndarray, clearance: float = 0.0) -> np.ndarray:
    """Raise the root so no humanoid geom is below z = ``clearance``."""
    q = qpos.copy()
    data.qpos[:] = q
    mujoco.mj_kinematics(model, data)
    low = RT.geom_bottoms(model, data, RT.body_geoms(model)).min()
    if low < clearance:
        q[2] += clearance - low
    return q


def place_on_floor(model, data, qpos: np.ndarray, clearance: float = 0.0) -> np.ndarray:
    """Move the root vertically so the lowest humanoid geom is exactly at z = ``clearance``."""
    q = qpos.copy()
    data.qpos[:] = q
    mujoco.mj_kinematics(model, data)
    q[2] += clearance - RT.geom_bottoms(model, data, RT.body_geoms(model)).min()
    return q
