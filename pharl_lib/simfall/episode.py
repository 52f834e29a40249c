"""SimFall simulation: one scenario in one scene, sampled at the video frame rate (paper §4.1).

How motion is driven. Daily activities and the motion before a fall are scripted: PD position
actuators on every hinge track keyframed joint-angle targets (sitting, bending, kneeling, a walking
gait, ...), and an assisting support, a soft weld of the pelvis to a mocap body, makes the pelvis
follow a scripted path (walking forward, lowering onto a chair, a bed or the floor). Daily activities
keep the support for their whole length, so they cannot fall, and reach the floor, bed or chair
slowly. A fall releases the support at its onset, then the initiation acts: a slip (foot and floor
friction lowered, feet driven out), a trip (the swing shank is stopped while the body keeps its
walking momentum), a push (``xfrc_applied`` pulse on the thorax, 100-200 ms), a collapse (gains
ramped to near zero) or a push off a chair or bed. After the reaction latency (0.1-0.3 s) the
protective response acts: arms reach toward the fall with strength-scaled gains, knees and hips flex
(deeply for knee-first landings), a righting reflex steers the hip and neck targets toward a
world-upright trunk and head during the descent, after which the neck holds the head in line with the
trunk, or the body goes limp (gains near zero, extra joint damping except at the floppy neck). From the
onset the neck's torque is capped at a realistic muscle strength (``NECK_TORQUE``): it carries the
head's weight but not its momentum when the trunk lands, so a head that reaches the floor strikes it.
Controls are updated every 5 steps (10 ms). Which body parts strike and how hard is never scripted:
it is measured by the humanoid's contact sensors (:class:`~pharl_lib.physics.contacts.ContactRecorder`).
The response mix (``RESPONSE_P``) and the neck constants are calibrated with
``python -m pharl_lib.studies.simfall_outcomes --generator``: about 20-35 % of falls have a head contact, mostly
striking at 1-5 m/s.

Scene contract (``scene.Scene``): ``fps, width, height, asset_xml, worldbody_xml`` (static floor
"floor" and furniture as direct children of ``<worldbody>``), ``furniture`` (name -> {"type", "pos":
[x, y, z_top], "size": [hx, hy, z_top / 2], "yaw"}; local +x is the front, where a seated person faces
and a bed's free long side is), ``area`` (x, y, heading) where the person starts.
"""
from __future__ import annotations

import math
import time as _time
from dataclasses import dataclass, field

import numpy as np

from ..errors import PharlError
from ..outcomes import LABEL_GROUPS
from ..physics.contacts import ContactRecorder, contact_descriptors
from ..physics.humanoid import DEFAULT_FLOOR, build_humanoid, compose_model_xml, h36m_site_ids, sensor_layout
from .controller import Controller
from .falls import Fall
from .scenarios import Scenario
from .scripts import build_motion

MAX_SPEED = 30.0   # m/s; faster bodies mean the simulation blew up


class SimulationUnstable(PharlError, RuntimeError):
    """The simulation produced a MuJoCo warning, NaN or exploding velocities; retry with a new seed."""


@dataclass
class SimResult:
    """Simulated trajectory sampled at the video frame rate."""

    model_xml: str
    qpos: np.ndarray                # (T_frames, nq)
    joints: np.ndarray              # float32 (T_frames, 17, 3), H36M sites
    contacts: list                  # docs/design.md §7 records, source "window"
    fall_interval: tuple | None     # (start_frame, end_frame) or None
    n_steps: int
    sim_seconds: float              # simulated time, s
    fps: float = 30.0
    wall_seconds: float = 0.0
    warnings: list = field(default_factory=list)
    meta: dict = field(default_factory=dict)


