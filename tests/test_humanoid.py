"""The procedural de Leva humanoid: anthropometry, sensors, sites, actuators."""
import mujoco
import numpy as np
import pytest

from pharl_lib.physics.humanoid import (BODIES, BODY_GROUP, H36M_JOINTS, JOINT_NAMES, LENGTH_FRACTIONS,
                                        MASS_FRACTIONS, build_humanoid, compose_model_xml, contact_normal_forces,
                                        load_model, sensor_bodies, site_positions)


def _seg(b):
    return b[2:] if b[:2] in ("l_", "r_") else b


@pytest.mark.parametrize("sex,stature,mass", [("male", 1.75, 75.0), ("female", 1.58, 52.0), ("male", 1.95, 110.0)])
def test_masses_follow_de_leva_and_sum_to_mass(sex, stature, mass):
    spec = build_humanoid(stature, mass, sex)
    m = load_model(compose_model_xml(spec))
    for b in BODIES:
        bid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, b)
        assert m.body_mass[bid] == pytest.approx(MASS_FRACTIONS[sex][_seg(b)] * mass, rel=1e-3)
    total = sum(m.body_mass[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, b)] for b in BODIES)
    assert total == pytest.approx(mass, rel=1e-4)
    assert spec.total_mass() == pytest.approx(mass, rel=1e-9)


def test_lengths_follow_de_leva_times_stature_and_body_stands_on_floor():
    H = 1.80
    spec = build_humanoid(H, 80.0, "male")
    for k, f in LENGTH_FRACTIONS["male"].items():
        assert spec.segment_lengths[k] == pytest.approx(f * H, rel=1e-9)
    m = load_model(compose_model_xml(spec))
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    hid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "head")
    assert d.geom_xpos[hid][2] + m.geom_size[hid][0] == pytest.approx(H, abs=1e-3)   # top of the head
    feet = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, g) for g in ("l_foot", "r_foot")]
    for g in feet:   # soles on the floor (box centre at half its height)
        assert d.geom_xpos[g][2] - m.geom_size[g][2] == pytest.approx(0.0, abs=1e-4)
    sites = site_positions(m, d)
    assert sites.shape == (17, 3)
    J = dict(zip(H36M_JOINTS, sites))
    assert J["head"][2] > J["neck"][2] > J["thorax"][2] > J["spine"][2] > J["pelvis"][2] > J["r_knee"][2] > J["r_ankle"][2]
    assert J["l_hip"][1] > 0 > J["r_hip"][1] and J["l_shoulder"][1] > 0 > J["r_shoulder"][1]   # facing +x, left = +y
    assert np.linalg.norm(J["l_knee"] - J["l_hip"]) == pytest.approx(spec.segment_lengths["thigh"], rel=1e-6)


def test_sensors_groups_and_actuators_cover_every_body_and_joint():
    spec = build_humanoid(1.7, 70.0)
    m = load_model(compose_model_xml(spec))
    assert sensor_bodies(m) == list(BODIES)
    assert set(BODY_GROUP) == set(BODIES)
    assert {b for b, g in BODY_GROUP.items() if g == "trunk"} == {"pelvis", "abdomen", "thorax"}
    assert BODY_GROUP["head"] == "head" and BODY_GROUP["l_hand"] == "arm" and BODY_GROUP["r_foot"] == "leg"
    assert m.nu == len(JOINT_NAMES) and m.nq == 7 + len(JOINT_NAMES)
    d = mujoco.MjData(m)
    for _ in range(200):
        mujoco.mj_step(m, d)
    f = contact_normal_forces(m, d)
    assert f.shape == (len(BODIES),)
    # standing: the feet carry the whole weight
    assert f.sum() == pytest.approx(70.0 * 9.81, rel=0.02)
    assert f[[BODIES.index("l_foot"), BODIES.index("r_foot")]].sum() == pytest.approx(f.sum())


@pytest.mark.parametrize("kw,name", [({"stature": 0.5, "mass": 70}, "stature"), ({"stature": 2.5, "mass": 70}, "stature"),
                                     ({"stature": 1.7, "mass": 20}, "mass"), ({"stature": 1.7, "mass": 250}, "mass"),
                                     ({"stature": float("nan"), "mass": 70}, "stature")])
def test_invalid_anthropometry_names_the_argument(kw, name):
    with pytest.raises(ValueError, match=name):
        build_humanoid(**kw)
