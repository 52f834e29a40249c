"""SimFall's fast simulation paths against the plain per-step computation they replaced, bit for bit.

``_plain_simulate`` is the simulation loop before the fast paths: the scripted targets from
``ScriptedMotion.at`` at every control update, ``ContactRecorder.record`` after every step, ``_check`` at
every frame, and the fall's update, righting reflex and gain setter as they were written (``_PlainFall``,
``_plain_set_gains``).
"""
import numpy as np
import pytest

import pharl_lib  # noqa: F401
import mujoco
from pharl_lib import load_config
from pharl_lib.physics.contacts import ContactRecorder
from pharl_lib.physics.humanoid import DEFAULT_FLOOR, build_humanoid, compose_model_xml, h36m_site_ids, load_model
from pharl_lib.simfall import episode, falls
from pharl_lib.simfall import generate as gen
from pharl_lib.simfall.controller import JIDX, Controller
from pharl_lib.simfall.scripts import build_motion


def _plain_set_gains(ctl, mult):
    ctl.gain = np.broadcast_to(np.asarray(mult, dtype=float), (ctl.m.nu,)).copy()
    kp = ctl.kp0 * ctl.gain
    kv = ctl.kv0 * np.maximum(ctl.gain, 0.05)
    ctl.m.actuator_gainprm[:, 0] = kp
    ctl.m.actuator_biasprm[:, 1] = -kp
    ctl.m.actuator_biasprm[:, 2] = -kv


class _PlainController(Controller):
    def set_gains(self, mult):
        _plain_set_gains(self, mult)


class _PlainFall(falls.Fall):
    def update(self, t):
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
                ctl.set_joint_damping(falls.LIMP_DAMPING, falls.LIMP_NECK_DAMPING)
            else:
                ctl.set_gains(self.g_resp * (0.6 if sc.initiation == "collapse" else 1.0))
        if sc.response != "none":
            u = falls._smoothstep((t - self.t_resp) / 0.15)
            qt = (1 - u) * self.q_on + u * self.q_resp
            fade = min(1.0, max(0.0, (self.t_resp + falls.RIGHTING_S - t) / 0.3))
            c_trunk = 0.0 if sc.initiation in falls.SEATED else falls.RIGHTING[sc.response] * u * fade
            hfade = min(1.0, max(0.0, (self.t_resp + falls.HEAD_RIGHTING_S - t) / 0.3))
            self._righting(qt, c_trunk, falls.HEAD_RIGHTING[sc.response] * u)
            if hfade < 1.0:
                if not self.held:
                    self.held = True
                    g = ctl.gain.copy()
                    for j in falls.NECK:
                        g[JIDX[j]] = max(g[JIDX[j]], falls.NECK_HOLD)
                    ctl.set_gains(g)
                for j in falls.NECK:
                    qt[JIDX[j]] *= hfade
            self.d.ctrl[:] = np.clip(qt, self.lo, self.hi)

    def _righting(self, qt, c_trunk, c_head):
        xm, q, fwd = self.d.xmat, self.d.qpos, self.fwd
        left = np.array([-fwd[1], fwd[0], 0.0])
        for body, joints_y, joints_x, lean, c in (
                ("thorax", ("l_hip_y", "r_hip_y"), ("abdomen_x", "thorax_x"), falls.LEAN.get(self.sc.direction, 0.3),
                 c_trunk),
                ("head", ("neck_y",), ("neck_x",), 0.2, c_head)):
            if c <= 0:
                continue
            z = xm[self.ctl.body[body]].reshape(3, 3)[:, 2]
            e_f = lean - np.arcsin(np.clip(z @ fwd, -1, 1))
            e_l = np.arcsin(np.clip(z @ left, -1, 1))
            for j in joints_y:
                qt[JIDX[j]] = q[falls._Q[j]] + c * e_f
            for j in joints_x:
                qt[JIDX[j]] = q[falls._Q[j]] + c * e_l / len(joints_x)


