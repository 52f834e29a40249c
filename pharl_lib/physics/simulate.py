"""MuJoCo simulation of retargeted motion -> contact descriptors on the video clock (paper §3.4; docs/design.md §7).

For one trajectory, :func:`label_trajectory_contacts`:

1. cleans the motion (``motion.prepare_motion``: short gaps interpolated, long gaps and implausible bones
   reported) and retargets it (``retarget.retarget``: stature, IK, floor);
2. **tracking simulation** of the whole trajectory: PD position actuators track the retargeted hinge
   angles (linearly interpolated between frames, lightly smoothed, led by the PD lag kv/kp); the root is
   unactuated except while the reference is upright (:func:`upright_frames`), when the humanoid's soft
   mocap weld ``support`` follows the reference root pose (``root_assist`` = its solref time constant,
   default 0.04 s; ``None`` = never assisted) - standing needs balance, a fall is left to physics. On the
   built-in limp falls (backward / forward / sideways) head and trunk onsets came within 0-60 ms of the
   ground truth and impulses within about 30 %; unassisted tracking was 100-700 ms late.
   ``SimParams.weak_assist`` adds a second, weak *posture* weld (0.15 s) while the reference is not upright
   but settled (root slower than ``weak_max_speed`` = 0.5 m/s: lying, kneeling, on hands and knees), its
   target root lowered so the lowest geom is ``weak_floor`` = 10 cm below the floor (the floor, not the
   noisy estimated root height, decides the height; the weld only holds the posture an unbalanced PD body
   cannot hold). Descents and impacts stay unassisted. Off in ``SimParams()``, on by default in
   :func:`label_trajectory_contacts` (``weak_assist=None`` turns it off): on the cpu SimFall benchmark it
   removed most Trunk labels the unassisted body invented by collapsing out of protective postures
   (benchmarks/label_fidelity.py; union macro-F1 0.79 -> 0.84).
   Contacts -> records with ``source = "window"`` (times on the video clock);
3. **continuations**: from every window boundary ``t1`` (frame) the reference state (lifted out of the floor
   if it penetrates) is simulated for ``horizon_s`` with targets frozen and no assist; boundary velocity
   ``"zero"`` (the paper's choice) or ``"finite-difference"`` (``mj_differentiatePos`` on the smoothed
   reference, central differences). Records carry ``source = "continuation"`` and ``boundary_frame = t1``;
   ``meta["boundary_frames"]`` lists every simulated boundary (also those without contact);
4. optional **K perturbed runs** (``perturbations``; mass x U(0.85, 1.15), friction U(0.5, 1.0) x the
   nominal, solref time constant U(0.01, 0.03), PD gains x log-U(0.5, 2)); records then carry ``run``
   (0 = nominal) and ``labels.window_labels`` combines the runs by majority.

All simulation runs through ``mujoco.rollout`` (no per-step Python work; continuations are batched over
boundaries and threads). **Divergence** (NaN, |qvel| > 500, an automatic reset after a bad acceleration,
MuJoCo bad-state or buffer-full warnings, the root leaving the scene) is retried once at half the timestep; if it still fails the tracking run or
the boundary is listed in ``flags`` (``{"reason"}`` or ``{"boundary_frame", "reason"}``) and
``labels.window_labels`` marks the affected windows - nothing is labelled silently.
"""
from __future__ import annotations

import time
from dataclasses import asdict, dataclass, replace

import numpy as np

import pharl_lib  # noqa: F401  (MUJOCO_GL before mujoco)
import mujoco
from mujoco import rollout as mj_rollout

from .. import motion as motion_mod
from ..seeding import rng as make_rng
from . import humanoid as H
from . import retarget as RT
from .contacts import contact_descriptors

STATE_SPEC = mujoco.mjtState.mjSTATE_FULLPHYSICS
TRACK_CTRL_SPEC = (mujoco.mjtState.mjSTATE_CTRL | mujoco.mjtState.mjSTATE_EQ_ACTIVE
                   | mujoco.mjtState.mjSTATE_MOCAP_POS | mujoco.mjtState.mjSTATE_MOCAP_QUAT)
