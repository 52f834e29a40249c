"""Retargeting: stature estimate, IK recovery of known poses, floor alignment."""
import numpy as np
import pytest

import pharl_lib  # noqa: F401
import mujoco

from pharl_lib.physics import humanoid as H
from pharl_lib.physics import retarget as RT
from pharl_lib.seeding import rng


def _model(stature=1.68):
    spec = H.build_humanoid(stature, 72.5)
    return spec, H.load_model(H.compose_model_xml(spec))


def _random_trajectory(m, T=45, seed=0, scale=0.6):
    """Smooth random hinge trajectory within `scale` x the joint ranges, rotating and moving root."""
    g = rng(seed, "test-retarget")
    hinge = np.flatnonzero(m.jnt_type == mujoco.mjtJoint.mjJNT_HINGE)
    adr = m.jnt_qposadr[hinge]
    lo, hi = m.jnt_range[hinge].T
    knots = g.uniform(lo * scale, hi * scale, size=(4, len(hinge)))
    axis = g.normal(size=3)
    axis /= np.linalg.norm(axis)
    qs = []
    for t in range(T):
        a = t / (T - 1) * 3
        i = min(int(a), 2)
        f = a - i
        q = m.qpos0.copy()
        q[adr] = (1 - f) * knots[i] + f * knots[i + 1]
        ang = 1.5 * t / T
        q[3:7] = [np.cos(ang / 2), *(np.sin(ang / 2) * axis)]
        q[:3] = [0.4 * t / T, -0.2 * t / T, 0.9]
        qs.append(q)
    return np.array(qs)


def _sites(m, qs):
    d = mujoco.MjData(m)
    out = []
    for q in qs:
        d.qpos[:] = q
        mujoco.mj_kinematics(m, d)
        out.append(H.site_positions(m, d))
    return np.array(out)


def test_stature_estimate_exact_on_model_skeleton():
    for s in (1.45, 1.68, 1.92):
        _, m = _model(s)
        j = _sites(m, _random_trajectory(m, T=5))
        assert RT.estimate_stature(j) == pytest.approx(s, abs=0.01)


@pytest.mark.parametrize("seed", [0, 1])
def test_retarget_recovers_known_pose_sequence(seed):
    spec, m = _model(1.68)
    qs = _random_trajectory(m, seed=seed)
    j = _sites(m, qs)
    res = RT.retarget(j, fps=30, floor_percentile=None)
    assert res.qpos.shape == (len(qs), m.nq)
    assert res.fit_error.shape == (len(qs), 17)
    assert np.nanmax(res.fit_error) < 0.02          # brief: under 2 cm
    assert res.mean_error < 0.005
    # the fitted qpos reproduce the sites in an independently built model
    np.testing.assert_allclose(_sites(m, res.qpos), j, atol=0.02)


def test_single_random_pose_within_ranges():
    _, m = _model(1.75)
    g = rng(3, "pose")
    hinge = np.flatnonzero(m.jnt_type == mujoco.mjtJoint.mjJNT_HINGE)
    lo, hi = m.jnt_range[hinge].T
    errs = []
    for k in range(5):
        q = m.qpos0.copy()
        q[m.jnt_qposadr[hinge]] = g.uniform(lo * 0.5, hi * 0.5)
        j = _sites(m, q[None])
        res = RT.retarget(j, fps=30, stature=1.75, floor_percentile=None)
        errs.append(np.nanmax(res.fit_error))
    assert max(errs) < 0.02


def test_missing_joints_and_floor_alignment():
    _, m = _model(1.75)
    qs = _random_trajectory(m, T=20, scale=0.2)
    qs[:, 2] = 1.2   # floating 0.2 m above the standing height: the floor alignment must bring it down
    j = _sites(m, qs)
    j[5:8, 12] = np.nan           # a missing elbow
    j[10] = np.nan                # a dropped frame: held
    res = RT.retarget(j, fps=30, stature=1.75)
    assert np.isnan(res.fit_error[5:8, 12]).all()
    assert np.nanmax(res.fit_error) < 0.02
    assert any(r["kind"] == "ik_held" for r in res.report)
    low = RT.lowest_points(m, res.qpos, ("l_foot", "r_foot"))
    assert np.percentile(low, 5) == pytest.approx(0.0, abs=1e-6)
    assert res.floor_shift > 0.1


def test_estimate_body_recovers_sex_and_stature():
    for sex, st in (("female", 1.62), ("male", 1.81)):
        spec = H.build_humanoid(st, 60.0, sex)
        m = H.load_model(H.compose_model_xml(spec))
        j = _sites(m, _random_trajectory(m, T=5))
        s_est, sex_est = RT.estimate_body(j)
        assert sex_est == sex and s_est == pytest.approx(st, abs=0.01)
        assert RT.retarget(j, fps=30, floor_percentile=None).sex == sex
