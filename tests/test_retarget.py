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


def _plain_solve(ik, target, weights, q0, iters):
    """The Levenberg-Marquardt frame fit written plainly (kinematics recomputed at every iteration,
    np.linalg.solve, np.clip): the reference IKSolver.solve's loop must match bit for bit."""
    m, d = ik.m, ik.d
    w = np.sqrt(np.clip(weights, 0, None))
    tgt = np.where(np.isfinite(target), target, 0.0)
    q, lam = q0.copy(), ik.lam
    d.qpos[:] = q
    mujoco.mj_kinematics(m, d)
    cost, e = ik._cost(d.site_xpos[ik.sid], tgt, w)
    for _ in range(iters):
        if np.max((e * e).sum(1)) < ik.tol ** 2 * np.max(w) ** 2:
            break
        d.qpos[:] = q
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)
        for k, s in enumerate(ik.sid):
            mujoco.mj_jacSite(m, d, ik.jac[3 * k:3 * k + 3], None, int(s))
        Jw = ik.jac * np.repeat(w, 3)[:, None]
        A = Jw.T @ Jw
        g = Jw.T @ e.ravel()
        diag = np.diag(A).copy()
        while True:
            dq = np.linalg.solve(A + lam * (np.eye(m.nv) + np.diag(diag)), g)
            qn = q.copy()
            mujoco.mj_integratePos(m, qn, dq, 1.0)
            qn[ik.h_adr] = np.clip(qn[ik.h_adr], ik.h_lo, ik.h_hi)
            d.qpos[:] = qn
            mujoco.mj_kinematics(m, d)
            cn, en = ik._cost(d.site_xpos[ik.sid], tgt, w)
            if cn < cost:
                q, cost, e = qn, cn, en
                lam = max(lam * 0.3, 1e-6)
                break
            lam *= 10.0
            if lam > 1e4:
                break
        if lam > 1e4:
            break
    return q


def test_ik_solve_is_bit_identical_to_the_plain_loop():
    _, m = _model()
    joints = _sites(m, _random_trajectory(m, T=12, seed=4))
    joints += rng(4, "ik-noise").normal(0, 0.03, joints.shape)          # noisy: never converges early
    conf = rng(4, "ik-conf").uniform(0, 1, joints.shape[:2])
    conf[3, :10] = 0.0                                                    # a frame with few joints
    joints[5, 2] = np.nan
    ik = RT.IKSolver(m)
    plain = RT.IKSolver(m)
    q = q_plain = ik.initial_guess(joints[0], conf[0])
    for t in range(len(joints)):
        w = np.where(np.isfinite(joints[t]).all(-1), conf[t], 0.0)
        q = ik.solve(joints[t], w, q, iters=12)
        q_plain = _plain_solve(plain, joints[t], w, q_plain, iters=12)
        np.testing.assert_array_equal(q, q_plain)
    qs = _random_trajectory(m, T=8, seed=5)                              # reachable targets: the early exit
    exact = _sites(m, qs)
    np.testing.assert_array_equal(ik.solve(exact[1], np.ones(17), qs[0], iters=60),
                                  _plain_solve(plain, exact[1], np.ones(17), qs[0], 60))


def test_fast_linear_solve_matches_numpy_and_refuses_a_singular_matrix():
    g = rng(0, "solve")
    a = g.normal(size=(39, 39))
    a = a @ a.T + np.eye(39)
    b = g.normal(size=39)
    np.testing.assert_array_equal(RT._solve(a, b), np.linalg.solve(a, b))
    with pytest.raises(np.linalg.LinAlgError):
        with np.errstate(invalid="ignore"):
            RT._solve(np.zeros((3, 3)), np.ones(3))


def test_lowest_points_equal_the_per_frame_geom_bottoms():
    import mujoco

    _, m = _model()
    qs = _random_trajectory(m, T=20, seed=7)
    for bodies in (None, ("l_foot", "r_foot")):
        d = mujoco.MjData(m)
        g = RT.body_geoms(m, bodies)
        plain = []
        for q in qs:                                   # the plain computation, one frame at a time
            d.qpos[:] = q
            mujoco.mj_kinematics(m, d)
            plain.append(RT.geom_bottoms(m, d, g).min())
        np.testing.assert_array_equal(RT.lowest_points(m, qs, bodies), np.array(plain))