CONT_CTRL_SPEC = mujoco.mjtState.mjSTATE_CTRL
MAX_QVEL = 500.0
# tracking-run posture weld while the reference is not upright (label_trajectory_contacts defaults; measured
# on the cpu SimFall benchmark, benchmarks/label_fidelity.py): solref time constant (s) and the target z of
# the lowest geom (m, below the floor so the floor, not the noisy estimated root height, decides the height)
WEAK_ASSIST = 0.15
WEAK_FLOOR = -0.10
WEAK_MAX_SPEED = 0.5


@dataclass(frozen=True)
class SimParams:
    """Physical settings of one run (the nominal one comes from ``cfg.physics``)."""

    dt: float = 0.002
    friction: float = 1.0
    solref_timeconst: float = 0.02
    mass_scale: float = 1.0
    gain_scale: float = 1.0
    root_assist: float | None = 0.04   # solref time constant of the support weld (None: unassisted)
    lead_s: float | None = None        # target lead (s); None: kv/kp for hinges, root_assist for the weld
    weak_assist: float | None = None   # solref time constant of a second, weak weld active while not upright
    weak_floor: float | None = WEAK_FLOOR  # weak weld target: root moved so the lowest geom is at this z (None: as is)
    weak_lead: bool = True             # weak weld target leads the reference by weak_assist (lead_s None only)
    weak_max_speed: float | None = WEAK_MAX_SPEED  # weak weld only while the reference root is slower (m/s; None: always)
    weak_continuations: bool = False   # continuations from settled, not-upright boundaries keep the weak weld


def params_from_cfg(phys) -> SimParams:
    return SimParams(dt=float(phys.sim_dt), friction=float(phys.friction),
                     solref_timeconst=float(phys.solref_timeconst))


def perturbed_params(base: SimParams, k: int, seed: int, key: str = "") -> SimParams:
    """The k-th (k >= 1) perturbed setting, drawn from ``rng(seed, "perturb", key, k)``."""
    g = make_rng(seed, "perturb", key, k)
    return replace(base, mass_scale=float(g.uniform(0.85, 1.15)),
                   friction=float(base.friction * g.uniform(0.5, 1.0)),
                   solref_timeconst=float(g.uniform(0.01, 0.03)),
                   gain_scale=float(np.exp(g.uniform(np.log(0.5), np.log(2.0)))))


def build_model(stature: float, mass: float, sex: str, p: SimParams, assist: bool):
    """Compile the humanoid for one run; ``assist`` activates the support weld."""
    spec = H.build_humanoid(float(stature), float(np.clip(mass * p.mass_scale, 30.0, 200.0)), sex)
    xml = H.compose_model_xml(spec, timestep=p.dt, friction=p.friction, solref_timeconst=p.solref_timeconst)
    if p.weak_assist is not None and "</equality>" in xml:
        xml = xml.replace("</equality>", '<weld name="support_weak" body1="support" body2="pelvis" '
                          'relpose="0 0 0 1 0 0 0" active="false" solref="0.2 1"/></equality>', 1)
    m = H.load_model(xml)
    if p.gain_scale != 1.0:
        m.actuator_gainprm[:, 0] *= p.gain_scale
        m.actuator_biasprm[:, 1] *= p.gain_scale
        m.actuator_biasprm[:, 2] *= p.gain_scale
    if m.neq:
        m.eq_active0[:] = False
        m.eq_active0[0] = bool(assist and p.root_assist is not None)
        if p.root_assist is not None:
            m.eq_solref[0, 0] = max(float(p.root_assist), 2 * p.dt)
        if m.neq > 1 and p.weak_assist is not None:
            m.eq_solref[1, 0] = max(float(p.weak_assist), 2 * p.dt)
    return spec, m


# ----------------------------------------------------------------------------------------------------------
# reference
# ----------------------------------------------------------------------------------------------------------
def _smooth(x: np.ndarray, sigma_frames: float) -> np.ndarray:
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
    q = _smooth(q, sigma_frames)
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


def _hinge_targets(model, qpos: np.ndarray) -> np.ndarray:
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


def make_state(model, data, qpos, qvel, t: float = 0.0) -> np.ndarray:
    mujoco.mj_resetData(model, data)
    data.qpos[:] = qpos
    data.qvel[:] = qvel
    data.time = t
    s = np.empty(mujoco.mj_stateSize(model, STATE_SPEC))
    mujoco.mj_getState(model, data, s, STATE_SPEC)
    return s


