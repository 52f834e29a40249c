"""Contact descriptors (docs/design.md §7): intervals, impulses, approach speed, momentum checks."""
import mujoco
import numpy as np
import pytest

from pharl_lib.physics.contacts import ContactRecorder, contact_descriptors, group_impulses, outcome_class
from pharl_lib.physics.humanoid import BODIES, build_humanoid, compose_model_xml, load_model

G = 9.81


def test_intervals_merge_short_gaps_and_integrate_force():
    dt = 0.002
    F = np.zeros((500, 2))
    F[100:150, 0] = 200.0          # 100 ms at 200 N
    F[155:160, 0] = 50.0           # 10 ms gap -> merged
    F[300:310, 0] = 10.0           # 280 ms later -> separate
    F[50:60, 1] = 0.5              # below eps -> ignored
    recs = contact_descriptors(F, ["head", "l_hand"], dt, t_offset=10.0, source="continuation", boundary_frame=7)
    assert [r["body"] for r in recs] == ["head", "head"]
    a, b = recs
    assert a["t_start"] == pytest.approx(10.2) and a["t_end"] == pytest.approx(10.32)
    assert a["impulse"] == pytest.approx((50 * 200 + 5 * 50) * dt)
    assert a["impact_impulse"] == pytest.approx(50 * 200 * dt)      # first 100 ms only
    assert a["peak_force"] == 200.0 and a["group"] == "head" and a["source"] == "continuation"
    assert a["boundary_frame"] == 7 and a["approach_speed"] is None
    assert b["impulse"] == pytest.approx(10 * 10 * dt)
    assert group_impulses(recs)["head"] == pytest.approx(a["impulse"] + b["impulse"])
    assert outcome_class(recs) == 2 and outcome_class([]) == 0


def _sphere_model(solref="0.02 1"):
    return mujoco.MjModel.from_xml_string(f"""<mujoco><option timestep="0.002" integrator="implicitfast"/>
<default><geom solref="{solref}"/></default>
<worldbody><geom name="floor" type="plane" size="5 5 .1"/>
<body name="head" pos="0 0 0.5"><freejoint/><geom type="sphere" size="0.1" mass="5" contype="2" conaffinity="1"/></body>
</worldbody><sensor>
<contact name="cf_head" body1="head" body2="world" data="force" reduce="netforce"/>
<contact name="cn_head" body1="head" body2="world" data="force" reduce="maxforce" num="4"/>
<framelinvel name="v_head" objtype="body" objname="head"/></sensor></mujoco>""")


def test_dropped_body_impulse_equals_momentum_change():
    m = _sphere_model()
    d = mujoco.MjData(m)
    rec = ContactRecorder(m)
    for _ in range(400):
        mujoco.mj_step(m, d)
        rec.record(d)
    recs = rec.descriptors("window", 0.0)
    assert len(recs) == 1 and recs[0]["group"] == "head"
    r = recs[0]
    v_impact = np.sqrt(2 * G * 0.4)
    assert r["approach_speed"] == pytest.approx(v_impact, rel=0.03)
    assert r["t_start"] == pytest.approx(np.sqrt(2 * 0.4 / G), abs=0.01)
    # impact: m dv + m g T over the first 100 ms (the sphere ends at rest, no rebound with damping ratio 1)
    assert r["impact_impulse"] == pytest.approx(5 * v_impact + 5 * G * 0.1, rel=0.03)
    # whole interval: m dv + m g T
    T = r["t_end"] - r["t_start"]
    assert r["impulse"] == pytest.approx(5 * v_impact + 5 * G * T, rel=0.02)


def test_limp_humanoid_fall_momentum_check():
    """Total vertical ground impulse of a fall = m g T + dp_z, and the trunk lands on the floor."""
    spec = build_humanoid(1.75, 75.0)
    m = load_model(compose_model_xml(spec))
    d = mujoco.MjData(m)
    m.actuator_gainprm[:, 0] *= 0.02
    m.actuator_biasprm[:, 1:] *= 0.02
    m.dof_damping[6:] = 5.0
    # lying supine, 30 cm above the floor, at rest
    d.qpos[2] = 0.45
    d.qpos[3:7] = [np.cos(-np.pi / 4), 0.0, np.sin(-np.pi / 4), 0.0]
    mujoco.mj_forward(m, d)
    rec = ContactRecorder(m, capacity=64)   # also exercises buffer growth
    n = 1250
    for _ in range(n):
        mujoco.mj_step(m, d)
        rec.record(d)
    mujoco.mj_subtreeVel(m, d)
    pz = 75.0 * d.subtree_linvel[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "pelvis")][2]
    T = n * m.opt.timestep
    J_z = rec.net_forces[:, :, 2].sum() * rec.dt
    assert J_z == pytest.approx(75.0 * G * T + pz, rel=0.02)
    assert rec.forces.sum() * rec.dt == pytest.approx(J_z, rel=0.02)   # floor normals are vertical
    recs = rec.descriptors("window", 0.0)
    g = group_impulses(recs)
    assert g["trunk"] > 0.5 * 75.0 * G * T * 0.3
    assert {r["body"] for r in recs} <= set(BODIES)
    trunk = [r for r in recs if r["group"] == "trunk"]
    assert max(r["approach_speed"] for r in trunk) == pytest.approx(np.sqrt(2 * G * 0.3), rel=0.25)


def test_descriptor_input_checks():
    with pytest.raises(ValueError, match="forces must be"):
        contact_descriptors(np.zeros((10, 3)), ["head"], 0.002)
    with pytest.raises(ValueError, match="NaN"):
        contact_descriptors(np.full((10, 1), np.nan), ["head"], 0.002)
    with pytest.raises(ValueError, match="without a group"):
        contact_descriptors(np.zeros((10, 1)), ["tail"], 0.002)