def _plain_simulate(sc, scene, sim_dt):
    """The per-step simulation loop of ``episode.simulate`` before its fast paths: (qpos, joints, contacts,
    fall interval) or the :class:`episode.SimulationUnstable` message."""
    fps = float(getattr(scene, "fps", 30.0))
    spec = build_humanoid(sc.stature, sc.mass, sc.sex, sc.rgba or None)
    w, h = int(getattr(scene, "width", 320)), int(getattr(scene, "height", 240))
    visual = getattr(scene, "visual_xml", None) or (
        f'<visual><global offwidth="{max(w, 64)}" offheight="{max(h, 64)}"/><quality shadowsize="0"/></visual>')
    xml = compose_model_xml(spec, getattr(scene, "worldbody_xml", None) or DEFAULT_FLOOR,
                            getattr(scene, "asset_xml", "") or "", timestep=sim_dt, visual_xml=visual)
    m = load_model(xml)
    d = mujoco.MjData(m)
    ctl = _PlainController(m, d, spec)
    motion, _ = build_motion(sc, spec, scene)
    rec = ContactRecorder(m, capacity=int(sc.duration_s / sim_dt) + 16)
    lo, hi = m.jnt_range[1:, 0], m.jnt_range[1:, 1]
    pos, quat, q = motion.at(0.0)
    d.qpos[:3], d.qpos[3:7] = pos, quat
    d.qpos[7:] = d.ctrl[:] = np.clip(q, lo, hi)
    ctl.support(True, pos, quat)
    mujoco.mj_forward(m, d)
    n_steps = int(round(sc.duration_s / sim_dt))
    T_frames = int(round(sc.duration_s * fps))
    frame_step = np.round(np.arange(T_frames) / fps / sim_dt).astype(int)
    qpos = np.zeros((T_frames, m.nq))
    joints = np.zeros((T_frames, 17, 3), dtype=np.float32)
    fall = _PlainFall(sc, ctl, motion, lo, hi) if sc.kind == "fall" and sc.onset_s is not None else None
    sites = h36m_site_ids(m)
    fi = 0
    for step in range(n_steps + 1):
        if fi < T_frames and step == frame_step[fi]:
            mujoco.mj_kinematics(m, d)
            qpos[fi] = d.qpos
            joints[fi] = np.array(d.site_xpos[sites])
            fi += 1
            bad = episode._check(d, rec)
            if bad:
                return bad
        if step == n_steps:
            break
        if step % episode.CONTROL_EVERY == 0:
            t = d.time
            if fall is None or not fall.started:
                pos, quat, q = motion.at(t)
                d.mocap_pos[ctl.mocap], d.mocap_quat[ctl.mocap] = pos, quat
                d.ctrl[:] = np.clip(q, lo, hi)
                if fall is not None and t >= fall.t_on:
                    fall.onset(t)
            else:
                fall.update(t)
        mujoco.mj_step(m, d)
        rec.record(d)
    bad = episode._check(d, rec)
    if bad:
        return bad
    contacts = rec.descriptors("window", 0.0)
    fint = episode._fall_interval(sc, contacts, fps, T_frames) if fall is not None else None
    return qpos, joints, contacts, fint


@pytest.fixture(scope="module")
def scenarios():
    """(scene, scenario) pairs of the cpu profile: a fall of every initiation (a limp one among them)
    and daily activities (walking, sitting down, lying on a bed, hopping, kneeling)."""
    cfg = load_config("cpu")
    s = cfg.simfall
    want_fall = {"push", "slip", "trip", "collapse", "from_sitting", "from_chair", "from_bed", "none"}
    want_adl = {"walk", "sit_down", "lie_down_bed", "hop", "kneel"}
    out = []
    for task in gen.plan_tasks(cfg):
        if not (want_fall or want_adl):
            break
        scene, sc = gen.sample_task(task, s.seed, s.width, s.duration_s, 0)
        keys = {sc.initiation, sc.response} & want_fall if sc.kind == "fall" else {sc.activity} & want_adl
        if keys:
            (want_fall if sc.kind == "fall" else want_adl).difference_update(keys)
            out.append((scene, sc))
    return out, s.sim_dt