# ----------------------------------------------------------------------------------------------------------
# rollouts and checks
# ----------------------------------------------------------------------------------------------------------
def _check(model, states: np.ndarray, t0: float) -> str:
    """'' if a rollout (nstep, nstate) is sane, else the reason."""
    nq, nv = model.nq, model.nv
    if not np.isfinite(states).all():
        return "NaN/inf in state"
    qv = states[:, 1 + nq:1 + nq + nv]
    if np.abs(qv).max() > MAX_QVEL:
        return f"exploding velocity ({np.abs(qv).max():.0f})"
    tt = states[:, 0]
    if (np.diff(tt) <= 0).any() or tt[0] < t0 - 1e-9:
        return "simulation reset (bad acceleration)"
    root = states[:, 1:4]
    if np.abs(root[:, :2]).max() > 50 or root[:, 2].min() < -1.0 or root[:, 2].max() > 10:
        return "root left the scene"
    return ""


_BAD_WARNINGS = tuple(int(w) for w in (mujoco.mjtWarning.mjWARN_BADQACC, mujoco.mjtWarning.mjWARN_BADQPOS,
                                         mujoco.mjtWarning.mjWARN_BADQVEL, mujoco.mjtWarning.mjWARN_CONTACTFULL,
                                         mujoco.mjtWarning.mjWARN_CNSTRFULL))


def _reset_warnings(datas) -> None:
    for d in datas:
        for w in d.warning:
            w.number = 0


def _warnings(datas) -> tuple[int, int]:
    """(all warnings, warnings that mean an unreliable simulation) raised since the last reset."""
    total = int(sum(int(w.number) for d in datas for w in d.warning))
    bad = int(sum(int(d.warning[i].number) for d in datas for i in _BAD_WARNINGS))
    return total, bad


def _descr(layout, sensordata: np.ndarray, dt: float, t_offset: float, source: str, bf=None) -> list[dict]:
    forces = sensordata[:, layout.normal].sum(axis=2)
    net = -sensordata[:, layout.net]
    vel = sensordata[:, layout.vel]
    return contact_descriptors(forces, layout.bodies, dt, t_offset, source, bf, velocities=vel, directions=net)


