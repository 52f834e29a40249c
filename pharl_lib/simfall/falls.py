"""SimFall fall dynamics: support release, initiation, protective response, righting, neck cap (paper §4.1).

A fall releases the support at its onset, then the initiation acts (slip, trip, push, collapse, or a
push off a chair or bed); after the reaction latency the protective response acts, or the body goes
limp. From the onset the neck's torque is capped at :data:`NECK_TORQUE`. :class:`Fall` holds these
events on the control clock; :func:`pharl_lib.simfall.episode.simulate` calls it every control update.
"""
from __future__ import annotations

import numpy as np

from ..physics.humanoid import JOINT_NAMES
from .controller import JIDX, Controller, ScriptedMotion
from .scenarios import Scenario


def _fall_dir(sc: Scenario, heading: float) -> np.ndarray:
    ang = {"forward": 0.0, "left": np.pi / 2, "backward": np.pi, "right": -np.pi / 2}[sc.direction or "forward"]
    return np.array([np.cos(heading + ang), np.sin(heading + ang), 0.0])


NECK_GAIN = {"early_strong": 1.5, "knee_first": 1.5, "late_weak": 2.5}


def _response_targets(sc: Scenario, q_onset: np.ndarray):
    """(joint targets, gain multipliers) of the protective response: arms reach toward the fall, the
    neck turns the head away from it, the trunk curls, the legs flex (knee-first: deep knee flexion)."""
    q = q_onset.copy()
    g = np.full(len(JOINT_NAMES), 0.45)
    d, s = sc.direction or "forward", sc.strength
    if d == "forward":
        arm = {"l_shoulder_y": 95, "r_shoulder_y": 95, "l_shoulder_x": 15, "r_shoulder_x": 15, "l_elbow": 15,
               "r_elbow": 15, "l_wrist_y": -40, "r_wrist_y": -40}
        body = {"neck_y": -40, "abdomen_y": 10}
    elif d == "backward":
        arm = {"l_shoulder_y": -55, "r_shoulder_y": -55, "l_shoulder_x": 35, "r_shoulder_x": 35, "l_elbow": 10,
               "r_elbow": 10}
        body = {"neck_y": 50, "abdomen_y": 15, "thorax_y": 10}
    else:
        near, far = ("l", "r") if d == "left" else ("r", "l")
        sg = 1 if d == "left" else -1
        arm = {f"{near}_shoulder_x": 105, f"{near}_shoulder_y": 20, f"{near}_elbow": 10,
               f"{far}_shoulder_y": 70, f"{far}_elbow": 30}
        body = {"neck_x": 35 * sg, "abdomen_x": 15 * sg, "thorax_x": 10 * sg}
    legs = {"early_strong": (75, 65, 20), "late_weak": (40, 30, 10), "knee_first": (110, 50, -20),
            "none": (0, 0, 0)}[sc.response or "none"]
    arm_gain = {"early_strong": 1.5, "knee_first": 2.0}.get(sc.response, 1.0) * s
    for k, v in arm.items():
        q[JIDX[k]] = np.radians(v if not (k.endswith("elbow") and sc.response == "knee_first") else 5)
        g[JIDX[k]] = arm_gain
    for k, v in body.items():
        q[JIDX[k]] = np.radians(v)
        g[JIDX[k]] = max(0.45, NECK_GAIN.get(sc.response, 1.0) * s) if k.startswith("neck") else max(0.45, s)
    for side in "lr":
        for j, v in zip(("knee", "hip_y", "ankle_y"), legs):
            q[JIDX[f"{side}_{j}"]] = np.radians(v)
            g[JIDX[f"{side}_{j}"]] = 0.6 * s if sc.response != "late_weak" else 0.3
    return q, g


# ----------------------------------------------------------------------------------------- falls in time