def test_at_many_is_bit_identical_to_at(scenarios):
    """Every row of ScriptedMotion.at_many equals ScriptedMotion.at at that time, walking or not, between
    keys, on them and outside them."""
    pairs, sim_dt = scenarios
    ticks = np.concatenate([[0.0], np.cumsum(np.full(3000, sim_dt))])[::episode.CONTROL_EVERY]
    walking = 0
    for scene, sc in pairs:
        spec = build_humanoid(sc.stature, sc.mass, sc.sex, sc.rgba or None)
        motion, _ = build_motion(sc, spec, scene)
        walking += motion.walk is not None
        ts = np.concatenate([ticks, motion.t, motion.t + 1e-9, [-1.0, 100.0]])
        pos, quat, q = motion.at_many(ts)
        for k, t in enumerate(ts.tolist()):
            p1, q1, j1 = motion.at(t)
            assert np.array_equal(p1, pos[k]) and np.array_equal(q1, quat[k]) and np.array_equal(j1, q[k]), (sc, t)
    assert walking


def test_control_update_times_are_mujocos_clock():
    """The precomputed update times are d.time at every CONTROL_EVERY-th step (MuJoCo adds the timestep)."""
    m = load_model(compose_model_xml(build_humanoid(1.7, 70.0, "female"), timestep=0.002))
    d = mujoco.MjData(m)
    times = [d.time]
    for _ in range(600):
        mujoco.mj_step(m, d)
        times.append(d.time)
    pred = np.concatenate([[0.0], np.cumsum(np.full(600, float(m.opt.timestep)))])
    assert pred.tolist() == times


def test_simulate_is_bit_identical_to_the_plain_loop(scenarios):
    """episode.simulate's qpos, joints, contacts and fall interval equal the plain per-step loop's."""
    pairs, sim_dt = scenarios
    assert len(pairs) >= 8
    for scene, sc in pairs:
        ref = _plain_simulate(sc, scene, sim_dt)
        assert not isinstance(ref, str), ref
        res = episode.simulate(sc, scene, sim_dt=sim_dt)
        assert np.array_equal(res.qpos, ref[0]) and np.array_equal(res.joints, ref[1]), sc
        assert res.contacts == ref[2] and res.fall_interval == ref[3], sc


def test_unstable_simulation_fails_where_the_plain_loop_fails(scenarios, monkeypatch):
    """With a low speed limit the fast frame test defers to _check: the same SimulationUnstable message."""
    monkeypatch.setattr(episode, "MAX_SPEED", 2.0)
    pairs, sim_dt = scenarios
    n = 0
    for scene, sc in pairs[:4]:
        ref = _plain_simulate(sc, scene, sim_dt)
        if isinstance(ref, str):
            n += 1
            with pytest.raises(episode.SimulationUnstable) as e:
                episode.simulate(sc, scene, sim_dt=sim_dt)
            assert str(e.value) == ref
    assert n


def test_surely_stable_implies_check_passes():
    """_surely_stable is True only for states that _check passes: warnings, NaN and inf in qpos or qvel,
    and body speeds up to and past MAX_SPEED."""
    m = load_model(compose_model_xml(build_humanoid(1.75, 75.0, "male")))
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    rec = episode._StepRecorder(m, 8)
    rng = np.random.default_rng(0)
    seen = {True: 0, False: 0}
    for k in range(400):
        d.qpos[:], d.qvel[:] = rng.normal(size=m.nq), rng.normal(size=m.nv)
        d.warning.number[:] = 0
        v = rng.normal(size=rec.layout.vel.size) * rng.uniform(0, 2 * episode.MAX_SPEED / 3 ** 0.5)
        case = k % 5
        if case == 1:
            d.warning.number[rng.integers(len(d.warning.number))] = 1
        elif case == 2:
            (d.qpos if rng.random() < 0.5 else d.qvel)[rng.integers(m.nv)] = rng.choice([np.nan, np.inf, -np.inf])
        elif case == 3:
            v[rng.integers(v.size)] = rng.choice([np.nan, np.inf])
        rec.rows[0, rec.vel] = v
        rec.n_steps = 1
        fast = episode._surely_stable(d.warning.number, d.qpos, d.qvel, rec.rows[0, rec.vel])
        seen[fast] += 1
        if fast:
            assert episode._check(d, rec) is None
    assert seen[True] and seen[False]