class _Run:
    """One physical setting: models, reference-derived controls, rollouts."""

    def __init__(self, rt: RT.RetargetResult, p: SimParams, nthread: int, smooth_s: float):
        self.p = p
        self.rt = rt
        _, self.m_track = build_model(rt.stature, rt.mass, rt.sex, p, assist=True)
        _, self.m_cont = build_model(rt.stature, rt.mass, rt.sex, p, assist=False)
        self.layout = H.sensor_layout(self.m_track)
        self.nthread = max(1, int(nthread))
        self.datas = [mujoco.MjData(self.m_cont) for _ in range(self.nthread)]
        self.fps = rt.fps
        self.ref = smooth_reference(self.m_track, rt.qpos, smooth_s * rt.fps)
        self.ctrl = _hinge_targets(self.m_track, self.ref)
        self.vel = _smooth(reference_velocity(self.m_track, self.ref, rt.fps), smooth_s * rt.fps)
        self.upright = upright_frames(self.ref, rt.spec.hip_height, rt.fps)
        self._weak_root_cache = None
        self.warnings = 0

    # -- tracking ------------------------------------------------------------------------------------
    def _interp(self, n: int, dt: float, lead_s: float):
        T = len(self.ref)
        f = np.clip((np.arange(n) * dt + lead_s) * self.fps, 0, T - 1)
        i0 = np.floor(f).astype(np.int64)
        i1 = np.minimum(i0 + 1, T - 1)
        return i0, i1, (f - i0)[:, None]

    def _track_controls(self, dt: float) -> np.ndarray:
        """Per step [hinge targets, mocap pos, mocap quat]; targets lead the reference by the PD lag
        (kv / kp) and the support weld's time constant, so the simulated body is not late."""
        T = len(self.ref)
        n = max(1, int(round(T / self.fps / dt)))
        i0, i1, a = self._interp(n, dt, self.p.lead_s if self.p.lead_s is not None else H.KV_RATIO)
        ctrl = (1 - a) * self.ctrl[i0] + a * self.ctrl[i1]
        # the weld assists only while the reference is upright (standing / walking balance); it lets go as
        # soon as the reference starts to fall, so falls and impacts are left to physics and PD tracking
        up = self.upright[np.rint(np.clip(np.arange(n) * dt * self.fps, 0, T - 1)).astype(np.int64)]
        weak = self.p.weak_assist is not None and self.m_track.neq > 1
        lead = (self.p.root_assist or 0.0) if self.p.lead_s is None else self.p.lead_s
        i0, i1, a = self._interp(n, dt, lead)
        root = self.ref[:, :3]
        if weak:
            # the weak weld (not-upright frames only) pulls towards a floor-consistent root: the estimated
            # root height of a lying / kneeling body is unreliable, the floor is known - so the weld never
            # holds the body above the floor, only its posture (what the PD body alone cannot hold)
            root = self._weak_root()
            if self.p.lead_s is None and self.p.weak_lead:
                # the weak weld lags by about its time constant: lead its target by that much
                j0, j1, b = self._interp(n, dt, float(self.p.weak_assist))
                i0, i1 = np.where(up, i0, j0), np.where(up, i1, j1)
                a = np.where(up[:, None], a, b)
        pos = (1 - a) * root[i0] + a * root[i1]
        q0, q1 = self.ref[i0, 3:7], self.ref[i1, 3:7]
        quat = (1 - a) * q0 + a * q1
        quat /= np.linalg.norm(quat, axis=1, keepdims=True)
        eq = [(up & (self.p.root_assist is not None)).astype(np.float64)]
        if self.m_track.neq > 1:
            eq.append((~up & self._weak_frames(n, dt) & (self.p.weak_assist is not None)).astype(np.float64))
        return np.concatenate([ctrl, np.stack(eq, axis=1), pos, quat], axis=1)

    def _weak_root(self) -> np.ndarray:
        """(T, 3) weak-weld root target per frame: the reference root, moved (not-upright frames) so that the
        lowest geom is at ``weak_floor``."""
        root = self.ref[:, :3]
        if self.p.weak_floor is None:
            return root
        if self._weak_root_cache is None:
            root = root.copy()
            low = RT.lowest_points(self.m_track, self.ref)
            root[~self.upright, 2] += self.p.weak_floor - low[~self.upright]
            self._weak_root_cache = root
        return self._weak_root_cache

    def _weak_frames(self, n: int, dt: float) -> np.ndarray:
        """(n,) bool per control step: the reference root is slow enough for the weak weld (settled
        postures: lying, kneeling, on hands and knees) - a descent or an impact is left to physics."""
        T = len(self.ref)
        if self.p.weak_max_speed is None:
            return np.ones(n, dtype=bool)
        sp = np.linalg.norm(self.vel[:, :3], axis=1)
        ok = sp < float(self.p.weak_max_speed)
        return ok[np.rint(np.clip(np.arange(n) * dt * self.fps, 0, T - 1)).astype(np.int64)]

    def track(self) -> tuple[list[dict], dict]:
        info = {}
        for attempt, dt in enumerate((self.p.dt, self.p.dt / 2)):
            m = self.m_track if attempt == 0 else build_model(self.rt.stature, self.rt.mass, self.rt.sex,
                                                              replace(self.p, dt=dt), True)[1]
            d = mujoco.MjData(m)
            q0 = lift_out_of_floor(m, d, self.ref[0])
            s0 = make_state(m, d, q0, self.vel[0])
            d.eq_active[:] = m.eq_active0
            ctrl = self._track_controls(dt)
            _reset_warnings([d])
            t = time.perf_counter()
            states, sens = mj_rollout.rollout(m, d, s0, ctrl[None], control_spec=TRACK_CTRL_SPEC)
            info = {"steps": int(len(ctrl)), "wall_s": time.perf_counter() - t, "dt": dt}
            n_warn, n_bad = _warnings([d])
            self.warnings += n_warn
            why = _check(m, states[0], 0.0) or (f"MuJoCo warnings ({n_bad})" if n_bad else "")
            if not why:
                return _descr(H.sensor_layout(m), sens[0], dt, 0.0, "window"), info
            info["failure"] = why
        return [], info

    # -- continuations -------------------------------------------------------------------------------
    def continuations(self, boundaries: list[int], horizon_s: float, velocity: str) -> tuple[list, list, dict]:
        recs, flags = [], []
        if horizon_s <= 0 or not boundaries:
            return recs, flags, {"steps": 0}
        todo = list(boundaries)
        info = {"steps": 0, "wall_s": 0.0}
        for attempt, dt in enumerate((self.p.dt, self.p.dt / 2)):
            if not todo:
                break
            m = self.m_cont if attempt == 0 else build_model(self.rt.stature, self.rt.mass, self.rt.sex,
                                                             replace(self.p, dt=dt), False)[1]
            datas = self.datas if attempt == 0 else [mujoco.MjData(m) for _ in range(self.nthread)]
            d = datas[0]
            T = len(self.ref)
            states0, ctrls = [], []
            weak = self.p.weak_continuations and self.p.weak_assist is not None and m.neq > 1
            if weak:
                settled = ~self.upright & self._weak_frames(T, 1.0 / self.fps)
                wroot = self._weak_root()
            for b in todo:
                i = int(min(max(b, 0), T - 1))
                q = lift_out_of_floor(m, d, self.ref[i])
                v = self.vel[i] if velocity == "finite-difference" else np.zeros(m.nv)
                states0.append(make_state(m, d, q, v, t=0.0))
                c = self.ctrl[i]
                if weak:
                    # a settled posture keeps the tracking run's weak weld, its target frozen like the PD targets
                    c = np.concatenate([c, [0.0, float(settled[i])], wroot[i], self.ref[i, 3:7]])
                ctrls.append(c)
            nstep = max(1, int(round(horizon_s / dt)))
            _reset_warnings(datas)
            t = time.perf_counter()
            spec = TRACK_CTRL_SPEC if weak else CONT_CTRL_SPEC
            states, sens = mj_rollout.rollout(m, datas, np.array(states0), np.array(ctrls)[:, None, :],
                                              control_spec=spec, nstep=nstep)
            info["wall_s"] += time.perf_counter() - t
            info["steps"] += nstep * len(todo)
            n_warn, n_bad = _warnings(datas)
            self.warnings += n_warn
            bad_items = set()
            if n_bad:
                # a batch warning cannot be attributed: rerun one by one to find the culprits
                for k in range(len(todo)):
                    _reset_warnings([d])
                    st_k, se_k = mj_rollout.rollout(m, d, states0[k], ctrls[k][None, None, :],
                                                    control_spec=spec, nstep=nstep)
                    states[k], sens[k] = st_k[0], se_k[0]
                    if _warnings([d])[1]:
                        bad_items.add(k)
            layout = H.sensor_layout(m)
            failed = []
            for k, b in enumerate(todo):
                why = _check(m, states[k], 0.0) or ("MuJoCo warnings" if k in bad_items else "")
                if why:
                    failed.append((b, why))
                    continue
                recs += _descr(layout, sens[k], dt, b / self.fps, "continuation", int(b))
            todo = [b for b, _ in failed]
            if attempt == 1:
                flags += [{"boundary_frame": int(b), "reason": f"continuation diverged twice: {why}"}
                          for b, why in failed]
        return recs, flags, info