# Righting reflex: world-referenced trunk lean (through the hips / lumbar) and head tilt (through the
# neck), as a fraction of the error added to the joint targets each control update. The trunk part acts
# during the descent only (RIGHTING_S after the response, fading out over its last 0.3 s) and never in
# falls off a seat; the head part acts for HEAD_RIGHTING_S (below).
RIGHTING = {"none": 0.0, "late_weak": 0.4, "early_strong": 1.0, "knee_first": 0.8}
HEAD_RIGHTING = {"none": 0.0, "late_weak": 0.8, "early_strong": 1.0, "knee_first": 1.0}
RIGHTING_S = 0.9
# The head part lasts HEAD_RIGHTING_S after the response (fading over its last 0.3 s): then the person
# lies, and the neck holds the head in line with the trunk (neutral targets, gain >= NECK_HOLD) instead
# of straining it against a joint limit toward a world-upright head it cannot reach.
HEAD_RIGHTING_S = 1.0
NECK_HOLD = 0.8
NECK = ("neck_x", "neck_y", "neck_z")
# Neck muscle strength: peak isometric neck flexion / extension / lateral torque of adults is about
# 15-50 N·m, far below the model's nominal actuator limit; from the fall onset the neck's torque is
# capped at NECK_TORQUE per kg·m (0.12 -> 16 N·m for 75 kg, 1.75 m; 9.6 N·m for 50 kg, 1.6 m). That
# holds the head's weight (about 3-8 N·m) while lying, not its momentum when the trunk strikes the floor.
NECK_TORQUE = 0.12
LIMP_DAMPING = 0.04        # passive hinge damping of a limp body, per kg·m
LIMP_NECK_DAMPING = 0.0    # a limp neck keeps only its passive (model) damping: the head whips
SEATED = ("from_sitting", "from_chair", "from_bed")
LEAN = {"forward": 0.35, "backward": 0.0, "left": 0.2, "right": 0.2}   # desired trunk lean forward, rad
_Q = {k: 7 + v for k, v in JIDX.items()}                                # joint -> qpos address
_clip = getattr(np, "_core", np).umath.clip                              # the ufunc np.clip(a, lo, hi) calls