# ------------------------------------------------------------------ set-up and contact record, third round

def _mjb(m) -> bytes:
    buf = np.zeros(mujoco.mj_sizeModel(m), np.uint8)
    mujoco.mj_saveModel(m, None, buf)
    return buf.tobytes()


def _scenario_xml(scene, sc, sim_dt):
    spec = build_humanoid(sc.stature, sc.mass, sc.sex, sc.rgba or None)
    w, h = int(getattr(scene, "width", 320)), int(getattr(scene, "height", 240))
    visual = getattr(scene, "visual_xml", None) or (
        f'<visual><global offwidth="{max(w, 64)}" offheight="{max(h, 64)}"/><quality shadowsize="0"/></visual>')
    return compose_model_xml(spec, getattr(scene, "worldbody_xml", None) or DEFAULT_FLOOR,
                             getattr(scene, "asset_xml", "") or "", timestep=sim_dt, visual_xml=visual)


def test_compile_is_load_model(scenarios):
    """episode._compile (MjSpec, no compiler threads) gives the model load_model gives: mj_saveModel bytes."""
    pairs, sim_dt = scenarios
    for scene, sc in pairs:
        xml = _scenario_xml(scene, sc, sim_dt)
        a, b = load_model(xml), episode._compile(xml)
        assert _mjb(a) == _mjb(b) and a.signature == b.signature, sc


def test_reused_data_equals_a_fresh_one(scenarios):
    """A spare MjData after mj_resetData for another model of the same sizes equals MjData(model) in every
    array and number it exposes (warning counts included), and simulate hands it on between simulations."""
    pairs, sim_dt = scenarios
    models = [load_model(_scenario_xml(scene, sc, sim_dt)) for scene, sc in pairs]
    by_key = {}
    for m in models:
        by_key.setdefault(episode._data_key(m), []).append(m)
    same = [ms for ms in by_key.values() if len(ms) > 1]
    assert same

    def fields(d):
        out = {}
        for a in dir(d):
            if a.startswith("_") or a == "model":
                continue
            v = getattr(d, a)
            if isinstance(v, np.ndarray):
                out[a] = v.copy()
            elif isinstance(v, (int, float)):
                out[a] = v
        out["warning.number"] = d.warning.number.copy()
        out["warning.lastinfo"] = d.warning.lastinfo.copy()
        return out

    for m1, m2 in (ms[:2] for ms in same):
        d = mujoco.MjData(m1)
        rng = np.random.default_rng(0)
        d.qvel[:] = rng.normal(size=m1.nv)
        d.ctrl[:] = rng.normal(size=m1.nu)
        for _ in range(50):
            mujoco.mj_step(m1, d)
        d.warning.number[:] = 3
        episode._DATAS.clear()
        episode._release_data(m1, d)
        got = episode._data_for(m2)
        assert got is d
        ref, new = fields(mujoco.MjData(m2)), fields(got)
        assert ref.keys() == new.keys()
        for k in ref:
            if isinstance(ref[k], np.ndarray):
                assert np.array_equal(ref[k], new[k], equal_nan=True), k
            else:
                assert ref[k] == new[k], k
    episode._DATAS.clear()


def _plain_runs(active, gap_steps):
    a = np.concatenate(([False], active, [False])).astype(np.int8)
    d = np.diff(a)
    starts, ends = np.flatnonzero(d == 1), np.flatnonzero(d == -1)
    out = []
    for s, e in zip(starts.tolist(), ends.tolist()):
        if out and s - out[-1][1] < gap_steps:
            out[-1][1] = e
        else:
            out.append([s, e])
    return [(s, e) for s, e in out]