# ----------------------------------------------------------------------------------------------------------
# front door
# ----------------------------------------------------------------------------------------------------------
def _as_motion(motion) -> motion_mod.Motion:
    if isinstance(motion, motion_mod.Motion):
        return motion
    if isinstance(motion, dict):
        return motion_mod.validate_motion(motion["joints"], motion.get("conf", np.ones(np.shape(motion["joints"])[:2])),
                                          motion["fps"], motion.get("source", ""), motion.get("name", "motion"))
    raise TypeError("motion must be a motion.Motion or a dict with joints/conf/fps")


def boundary_frames_of(window_bounds_frames) -> list[int]:
    """Sorted unique window-end frames from ``[(t0, t1), ...]`` (or a DataFrame with t0/t1)."""
    if hasattr(window_bounds_frames, "columns"):
        ends = window_bounds_frames["t1"].tolist()
    else:
        ends = [int(t1) for _, t1 in window_bounds_frames]
    return sorted({int(e) for e in ends})


def label_trajectory_contacts(motion, window_bounds_frames, cfg, traj_id: str | None = None,
                              boundary_velocity: str | None = None, horizon_s: float | None = None,
                              root_assist: float | None = 0.04, smooth_s: float = 0.033,
                              retargeted: RT.RetargetResult | None = None, params: SimParams | None = None,
                              weak_assist="config", weak_floor="config", weak_max_speed="config") -> dict:
    """One trajectory's contact descriptors: ``{"records": [...], "meta": {...}, "flags": [...]}``.

    ``motion``: a :class:`pharl_lib.motion.Motion` (or dict with joints/conf/fps). ``window_bounds_frames``:
    ``[(t0, t1), ...]`` on the motion's frame clock. ``cfg``: a :class:`~pharl_lib.config.Config` or its
    ``physics`` section (``sim_dt, horizon_s, boundary_velocity, friction, solref_timeconst,
    perturbations, workers, seed``). ``boundary_velocity`` / ``horizon_s`` override the config (sensitivity
    analysis); ``params`` overrides the nominal physical setting; ``retargeted`` skips cleaning and IK.
    ``weak_assist`` / ``weak_floor``: the posture weld of the tracking run while the reference is not upright
    (:class:`SimParams`; default on: 0.15 s, only while the reference root is slower than 0.5 m/s, target
    10 cm below the floor; ``weak_assist=None`` = the original unassisted run). Ignored when ``params`` is
    given. Left at ``"config"``, they come from ``physics.posture_hold`` (0 = off), ``posture_floor`` and
    ``posture_max_speed`` (defaults :data:`WEAK_ASSIST`, :data:`WEAK_FLOOR`, :data:`WEAK_MAX_SPEED`).
    """
    phys = getattr(cfg, "physics", cfg)
    if weak_assist == "config":
        weak_assist = getattr(phys, "posture_hold", WEAK_ASSIST) or None
    if weak_floor == "config":
        weak_floor = getattr(phys, "posture_floor", WEAK_FLOOR)
    if weak_max_speed == "config":
        weak_max_speed = getattr(phys, "posture_max_speed", WEAK_MAX_SPEED)
    c0 = time.process_time()
    mot = _as_motion(motion)
    name = traj_id or mot.name or "motion"
    vel_mode = boundary_velocity or phys.boundary_velocity
    if vel_mode not in ("zero", "finite-difference"):
        raise ValueError(f"boundary_velocity must be 'zero' or 'finite-difference', got {vel_mode!r}")
    horizon = float(phys.horizon_s if horizon_s is None else horizon_s)
    boundaries = boundary_frames_of(window_bounds_frames)
    flags: list[dict] = []
    input_report: list[dict] = []
    if retargeted is None:
        cleaned, input_report = motion_mod.prepare_motion(replace_name(mot, name))
        try:
            retargeted = RT.retarget(cleaned.joints, cleaned.conf, cleaned.fps, name=name)
        except ValueError as e:
            return {"records": [], "flags": [{"reason": f"retargeting failed: {e}"}],
                    "meta": {"traj_id": name, "boundary_frames": boundaries, "input_report": input_report}}
        input_report += retargeted.report
    fit = float(np.nanmean(retargeted.fit_error)) if np.isfinite(retargeted.fit_error).any() else float("nan")
    if not fit < 0.15:
        flags.append({"reason": f"retargeting error too large (mean {fit:.3f} m)"})
    base = params or replace(params_from_cfg(phys), root_assist=root_assist, weak_assist=weak_assist,
                             weak_floor=weak_floor, weak_max_speed=weak_max_speed)
    K = int(phys.perturbations)
    settings = [base] + [perturbed_params(base, k, phys.seed, name) for k in range(1, K + 1)]
    records: list[dict] = []
    runs_meta = []
    warnings = 0
    steps = 0
    wall = 0.0
    for k, p in enumerate(settings):
        run = _Run(retargeted, p, phys.workers, smooth_s)
        win, tinfo = run.track()
        cont, cflags, cinfo = run.continuations(boundaries, horizon, vel_mode)
        warnings += run.warnings
        steps += tinfo.get("steps", 0) + cinfo.get("steps", 0)
        wall += tinfo.get("wall_s", 0.0) + cinfo.get("wall_s", 0.0)
        if "failure" in tinfo:
            flags.append({"reason": f"tracking simulation diverged twice: {tinfo['failure']}", "run": k})
        for f in cflags:
            f["run"] = k
        flags += cflags
        for r in win + cont:
            if K:
                r["run"] = k
            records.append(r)
        runs_meta.append(dict(asdict(p), run=k))
    if K:
        # a divergence in a perturbed run only removes that run's vote; flag only nominal failures
        flags = [f for f in flags if f.get("run", 0) == 0]
    for f in flags:
        f.pop("run", None)
    meta = {
        "traj_id": name, "source": mot.source, "fps": mot.fps, "n_frames": mot.n_frames,
        "humanoid": {"model": "de Leva 16-body", "stature": retargeted.stature, "mass": retargeted.mass,
                     "sex": retargeted.sex},
        "timestep": base.dt, "friction": base.friction, "solref_timeconst": base.solref_timeconst,
        "root_assist": base.root_assist, "weak_assist": base.weak_assist, "weak_floor": base.weak_floor,
        "weak_max_speed": base.weak_max_speed,
        "boundary_velocity": vel_mode, "horizon_s": horizon,
        "boundary_frames": boundaries, "perturbations": K, "runs": runs_meta, "seed": int(phys.seed),
        "solver_warnings": warnings, "fit_error_mean_m": fit, "floor_shift_m": retargeted.floor_shift,
        "input_report": input_report, "sim_steps": steps, "sim_wall_s": wall,
        "cpu_s": time.process_time() - c0,
    }
    return {"records": records, "meta": meta, "flags": flags}