class Fall:
    """Fall events on the control clock: onset (support release + initiation), then the response."""

    def __init__(self, sc: Scenario, ctl: Controller, motion: ScriptedMotion, lo, hi):
        import mujoco

        self.sc, self.ctl, self.m, self.d, self.motion = sc, ctl, ctl.m, ctl.d, motion
        self.lo, self.hi = lo, hi
        self.t_on = float(sc.onset_s)
        self.t_resp = self.t_on + sc.latency
        self.fwd = np.array([np.cos(motion.heading), np.sin(motion.heading), 0.0])
        self.fdir = _fall_dir(sc, motion.heading)
        self.started = self.responded = self.held = False
        self.push_end = self.slip_end = np.inf
        m = self.m
        self.slip_geoms = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, g) for g in ("floor", "l_foot", "r_foot")]
        self.slip_geoms = [g for g in self.slip_geoms if g >= 0]
        self.fric0 = m.geom_friction.copy()
        # per-update constants: MjData views, joint indices, the righting reflex's bodies and axes
        self._ctrl, self._xmat, self._qpos = self.d.ctrl, self.d.xmat, self.d.qpos
        self._left = np.array([-self.fwd[1], self.fwd[0], 0.0])
        self._neck = [JIDX[j] for j in NECK]
        # per reflex: the body's z axis (a view of the third column of its rotation in d.xmat), its joints
        self._reflex = [(self._xmat[ctl.body[body], 2::3], [(JIDX[j], _Q[j]) for j in joints_y],
                         [(JIDX[j], _Q[j]) for j in joints_x], len(joints_x), lean)
                        for body, joints_y, joints_x, lean in (
            ("thorax", ("l_hip_y", "r_hip_y"), ("abdomen_x", "thorax_x"), LEAN.get(sc.direction, 0.3)),
            ("head", ("neck_y",), ("neck_x",), 0.2))]

    def onset(self, t: float) -> None:
        """Release the support and start the initiation."""
        sc, ctl, M = self.sc, self.ctl, self.ctl.spec.mass
        self.started = True
        self.q_on = self.d.ctrl.copy()
        ctl.support(False)
        F = M * sc.push / sc.push_s
        if sc.activity == "walk" and sc.direction != "forward" and sc.initiation == "push":
            F *= 1.6           # the push must also stop the walking momentum
        self.push_end = t + sc.push_s
        ctl.set_gains(0.3 if sc.response == "none" else 0.45)
        ctl.set_torque_limit(NECK, NECK_TORQUE)
        fdir, init = self.fdir, sc.initiation
        if init == "push":
            ctl.push("thorax", F * fdir)
        elif init == "slip":   # the stance foot (both when standing) slides out under the body
            self.m.geom_friction[self.slip_geoms, 0] = sc.slip_mu
            self.slip_end = t + 0.6
            _, amp, phase = self.motion.walk_state(t)
            feet = ("l_foot", "r_foot") if amp == 0 else (("r_foot",) if np.cos(phase) > 0 else ("l_foot",))
            for f in feet:
                ctl.push(f, -0.8 / len(feet) * F * fdir)
            ctl.push("thorax", 0.8 * F * fdir)
        elif init == "trip":   # the swing leg (hip flexing forward) is stopped
            _, amp, phase = self.motion.walk_state(t)
            swing = "l_shank" if amp == 0 or np.cos(phase) > 0 else "r_shank"
            ctl.push(swing, -0.35 * F * self.fwd)
            ctl.push("thorax", 0.3 * F * fdir)
        elif init == "collapse":
            ctl.push("thorax", 0.3 * F * fdir)
        else:   # from sitting / chair / bed: slides off the seat
            ctl.set_gains(0.3)
            Fs = M * (sc.push + 0.8) / sc.push_s
            ctl.push("thorax", 0.6 * Fs * fdir)
            ctl.push("pelvis", Fs * fdir + np.array([0, 0, 0.3 * Fs]))
        q_resp, self.g_resp = _response_targets(sc, self.q_on)
        self.q_resp = np.clip(q_resp, self.lo, self.hi)
        self.g_post = ctl.gain.copy()
        self._q_full = (1 - 1.0) * self.q_on + 1.0 * self.q_resp    # the response's blend once u reaches 1
        # per-update constants of the response (the same sums as written out in update)
        self._t_right, self._t_head = self.t_resp + RIGHTING_S, self.t_resp + HEAD_RIGHTING_S
        self._k_trunk = None if sc.initiation in SEATED else RIGHTING.get(sc.response)
        self._k_head = HEAD_RIGHTING.get(sc.response)

    def update(self, t: float) -> None:
        """Advance pulses, friction, gain ramps and response targets (called every control update)."""
        sc, ctl = self.sc, self.ctl
        if t >= self.push_end:
            ctl.clear_pushes()
            self.push_end = np.inf
        if t >= self.slip_end:
            self.m.geom_friction[:] = self.fric0
            self.slip_end = np.inf
        if sc.initiation == "collapse" and not self.responded:
            u = min(1.0, (t - self.t_on) / max(sc.collapse_s, 1e-3))
            ctl.set_gains(self.g_post * (1 - u) + 0.04 * u)
        if t < self.t_resp:
            return
        if not self.responded:
            self.responded = True
            if sc.response == "none":
                ctl.set_gains(0.03)
                ctl.set_joint_damping(LIMP_DAMPING, LIMP_NECK_DAMPING)
            else:
                ctl.set_gains(self.g_resp * (0.6 if sc.initiation == "collapse" else 1.0))
        if sc.response != "none":
            u = min(1.0, max(0.0, (t - self.t_resp) / 0.15))        # _smoothstep, written out
            u = u * u * (3 - 2 * u)
            qt = self._q_full.copy() if u == 1.0 else (1 - u) * self.q_on + u * self.q_resp
            fade = min(1.0, max(0.0, (self._t_right - t) / 0.3))
            c_trunk = 0.0 if self._k_trunk is None else self._k_trunk * u * fade
            hfade = min(1.0, max(0.0, (self._t_head - t) / 0.3))
            self._righting(qt, c_trunk, self._k_head * u)
            if hfade < 1.0:    # lying: hold the head in line with the trunk (neutral neck)
                if not self.held:
                    self.held = True
                    g = ctl.gain.copy()
                    for j in NECK:
                        g[JIDX[j]] = max(g[JIDX[j]], NECK_HOLD)
                    ctl.set_gains(g)
                for k in self._neck:
                    qt[k] *= hfade
            _clip(qt, self.lo, self.hi, out=self._ctrl)

    def _righting(self, qt, c_trunk, c_head):
        """Add the righting reflex to targets ``qt`` in place (fractions in [0, 1] for trunk and head)."""
        q, fwd, left, arcsin = self._qpos, self.fwd, self._left, np.arcsin
        for (z, joints_y, joints_x, n_x, lean), c in zip(self._reflex, (c_trunk, c_head)):
            if c <= 0:
                continue
            # z: the body's z axis; min / max: np.clip's value for a float, NaN included
            e_f = lean - arcsin(min(max(z.dot(fwd), -1.0), 1.0))     # z.dot: the ddot that z @ fwd calls
            e_l = arcsin(min(max(z.dot(left), -1.0), 1.0))
            for k, a in joints_y:
                qt[k] = q[a] + c * e_f
            for k, a in joints_x:
                qt[k] = q[a] + c * e_l / n_x


def _smoothstep(u):
    u = min(1.0, max(0.0, u))
    return u * u * (3 - 2 * u)