def _plain_descriptors(forces, bodies, dt, t_offset=0.0, source="window", boundary_frame=None, velocities=None,
                       directions=None, eps=1.0, merge_gap=0.02, impact_window=0.1):
    """contact_descriptors' record loop as it was written (one body at a time, the runs merged in a loop)."""
    from pharl_lib.physics.humanoid import BODY_GROUP
    F = np.asarray(forces, dtype=np.float64)
    gap = max(1, int(round(merge_gap / dt)))
    n_imp = max(1, int(round(impact_window / dt)))
    recs = []
    for j, body in enumerate(bodies):
        col = F[:, j]
        if not (col > eps).any():
            continue
        for s, e in _plain_runs(col > eps, gap):
            seg = col[s:e]
            speed = None
            if velocities is not None:
                v = np.asarray(velocities[max(s - 1, 0), j], dtype=np.float64)
                n = np.array([0.0, 0.0, 1.0])
                if directions is not None:
                    fd = np.asarray(directions[s, j], dtype=np.float64)
                    nn = np.linalg.norm(fd)
                    if nn > 1e-9:
                        n = fd / nn
                speed = float(max(0.0, -float(v @ n)))
            recs.append({"source": source, "boundary_frame": None if boundary_frame is None else int(boundary_frame),
                         "group": BODY_GROUP[body], "body": body, "t_start": float(t_offset + s * dt),
                         "t_end": float(t_offset + e * dt), "impulse": float(seg.sum() * dt),
                         "impact_impulse": float(seg[:n_imp].sum() * dt), "approach_speed": speed,
                         "peak_force": float(seg.max())})
    recs.sort(key=lambda r: (r["t_start"], r["body"]))
    return recs


def test_runs_and_descriptors_equal_the_plain_loops():
    """contacts._runs' vectorised merge and contact_descriptors equal the loops they replaced, on flickering
    random contacts (gaps shorter and longer than the merge gap, runs at both ends, no contact at all)."""
    from pharl_lib.physics import contacts
    from pharl_lib.physics.humanoid import BODIES
    rng = np.random.default_rng(1)
    for k in range(300):
        n = int(rng.integers(0, 200))
        active = rng.random(n) < rng.uniform(0, 1)
        gap = int(rng.integers(1, 12))
        assert contacts._runs(active, gap) == _plain_runs(active, gap)
    bodies = list(BODIES)
    for k in range(40):
        T = int(rng.integers(1, 600))
        F = np.where(rng.random((T, len(bodies))) < rng.uniform(0, 0.6), rng.exponential(50.0, (T, len(bodies))), 0.0)
        vel = rng.normal(size=(T, len(bodies), 3))
        net = rng.normal(size=(T, len(bodies), 3)) * (rng.random((T, len(bodies), 1)) < 0.9)
        kw = dict(velocities=vel, directions=net) if k % 3 else {}
        got = contacts.contact_descriptors(F, bodies, 0.002, 0.5, "window", 7, **kw)
        assert got == _plain_descriptors(F, bodies, 0.002, 0.5, "window", 7, **kw)


def test_step_recorder_equals_contact_recorder(scenarios):
    """_StepRecorder's whole-row copy gives ContactRecorder's forces, net forces, velocities, last speed and
    descriptors exactly (a simulated fall, and random rows with zeros and signed zeros)."""
    pairs, sim_dt = scenarios
    scene, sc = next((scene, sc) for scene, sc in pairs if sc.kind == "fall")
    m = load_model(_scenario_xml(scene, sc, sim_dt))
    d = mujoco.MjData(m)
    rng = np.random.default_rng(2)
    mujoco.mj_forward(m, d)
    plain, fast = ContactRecorder(m, capacity=16), episode._StepRecorder(m, 1216)
    d.qpos[2] += 0.3                                     # drop the body on the floor, limp-ish controls
    for k in range(1200):
        d.ctrl[:] = rng.normal(scale=0.2, size=m.nu)
        mujoco.mj_step(m, d)
        plain.record(d)
        fast.rows[k] = d.sensordata
    fast.n_steps = 1200
    assert (plain.forces > 1.0).any()
    assert np.array_equal(plain.forces, fast.forces) and plain.forces.dtype == fast.forces.dtype
    assert np.array_equal(plain.net_forces, fast.net_forces) and np.array_equal(plain.velocities, fast.velocities)
    assert plain.last_speed() == fast.last_speed()
    assert plain.descriptors("window", 0.0) == fast.descriptors("window", 0.0)
    for _ in range(20):                                   # random rows: zeros, -0.0, wide magnitudes
        rows = rng.normal(size=(300, m.nsensordata)) * 10.0 ** rng.integers(-6, 6, (300, m.nsensordata))
        rows[rng.random(rows.shape) < 0.3] = 0.0
        rows[rng.random(rows.shape) < 0.1] = -0.0
        fast.rows[:300], fast.n_steps = rows, 300
        plain._buf[:300], plain.n_steps = rows[:, plain._idx], 300
        assert np.array_equal(plain.forces, fast.forces)
        assert np.array_equal(np.signbit(plain.forces), np.signbit(fast.forces))
        assert plain.last_speed() == fast.last_speed()
    fast.release()


