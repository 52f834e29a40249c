"""Scripted PD control of the de Leva humanoid for SimFall (used by :mod:`.episode`, :mod:`.falls`
and :mod:`.scripts`).

A :class:`ScriptedMotion` is a list of keyframes (time, pelvis pose in the person's frame, joint targets in
degrees) interpolated with smoothstep, plus an optional walking overlay (pelvis advances, gait joint
offsets). :class:`Controller` turns a motion into PD position targets (``data.ctrl``) and the pose of
the mocap ``support`` body that the pelvis is softly welded to, and changes actuator gains and joint
damping at events (limp, protective response). Nothing here decides contacts: they come from physics.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..physics.humanoid import ANKLE_HEIGHT, JOINT_NAMES

JIDX = {j: i for i, j in enumerate(JOINT_NAMES)}
STAND = {"l_shoulder_x": 6, "r_shoulder_x": 6, "l_elbow": 12, "r_elbow": 12}


def yaw_pitch_roll_quat(yaw: float, pitch: float, roll: float) -> np.ndarray:
    """Quaternion (w, x, y, z) of R = Rz(yaw) Ry(pitch) Rx(roll)."""
    cy, sy = np.cos(yaw / 2), np.sin(yaw / 2)
    cp, sp = np.cos(pitch / 2), np.sin(pitch / 2)
    cr, sr = np.cos(roll / 2), np.sin(roll / 2)
    return np.array([cy * cp * cr + sy * sp * sr, cy * cp * sr - sy * sp * cr,
                     cy * sp * cr + sy * cp * sr, sy * cp * cr - cy * sp * sr])


_clip = getattr(np, "_core", np).umath.clip        # the ufunc np.clip(a, lo, hi) calls


def _smooth(u):
    u = _clip(u, 0.0, 1.0)
    return u * u * (3 - 2 * u)


@dataclass
class Key:
    """A keyframe: pelvis (forward, left, height) in the person frame (m), (roll, pitch, yaw) (deg), joints (deg)."""

    t: float
    pelvis: tuple
    rpy: tuple = (0.0, 0.0, 0.0)
    joints: dict = field(default_factory=lambda: dict(STAND))


def joint_vector(joints: dict) -> np.ndarray:
    """Joint-target dict (deg) -> actuator target vector (rad)."""
    q = np.zeros(len(JOINT_NAMES))
    for k, v in joints.items():
        q[JIDX[k]] = np.radians(v)
    return q


def leg_pose(spec, ankle_deg: float, knee_deg: float, pitch_deg: float = 0.0) -> tuple[float, float, dict]:
    """Planar leg kinematics with flat feet at x = 0: (hip forward offset, hip height, joint targets)."""
    a, k = np.radians(ankle_deg), np.radians(knee_deg)
    Ls, Lt = spec.segment_lengths["shank"], spec.segment_lengths["thigh"]
    z = ANKLE_HEIGHT * spec.stature + Ls * np.cos(a) + Lt * np.cos(k - a)
    x = Ls * np.sin(a) - Lt * np.sin(k - a)
    hip = knee_deg - ankle_deg + pitch_deg
    j = {}
    for s in "lr":
        j.update({f"{s}_hip_y": hip, f"{s}_knee": knee_deg, f"{s}_ankle_y": ankle_deg})
    return float(x), float(z), j


class ScriptedMotion:
    """Keyframed pelvis path and joint targets, with an optional walking overlay."""

    def __init__(self, keys: list[Key], origin=(0.0, 0.0), heading: float = 0.0, walk=None, stature: float = 1.75):
        self.keys = sorted(keys, key=lambda k: k.t)
        self.t = np.array([k.t for k in self.keys])
        self.P = np.array([k.pelvis for k in self.keys], dtype=float)
        self.R = np.radians(np.array([k.rpy for k in self.keys], dtype=float))
        self.Q = np.stack([joint_vector(k.joints) for k in self.keys])
        self.origin = np.asarray(origin, dtype=float)
        self.heading = float(heading)
        self.walk = walk            # (t_start, t_end, speed, cycle_s, hip_amp_deg) or None
        self.H = stature
        c, s = np.cos(heading), np.sin(heading)
        self.rot = np.array([[c, -s], [s, c]])
        if walk is not None:   # distance table of the smooth speed profile
            t0, t1, v = walk[0], walk[1], walk[2]
            self._wt = np.linspace(t0, t1, 200)
            sp = v * _smooth((self._wt - t0) / 0.5) * _smooth((t1 - self._wt) / 0.5)
            self._wd = np.concatenate([[0.0], np.cumsum((sp[1:] + sp[:-1]) / 2 * np.diff(self._wt))])

    def _interp(self, t):
        i = int(np.searchsorted(self.t, t, side="right"))
        if i <= 0:
            return self.P[0], self.R[0], self.Q[0]
        if i >= len(self.t):
            return self.P[-1], self.R[-1], self.Q[-1]
        u = _smooth((t - self.t[i - 1]) / max(self.t[i] - self.t[i - 1], 1e-6))
        return ((1 - u) * self.P[i - 1] + u * self.P[i], (1 - u) * self.R[i - 1] + u * self.R[i],
                (1 - u) * self.Q[i - 1] + u * self.Q[i])

    def walk_state(self, t):
        """(distance walked, amplitude in [0, 1], gait phase) at time t."""
        if self.walk is None:
            return 0.0, 0.0, 0.0
        t0, t1 = self.walk[0], self.walk[1]
        amp = float(_smooth((t - t0) / 0.5) * _smooth((t1 - t) / 0.5))
        return float(np.interp(t, self._wt, self._wd)), amp, 2 * np.pi * max(t - t0, 0.0) / self.walk[3]

    def at_many(self, ts):
        """:meth:`at` at each of the times ``ts``: (positions (n, 3), quaternions (n, 4), targets (n, nu)).

        Every element goes through the floating-point operations of :meth:`at` in its order (the same
        ufuncs, the gait's squares by ``float.__pow__``, the heading's 2x2 product by the same
        matrix-vector BLAS call), so each row equals ``at(ts[k])`` bit for bit."""
        ts = np.asarray(ts, dtype=float)
        n = len(self.t)
        i = np.searchsorted(self.t, ts, side="right")
        K = np.concatenate([self.P, self.R, self.Q], axis=1)
        out = K[np.where(i <= 0, 0, n - 1)]
        mid = (i > 0) & (i < n)
        if mid.any():
            a, b = i[mid] - 1, i[mid]
            u = _smooth((ts[mid] - self.t[a]) / np.maximum(self.t[b] - self.t[a], 1e-6))[:, None]
            out[mid] = (1 - u) * K[a] + u * K[b]
        P, R, Q = out[:, :3], out[:, 3:6], out[:, 6:]
        if self.walk is None:
            fx, z = P[:, 0] + 0.0, P[:, 2].copy()
        else:
            t0, t1, _, cyc, amp_deg = self.walk
            amp = _smooth((ts - t0) / 0.5) * _smooth((t1 - ts) / 0.5)
            fx, z = P[:, 0] + np.interp(ts, self._wt, self._wd), P[:, 2].copy()
            ph = 2 * np.pi * np.maximum(ts - t0, 0.0) / cyc
            on = amp > 0
            amp, ph = amp[on], ph[on]
            A = np.radians(amp_deg) * amp
            for s, off in (("l", 0.0), ("r", np.pi)):
                p = ph + off
                sq = np.array([c ** 2 for c in np.maximum(0.0, np.cos(p - 0.4)).tolist()])
                Q[on, JIDX[f"{s}_hip_y"]] += A * np.sin(p)
                Q[on, JIDX[f"{s}_knee"]] += amp * np.radians(55) * sq
                Q[on, JIDX[f"{s}_ankle_y"]] += amp * np.radians(8) * np.sin(p + 0.5)
                Q[on, JIDX[f"{s}_shoulder_y"]] += -0.7 * A * np.sin(p)
            z[on] = z[on] - amp * 0.012 * self.H * (1 - np.cos(2 * ph)) / 2
        xy = self.origin + (self.rot @ np.stack([fx, P[:, 1]], axis=1)[:, :, None])[:, :, 0]
        quat = yaw_pitch_roll_quat(self.heading + R[:, 2], R[:, 1], R[:, 0]).T
        return np.stack([xy[:, 0], xy[:, 1], z], axis=1), np.ascontiguousarray(quat), np.ascontiguousarray(Q)

    def at(self, t: float):
        """(pelvis world position (3,), pelvis quaternion (4,), joint targets (nu,)) at time t."""
        P, R, Q = self._interp(t)
        Q = Q.copy()
        d, amp, ph = self.walk_state(t)
        fx, fy, z = P[0] + d, P[1], P[2]
        if amp > 0:
            A = np.radians(self.walk[4]) * amp
            for s, off in (("l", 0.0), ("r", np.pi)):
                p = ph + off
                Q[JIDX[f"{s}_hip_y"]] += A * np.sin(p)
                Q[JIDX[f"{s}_knee"]] += amp * np.radians(55) * max(0.0, np.cos(p - 0.4)) ** 2
                Q[JIDX[f"{s}_ankle_y"]] += amp * np.radians(8) * np.sin(p + 0.5)
                Q[JIDX[f"{s}_shoulder_y"]] += -0.7 * A * np.sin(p)
            z = z - amp * 0.012 * self.H * (1 - np.cos(2 * ph)) / 2
        xy = self.origin + self.rot @ np.array([fx, fy])
        quat = yaw_pitch_roll_quat(self.heading + R[2], R[1], R[0])
        return np.array([xy[0], xy[1], z]), quat, Q


class Controller:
    """PD targets, gains and the support weld for one simulation."""

    def __init__(self, model, data, spec):
        import mujoco

        self.m, self.d, self.spec = model, data, spec
        jn = [mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, int(model.actuator_trnid[i, 0]))
              for i in range(model.nu)]
        if tuple(jn) != JOINT_NAMES or list(model.jnt_qposadr[1:]) != list(range(7, 7 + model.nu)):
            raise ValueError("actuators / joints are not in JOINT_NAMES tree order")
        self.kp0 = model.actuator_gainprm[:, 0].copy()
        self.kv0 = -model.actuator_biasprm[:, 2].copy()
        self.damp0 = model.dof_damping.copy()
        self.fr0 = np.abs(model.actuator_forcerange[:, 1]).copy()
        self.gain = np.ones(model.nu)
        self.eq = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_EQUALITY, "support")
        self.mocap = int(model.body_mocapid[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "support")])
        self.body = {n: mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, n) for n in
                     ("pelvis", "thorax", "l_shank", "r_shank", "l_foot", "r_foot", "head")}
        self.fwd = np.array([1.0, 0.0, 0.0])
        self._kp, self._kp_bias, self._kv_bias = (model.actuator_gainprm[:, 0], model.actuator_biasprm[:, 1],
                                                  model.actuator_biasprm[:, 2])

    def set_gains(self, mult) -> None:
        """Actuator stiffness = mult x nominal (scalar or (nu,)); damping follows kv = KV_RATIO kp, floored."""
        self.gain = np.empty(self.m.nu)
        self.gain[:] = mult
        np.multiply(self.kp0, self.gain, out=self._kp)
        np.negative(self._kp, out=self._kp_bias)
        np.negative(self.kv0 * np.maximum(self.gain, 0.05), out=self._kv_bias)

    def set_joint_damping(self, per_kgm: float, neck_per_kgm: float | None = None) -> None:
        """Passive hinge damping (N·m·s/rad) = per_kgm x mass x stature (limp bodies); the neck's hinges get
        ``neck_per_kgm`` instead when given (a limp neck is floppy: little tissue damping for the head)."""
        self.m.dof_damping[6:] = np.maximum(self.damp0[6:], per_kgm * self.spec.mass * self.spec.stature)
        if neck_per_kgm is not None:
            for j in ("neck_x", "neck_y", "neck_z"):
                k = 6 + JIDX[j]
                self.m.dof_damping[k] = max(self.damp0[k], neck_per_kgm * self.spec.mass * self.spec.stature)

    def set_torque_limit(self, joints, per_kgm: float) -> None:
        """Cap the actuator torque of ``joints`` at per_kgm x mass x stature (N·m), never above nominal."""
        fr = per_kgm * self.spec.mass * self.spec.stature
        for j in joints:
            i = JIDX[j]
            hi = min(float(self.fr0[i]), fr)
            self.m.actuator_forcerange[i] = (-hi, hi)

    def support(self, on: bool, pos=None, quat=None) -> None:
        if pos is not None:
            self.d.mocap_pos[self.mocap] = pos
            self.d.mocap_quat[self.mocap] = quat
        self.d.eq_active[self.eq] = 1 if on else 0

    def push(self, body: str, force) -> None:
        self.d.xfrc_applied[self.body[body], :3] = force

    def clear_pushes(self) -> None:
        self.d.xfrc_applied[:] = 0.0

