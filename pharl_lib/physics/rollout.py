"""The labeller's rollout core: physical settings, models, batched ``mujoco.rollout`` runs and their checks.

:class:`SimParams` is one physical setting (the nominal one from ``cfg.physics``, or a perturbed one);
:func:`build_model` compiles the humanoid for it; ``SettingRun`` holds one setting's models and
reference-derived controls and runs the tracking simulation and the window-boundary continuations,
retrying a diverged rollout once at half the timestep. :mod:`pharl_lib.physics.labeller` drives it.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, replace

import numpy as np

import pharl_lib  # noqa: F401  (MUJOCO_GL before mujoco)
import mujoco
from mujoco import rollout as mj_rollout

from ..seeding import rng as make_rng
from . import humanoid as H
from . import retarget as RT
from .contacts import contact_descriptors
from .reference_motion import hinge_targets, lift_out_of_floor, reference_velocity, smooth, smooth_reference, upright_frames

STATE_SPEC = mujoco.mjtState.mjSTATE_FULLPHYSICS
TRACK_CTRL_SPEC = (mujoco.mjtState.mjSTATE_CTRL | mujoco.mjtState.mjSTATE_EQ_ACTIVE
                   | mujoco.mjtState.mjSTATE_MOCAP_POS | mujoco.mjtState.mjSTATE_MOCAP_QUAT)
CONT_CTRL_SPEC = mujoco.mjtState.mjSTATE_CTRL
MAX_QVEL = 500.0
# tracking-run posture weld while the reference is not upright (label_trajectory_contacts defaults; measured
# on the cpu SimFall benchmark, pharl_lib/studies/label_fidelity.py): solref time constant (s) and the target z of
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
                     solref_timeconst=float(phys.solref_timeconst),
                     gain_scale=float(getattr(phys, "pd_gain_scale", 1.0)))


def perturbed_params(base: SimParams, k: int, seed: int, key: str = "") -> SimParams:
    """The k-th (k >= 1) perturbed setting, drawn from ``rng(seed, "perturb", key, k)`` (its PD gains scale the
    nominal setting's)."""
    g = make_rng(seed, "perturb", key, k)
    return replace(base, mass_scale=float(g.uniform(0.85, 1.15)),
                   friction=float(base.friction * g.uniform(0.5, 1.0)),
                   solref_timeconst=float(g.uniform(0.01, 0.03)),
                   gain_scale=float(base.gain_scale * np.exp(g.uniform(np.log(0.5), np.log(2.0)))))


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


def make_state(model, data, qpos, qvel, t: float = 0.0) -> np.ndarray:
    mujoco.mj_resetData(model, data)
    data.qpos[:] = qpos
    data.qvel[:] = qvel
    data.time = t
    s = np.empty(mujoco.mj_stateSize(model, STATE_SPEC))
    mujoco.mj_getState(model, data, s, STATE_SPEC)
    return s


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
        d.warning.number[:] = 0                   # a view of every warning's count (no per-stat objects)


def _warnings(datas) -> tuple[int, int]:
    """(all warnings, warnings that mean an unreliable simulation) raised since the last reset."""
    counts = [d.warning.number for d in datas]
    total = int(sum(int(c.sum()) for c in counts))
    bad = int(sum(int(c[list(_BAD_WARNINGS)].sum()) for c in counts))
    return total, bad


def _descr(layout, sensordata: np.ndarray, dt: float, t_offset: float, source: str, bf=None) -> list[dict]:
    forces = sensordata[:, layout.normal].sum(axis=2)
    net = -sensordata[:, layout.net]
    vel = sensordata[:, layout.vel]
    return contact_descriptors(forces, layout.bodies, dt, t_offset, source, bf, velocities=vel, directions=net)


class SettingRun:
    """One physical setting: models, reference-derived controls, rollouts.

    :meth:`track` runs the tracking simulation and :meth:`continuations` the window-boundary ones;
    :meth:`track_controls` is the tracking run's per-step control table (the studies and benchmarks replay it
    step by step against bare ``mj_step`` loops)."""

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
        self.ctrl = hinge_targets(self.m_track, self.ref)
        self.vel = smooth(reference_velocity(self.m_track, self.ref, rt.fps), smooth_s * rt.fps)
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

    def track_controls(self, dt: float) -> np.ndarray:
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
            ctrl = self.track_controls(dt)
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