def _check(d, rec: ContactRecorder) -> str | None:
    """Why the simulation is unstable (MuJoCo warning, NaN, exploding speed), or None."""
    if d.warning.number.any():                        # one array read, not a Python loop over the stats
        names = [i for i, n in enumerate(d.warning.number) if n]
        return f"MuJoCo warning(s) {names} (mjtWarning ids) near t={d.time:.3f}s"
    if not (np.isfinite(d.qpos).all() and np.isfinite(d.qvel).all()):
        return f"NaN state at t={d.time:.3f}s"
    v = rec.last_speed()
    if not np.isfinite(v) or v > MAX_SPEED:
        return f"body speed above {MAX_SPEED} m/s at t={d.time:.3f}s"
    return None


try:                                                    # np.count_nonzero without its Python wrapper
    from numpy._core.multiarray import count_nonzero as _count_nonzero
except ImportError:                                     # numpy < 2
    from numpy.core.multiarray import count_nonzero as _count_nonzero


def _surely_stable(warn, qpos, qvel, vel) -> bool:
    """A cheap test that is True only where :func:`_check` finds nothing (False: ask :func:`_check`): no
    warning count, qpos and qvel with a finite sum of squares (so every element is finite), and the squared
    speeds of the last recorded step (``vel``, every body's 3 components) summing below 0.8 MAX_SPEED²
    (every body slower than 0.9 MAX_SPEED)."""
    return (not _count_nonzero(warn) and math.isfinite(qpos.dot(qpos) + qvel.dot(qvel))
            and vel.dot(vel) < 0.8 * MAX_SPEED * MAX_SPEED)


def _fall_interval(sc, contacts, fps, T_frames):
    """Frames from the onset (support release) to the end of the impact (last first-strike + 100 ms)."""
    t_on = float(sc.onset_s)
    late = [r for r in contacts if t_on <= r["t_start"] <= t_on + 3.0]
    first = {}
    for r in late:
        if r["group"] in LABEL_GROUPS:
            first.setdefault(r["group"], r["t_start"])
    if not first:
        limbs = [r["t_start"] for r in late if not r["body"].endswith("foot")]
        if limbs:
            first["limb"] = min(limbs)
    t_end = max(first.values()) + 0.1 if first else t_on + 1.0
    s = min(int(np.floor(t_on * fps)), T_frames - 1)
    e = min(max(int(np.ceil(t_end * fps)), s + 1), T_frames - 1)
    return (s, e)


CONTROL_EVERY = 5   # steps between control updates (10 ms at dt 2 ms)


def _column_index(idx: np.ndarray):
    """An index of ``rows[:, idx]``: a slice (a strided view) where ``idx`` is an arithmetic progression."""
    idx = np.asarray(idx).ravel()
    if idx.size > 1:
        step = int(idx[1] - idx[0])
        if step > 0 and np.array_equal(np.diff(idx), np.full(idx.size - 1, step)):
            return slice(int(idx[0]), int(idx[-1]) + 1, step)
    return idx


class _Cells:
    """``cells[i, j]``: the layout columns ``cols[j]`` of recorded step ``i`` (negated with ``negate``), the
    element that :attr:`ContactRecorder.velocities` / :attr:`~ContactRecorder.net_forces` hold, read only
    where :func:`~pharl_lib.physics.contacts.contact_descriptors` reads it (a run's first steps)."""

    def __init__(self, rows: np.ndarray, cols: np.ndarray, negate: bool = False):
        self.rows, self.cols, self.negate = rows, cols, negate

    def __getitem__(self, ij):
        i, j = ij
        v = self.rows[i, self.cols[j]]
        return -v if self.negate else v


_ROWS: list = []     # spare step buffers (no fresh pages, no zeroing per simulation); list.pop is atomic