def test_humanoid_constant_fragments_are_the_plain_ones():
    """build_humanoid's joint, control-range and sensor MJCF written once equals the per-call strings."""
    from pharl_lib.physics import humanoid as H
    for b in H.BODIES:
        plain = "".join(f'<joint name="{name}" axis="{H._f(*axis)}" range="{np.radians(lo):.4f} {np.radians(hi):.4f}"/>'
                        for name, body, axis, (lo, hi), _ in H._JOINTS if body == b)
        assert H._JOINT_XML[b] == plain
    for j in H.JOINT_NAMES:
        lo, hi = next(x[3] for x in H._JOINTS if x[0] == j)
        assert H._CTRLRANGE[j] == f"{np.radians(lo):.4f} {np.radians(hi):.4f}"
    sens = []
    for b in H.BODIES:
        sens.append(f'<contact name="cf_{b}" body1="{b}" body2="world" data="force" reduce="netforce"/>')
        sens.append(f'<contact name="cn_{b}" body1="{b}" body2="world" data="force" reduce="maxforce" num="4"/>')
    for b in H.BODIES:
        sens.append(f'<framelinvel name="v_{b}" objtype="body" objname="{b}"/>')
    assert H.build_humanoid(1.6, 60.0, "female").sensor_xml == "\n".join(sens)


def test_sensor_layout_equals_the_name_lookups():
    """sensor_layout (one pass over the sensor names) equals the per-sensor mj_name2id look-ups."""
    from pharl_lib.physics import humanoid as H

    def plain(model):
        bodies = []
        for i in range(model.nsensor):
            nm = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_SENSOR, i) or ""
            if nm.startswith("cf_"):
                bodies.append(nm[3:])

        def adr(name):
            return int(model.sensor_adr[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SENSOR, name)])

        net = np.array([[adr(f"cf_{b}") + k for k in range(3)] for b in bodies], dtype=np.int64)
        normal = np.array([[adr(f"cn_{b}") + 3 * k for k in range(4)] for b in bodies], dtype=np.int64)
        vel = np.array([[adr(f"v_{b}") + k for k in range(3)] for b in bodies], dtype=np.int64)
        return bodies, net, normal, vel

    models = [load_model(compose_model_xml(build_humanoid(1.75, 75.0, "male"))),
              mujoco.MjModel.from_xml_string("<mujoco><worldbody><body name='b'><freejoint/><geom size='0.1'/></body>"
                                             "</worldbody><sensor><contact name='cf_b' body1='b' data='force' "
                                             "reduce='netforce'/><framelinvel objtype='body' objname='b'/></sensor>"
                                             "</mujoco>"),
              mujoco.MjModel.from_xml_string("<mujoco/>")]
    for m in models:
        lay, ref = H.sensor_layout(m), plain(m)
        assert lay.bodies == ref[0] and H.sensor_bodies(m) == ref[0]
        for a, b in zip((lay.net, lay.normal, lay.vel), ref[1:]):
            assert a.dtype == b.dtype and a.shape == b.shape and np.array_equal(a, b)


def test_simulate_twice_is_identical(scenarios):
    """A second simulation of a scenario (reused step buffer and MjData) equals the first."""
    pairs, sim_dt = scenarios
    scene, sc = pairs[0]
    a = episode.simulate(sc, scene, sim_dt=sim_dt)
    b = episode.simulate(sc, scene, sim_dt=sim_dt)
    assert np.array_equal(a.qpos, b.qpos) and np.array_equal(a.joints, b.joints) and a.joints.dtype == np.float32
    assert a.contacts == b.contacts and a.meta == b.meta and a.model_xml == b.model_xml