def replace_name(m: motion_mod.Motion, name: str) -> motion_mod.Motion:
    return motion_mod.Motion(m.joints, m.conf, m.fps, m.source, name)


# ----------------------------------------------------------------------------------------------------------
# test motion: a humanoid that stands, is pushed and falls (ground-truth joints + ground-truth contacts)
# ----------------------------------------------------------------------------------------------------------
def synthetic_fall(stature: float = 1.75, mass: float = 72.5, fps: float = 30.0, duration_s: float = 3.0,
                   release_s: float = 1.0, direction: str = "backward", seed: int = 0, dt: float = 0.002,
                   limp_gain: float = 0.05, fall: bool = True) -> dict:
    """Simulate a standing humanoid that (``fall=True``) is released at ``release_s`` with a push and
    falls nearly limp (gains x ``limp_gain``). Returns ``{"joints" (T, 17, 3) site positions at ``fps``,
    "records" (ground-truth contact descriptors, source "window"), "fps", "camera_pos"}``.
    Used by tests and the benchmark when SimFall data is absent."""
    g = make_rng(seed, "synthetic-fall", direction)
    spec = H.build_humanoid(stature, mass)
    m = H.load_model(H.compose_model_xml(spec, timestep=dt))
    d = mujoco.MjData(m)
    mujoco.mj_resetData(m, d)
    d.eq_active[:] = 1
    from .contacts import ContactRecorder

    rec = ContactRecorder(m)
    sid = RT.site_ids(m)
    thorax = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "thorax")
    push = {"backward": (-1, 0), "forward": (1, 0), "left": (0, 1), "right": (0, -1)}[direction]
    push = np.array([*push, 0.0]) * g.uniform(180, 260)
    n = int(round(duration_s / dt))
    frame_every = 1.0 / fps
    joints = []
    next_frame = 0.0
    gains = m.actuator_gainprm[:, 0].copy(), m.actuator_biasprm[:, 1].copy(), m.actuator_biasprm[:, 2].copy()
    d.ctrl[:] = 0.0
    for k in range(n):
        t = k * dt
        if t >= next_frame - 1e-9:
            mujoco.mj_kinematics(m, d)
            joints.append(d.site_xpos[sid].copy())
            next_frame += frame_every
        if fall and abs(t - release_s) < dt / 2:
            d.eq_active[:] = 0
            m.actuator_gainprm[:, 0] = gains[0] * limp_gain
            m.actuator_biasprm[:, 1] = gains[1] * limp_gain
            m.actuator_biasprm[:, 2] = gains[2] * limp_gain
        d.xfrc_applied[thorax, :3] = push if (fall and release_s <= t < release_s + 0.15) else 0.0
        mujoco.mj_step(m, d)
        rec.record(d)
    return {"joints": np.array(joints[:int(round(duration_s * fps))], dtype=np.float32),
            "records": rec.descriptors("window", 0.0), "fps": fps, "camera_pos": np.array([4.0, -3.0, 1.5])}