class _StepRecorder(ContactRecorder):
    """A :class:`ContactRecorder` that the simulation loop fills itself: ``rows[k] = sensordata`` after
    step k (the whole sensor vector, one contiguous copy, instead of :meth:`record`'s gather of the
    recorded columns); its forces, velocities, net forces and speeds are those columns of ``rows``, the
    same values in the same order, so every result equals :class:`ContactRecorder`'s. The loop sets
    ``n_steps`` before anything reads the record. :meth:`release` hands the buffer back for the next
    simulation (rows written in another simulation are never read: only ``rows[:n_steps]`` and row 0,
    zeroed here)."""

    def __init__(self, model, capacity: int):
        self.layout = lay = sensor_layout(model)
        self.bodies = list(lay.bodies)
        self.dt = float(model.opt.timestep)
        self._n = len(self.bodies)
        self._idx = np.concatenate([lay.normal.ravel(), lay.net.ravel(), lay.vel.ravel()])
        self.n_steps = 0
        width = int(model.nsensordata)
        try:
            buf = _ROWS.pop()
        except IndexError:
            buf = None
        if buf is None or buf.shape[1] != width or buf.shape[0] < capacity:
            buf = np.empty((capacity, width))
        buf[0] = 0.0
        self.rows = self._buf = buf
        self._normal_cols = [_column_index(c) for c in lay.normal.reshape(-1, 4).T]
        v = lay.vel.ravel()
        contiguous = v.size and np.array_equal(v, np.arange(v[0], v[0] + v.size))
        self.vel = slice(int(v[0]), int(v[0]) + v.size) if contiguous else v   # the columns last_speed reads

    def release(self) -> None:
        """Hand the step buffer back (the record is unusable afterwards)."""
        buf, self.rows = self.rows, None
        if buf is not None:
            _ROWS.append(buf)

    def record(self, data) -> None:
        if self.n_steps == len(self.rows):
            self.rows = self._buf = np.concatenate([self.rows, np.zeros_like(self.rows)])
        self.rows[self.n_steps] = data.sensordata
        self.n_steps += 1

    def last_speed(self) -> float:
        if not self.n_steps:
            return 0.0
        v = self.rows[self.n_steps - 1, self.vel].reshape(self._n, 3)
        return float(np.sqrt((v * v).sum(axis=1)).max())

    @property
    def forces(self) -> np.ndarray:
        # ContactRecorder's (T, n, 4).sum(axis=2) adds each body's 4 normals in order, element by element,
        # to numpy's 0.0: (((0.0 + f0) + f1) + f2) + f3, which is ((f0 + f1) + f2) + f3 except that four
        # -0.0 give +0.0, so + 0.0 last; here on column views (tests/test_simfall_speed.py checks the equality)
        rows = self.rows[:self.n_steps]
        c0, c1, c2, c3 = self._normal_cols
        out = rows[:, c0] + rows[:, c1]
        out += rows[:, c2]
        out += rows[:, c3]
        out += 0.0
        return out

    @property
    def net_forces(self) -> np.ndarray:
        return -self.rows[:self.n_steps, self.layout.net.ravel()].reshape(-1, self._n, 3)

    @property
    def velocities(self) -> np.ndarray:
        return self.rows[:self.n_steps, self.layout.vel.ravel()].reshape(-1, self._n, 3)

    def descriptors(self, source: str = "window", t_offset: float = 0.0, boundary_frame: int | None = None,
                    **kw) -> list[dict]:
        rows = self.rows[:self.n_steps]
        return contact_descriptors(self.forces, self.bodies, self.dt, t_offset, source, boundary_frame,
                                   velocities=_Cells(rows, self.layout.vel),
                                   directions=_Cells(rows, self.layout.net, negate=True), **kw)


def _compile(xml: str):
    """``load_model(xml)`` (``MjModel.from_xml_string``), compiled on this thread: the same model (the XML
    parsed into an ``MjSpec``, its compiler told ``usethread=False``, which changes how it compiles, not what;
    tests/test_simfall_speed.py compares the ``mj_saveModel`` bytes), without starting compiler threads."""
    import mujoco

    spec = mujoco.MjSpec.from_string(xml)
    spec.compiler.usethread = False
    return spec.compile()


_DATAS: dict = {}    # model signature -> a spare MjData of that size (its last simulation's, reset for reuse)
_MAX_DATAS = 8


def _data_key(m):
    return (int(m.signature), int(m.nbuffer), int(m.narena))


def _data_for(m):
    """``mujoco.MjData(m)``: a spare one of a model of the same sizes after ``mj_resetData(m, d)`` (which
    sets every field as ``MjData(m)`` does: the buffer zeroed, then the model's defaults), else a new one.
    Only the simulation uses it (never ``d.model``, which names the model it was made for)."""
    import mujoco

    try:
        d = _DATAS.pop(_data_key(m))
    except KeyError:
        return mujoco.MjData(m)
    mujoco.mj_resetData(m, d)
    return d


def _release_data(m, d) -> None:
    """Keep ``d`` for the next simulation of a model of these sizes (at most ``_MAX_DATAS`` kept)."""
    while len(_DATAS) >= _MAX_DATAS:
        try:
            _DATAS.pop(next(iter(_DATAS)))
        except (KeyError, StopIteration, RuntimeError):
            break
    _DATAS[_data_key(m)] = d


def _release(rec: _StepRecorder, m, d) -> None:
    """The simulation is done with its step buffer and MjData: keep them for the next one (a simulation
    that raises anything but :class:`SimulationUnstable` just lets them go)."""
    rec.release()
    _release_data(m, d)


def simulate(scenario: Scenario, scene, sim_dt: float = 0.002, frame_fps: float | None = None) -> SimResult:
    """Simulate ``scenario`` in ``scene``; qpos and H36M joints at the video frame rate, §7 contacts.

    Raises :class:`SimulationUnstable` on a MuJoCo warning, NaN or a body faster than 30 m/s.
    """
    import mujoco

    wall0 = _time.perf_counter()
    sc = scenario
    fps = float(frame_fps or getattr(scene, "fps", 30.0))
    spec = build_humanoid(sc.stature, sc.mass, sc.sex, sc.rgba or None, girth=float(getattr(sc, "girth", 1.0)))
    w, h = int(getattr(scene, "width", 320)), int(getattr(scene, "height", 240))
    visual = getattr(scene, "visual_xml", None) or (
        f'<visual><global offwidth="{max(w, 64)}" offheight="{max(h, 64)}"/><quality shadowsize="0"/></visual>')
    xml = compose_model_xml(spec, getattr(scene, "worldbody_xml", None) or DEFAULT_FLOOR,
                            getattr(scene, "asset_xml", "") or "", timestep=sim_dt, visual_xml=visual)
    m = _compile(xml)
    d = _data_for(m)
    ctl = Controller(m, d, spec)
    motion, warnings = build_motion(sc, spec, scene)
    n_steps = int(round(sc.duration_s / sim_dt))
    rec = _StepRecorder(m, capacity=int(sc.duration_s / sim_dt) + 16)

    lo, hi = m.jnt_range[1:, 0], m.jnt_range[1:, 1]
    fall = Fall(sc, ctl, motion, lo, hi) if sc.kind == "fall" and sc.onset_s is not None else None
    # the scripted targets of every control update up to the onset, computed at once: MuJoCo advances
    # d.time by adding the timestep, so the update times are known; an update at another time (never
    # seen) computes its own
    tick_t = np.concatenate([[0.0], np.cumsum(np.full(n_steps, float(m.opt.timestep)))])[::CONTROL_EVERY]
    if fall is not None:
        tick_t = tick_t[:int(np.searchsorted(tick_t, fall.t_on)) + 1]
    tick_pos, tick_quat, tick_q = motion.at_many(tick_t)
    tick_ctrl = np.clip(tick_q, lo, hi)
    tick_t = tick_t.tolist()
    d.qpos[:3], d.qpos[3:7] = tick_pos[0], tick_quat[0]           # the pose at t = 0
    d.qpos[7:] = d.ctrl[:] = tick_ctrl[0]
    ctl.support(True, tick_pos[0], tick_quat[0])
    mujoco.mj_forward(m, d)

    T_frames = int(round(sc.duration_s * fps))
    frame_step = np.round(np.arange(T_frames) / fps / sim_dt).astype(int)
    qpos = np.zeros((T_frames, m.nq))
    site_pos = np.zeros((T_frames, m.nsite, 3))      # every site per frame; the H36M ones taken at the end
    frames = frame_step.tolist() + [-1]
    mocap_pos, mocap_quat, ctrl = d.mocap_pos[ctl.mocap], d.mocap_quat[ctl.mocap], d.ctrl
    d_qpos, site_xpos, sites = d.qpos, d.site_xpos, h36m_site_ids(m)
    mj_step, mj_kinematics = mujoco.mj_step, mujoco.mj_kinematics
    rows, vel, sensordata = rec.rows, rec.vel, d.sensordata
    warn, qvel = d.warning.number, d.qvel
    # the steps where a frame is taken or the controls change; the steps between them only step and record
    fs = frame_step[(frame_step >= 0) & (frame_step <= n_steps)]
    events = np.union1d(fs, np.arange(0, n_steps + 1, CONTROL_EVERY)).tolist()   # sorted, no repeats
    if events[-1] != n_steps:
        events.append(n_steps)
    fi = tick = 0
    late = -1
    for step, until in zip(events, events[1:] + [n_steps]):
        if step == frames[fi]:
            qpos[fi] = d_qpos
            if step % CONTROL_EVERY and step < n_steps:
                # the next mj_step computes this pose's kinematics before it integrates, and nothing reads
                # them before it (the controller, which reads d.xmat, only acts on update steps)
                late = fi
            else:
                mj_kinematics(m, d)
                site_pos[fi] = site_xpos
            fi += 1
            if not _surely_stable(warn, d_qpos, qvel, rows[max(step - 1, 0), vel]):
                rec.n_steps = step
                bad = _check(d, rec)
                if bad:
                    _release(rec, m, d)
                    raise SimulationUnstable(bad)
        if step == n_steps:
            break
        if step % CONTROL_EVERY == 0:
            t = d.time
            if fall is None or not fall.started:
                if tick < len(tick_t) and t == tick_t[tick]:
                    mocap_pos[:], mocap_quat[:], ctrl[:] = tick_pos[tick], tick_quat[tick], tick_ctrl[tick]
                else:
                    pos, quat, q = motion.at(t)
                    mocap_pos[:], mocap_quat[:], ctrl[:] = pos, quat, np.clip(q, lo, hi)
                tick += 1
                if fall is not None and t >= fall.t_on:
                    fall.onset(t)
            else:
                fall.update(t)
        if late >= 0:                               # a frame's sites: after the step from it
            mj_step(m, d)
            rows[step] = sensordata
            site_pos[late] = site_xpos
            late = -1
            step += 1
        for k in range(step, until):
            mj_step(m, d)
            rows[k] = sensordata
    rec.n_steps = n_steps
    bad = _check(d, rec)
    if bad:
        _release(rec, m, d)
        raise SimulationUnstable(bad)
    contacts = rec.descriptors("window", 0.0)
    joints = site_pos[:, sites].astype(np.float32)      # (T_frames, 17, 3): site_xpos[sites] of every frame
    solver_warnings = d.warning.number.tolist()
    _release(rec, m, d)
    fint = _fall_interval(sc, contacts, fps, T_frames) if fall is not None else None
    meta = {"humanoid": {"model": "de Leva 16-body capsule", "stature": spec.stature, "mass": spec.mass,
                         "sex": spec.sex},
            "timestep": sim_dt, "integrator": "implicitfast", "friction": 1.0, "solref": [0.02, 1.0],
            "seed": sc.seed, "solver_warnings": solver_warnings}
    return SimResult(model_xml=xml, qpos=qpos, joints=joints, contacts=contacts, fall_interval=fint,
                     n_steps=n_steps, sim_seconds=n_steps * sim_dt, fps=fps,
                     wall_seconds=_time.perf_counter() - wall0, warnings=warnings, meta=meta)
