"""Motion contract, estimator-noise model, skeleton adapters, gap filling and bone checks."""
import warnings

import numpy as np
import pytest

from pharl_lib import motion as M
from pharl_lib.pose import skeletons as SK

REST = np.array([[0, 0, .95], [-.1, 0, .93], [-.1, 0, .5], [-.1, 0, .08], [.1, 0, .93], [.1, 0, .5], [.1, 0, .08],
                 [0, 0, 1.2], [0, 0, 1.45], [0, 0, 1.55], [0, 0, 1.72], [.18, 0, 1.42], [.2, 0, 1.15], [.2, 0, .9],
                 [-.18, 0, 1.42], [-.2, 0, 1.15], [-.2, 0, .9]])


def skeleton(T=180, fps=30.0):
    """Standing for 2 s, then a 1-s topple about the x axis."""
    out = []
    for t in range(T):
        a = min(1, max(0, (t / fps - 2) / 1.0)) * np.pi / 2 * 0.95
        R = np.array([[1, 0, 0], [0, np.cos(a), -np.sin(a)], [0, np.sin(a), np.cos(a)]])
        out.append(REST @ R.T)
    return np.array(out, dtype=np.float32)


def test_save_load_roundtrip_and_validation(tmp_path):
    j = skeleton(30)
    c = np.ones((30, 17), np.float32)
    j[3, 5] = np.nan
    p = M.save_motion(tmp_path / "a.npz", j, c, 30, "test")
    m = M.load_motion(p)
    assert m.joints.shape == (30, 17, 3) and m.joints.dtype == np.float32 and m.fps == 30.0 and m.source == "test"
    assert m.conf[3, 5] == 0.0   # NaN joint -> conf 0
    with pytest.raises(M.MotionError, match="shape"):
        M.validate_motion(np.zeros((5, 16, 3)), np.ones((5, 16)), 30)
    with pytest.raises(M.MotionError, match="fps"):
        M.validate_motion(j, c, -1)
    with pytest.raises(M.MotionError, match="conf"):
        M.validate_motion(j, c * 2, 30)
    (tmp_path / "bad.npz").write_bytes(b"not a zip")
    with pytest.raises(M.MotionError, match="bad.npz"):
        M.load_motion(tmp_path / "bad.npz")


def test_noise_mpjpe_scales_with_level():
    g = skeleton()
    cam = [0, -4, 1.5]
    res = {lv: np.mean([M.mpjpe(M.add_estimator_noise(g, 30, cam, lv, seed=s)[0], g) for s in range(5)])
           for lv in (0.5, 1.0, 2.0)}
    assert 0.05 <= res[1.0] <= 0.10          # a monocular world-grounded estimator: 5-10 cm
    assert res[2.0] / res[1.0] == pytest.approx(2.0, rel=0.05)
    assert res[0.5] / res[1.0] == pytest.approx(0.5, rel=0.05)
    j0, c0 = M.add_estimator_noise(g, 30, cam, 0.0)
    assert np.array_equal(j0, g) and (c0 == 1).all()


def test_noise_larger_along_camera_ray_and_drops():
    g = np.repeat(REST[None], 3000, axis=0).astype(np.float32)
    cam = np.array([0.0, -4.0, 1.0])  # looks along +y
    j, c = M.add_estimator_noise(g, 30, cam, 1.0, seed=1)
    e = j - g
    ok = np.isfinite(e).all(-1)
    # remove the shared drift to look at per-joint error
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)   # fully dropped frames
        per = e - np.nanmean(e, axis=1, keepdims=True)
    sy, sx = np.nanstd(per[..., 1][ok]), np.nanstd(per[..., 0][ok])
    assert sy > 1.8 * sx
    dropped = ~np.isfinite(j).all(-1)
    assert 0.01 < dropped.mean() < 0.06 and (c[dropped] == 0).all()
    assert dropped.all(1).any()     # whole frames dropped


def test_noise_deterministic():
    g = skeleton(60)
    a = M.add_estimator_noise(g, 30, [3, 0, 1], 1.0, seed=7, key="traj-1")
    b = M.add_estimator_noise(g, 30, [3, 0, 1], 1.0, seed=7, key="traj-1")
    d = M.add_estimator_noise(g, 30, [3, 0, 1], 1.0, seed=7, key="traj-2")
    np.testing.assert_array_equal(a[0], b[0])
    assert not np.allclose(np.nan_to_num(a[0]), np.nan_to_num(d[0]))


def test_adapters_map_joint_counts():
    T = 4
    smpl = np.random.default_rng(0).normal(size=(T, 24, 3))
    j, c = SK.smpl24_to_h36m(smpl)
    assert j.shape == (T, 17, 3) and c.shape == (T, 17)
    S = {n: i for i, n in enumerate(SK.SMPL24_JOINTS)}
    np.testing.assert_allclose(j[:, M.J["r_knee"]], smpl[:, S["r_knee"]], rtol=1e-6)
    np.testing.assert_allclose(j[:, M.J["l_wrist"]], smpl[:, S["l_wrist"]], rtol=1e-6)
    bp = np.random.default_rng(1).normal(size=(T, 33, 3))
    vis = np.full((T, 33), 0.9)
    vis[:, 23] = 0.2
    j, c = SK.blazepose33_to_h36m(bp, vis)
    assert j.shape == (T, 17, 3)
    np.testing.assert_allclose(j[:, M.J["pelvis"]], (bp[:, 23] + bp[:, 24]) / 2, rtol=1e-5)
    assert c[0, M.J["pelvis"]] == pytest.approx(0.2) and c[0, M.J["r_knee"]] == pytest.approx(0.9)
    assert SK.to_h36m(bp)[0].shape == (T, 17, 3) and SK.to_h36m(smpl)[0].shape == (T, 17, 3)
    with pytest.raises(M.MotionError):
        SK.to_h36m(np.zeros((T, 20, 3)))


def test_gaps_interpolated_or_flagged():
    j = skeleton(60)
    c = np.ones((60, 17), np.float32)
    truth = j.copy()
    j[10:13, 3] = np.nan            # 3 frames: filled
    j[20:45, 12] = np.nan           # 25 frames (> 0.25 s at 30 fps): flagged, left NaN
    j[0:2, 5] = np.nan              # at the start: held
    f, fc, rep = M.fill_gaps(j, c, 30, max_gap_s=0.25, name="traj-x")
    np.testing.assert_allclose(f[10:13, 3], truth[10:13, 3], atol=1e-4)   # linear truth, linear fill
    assert np.isfinite(f[0:2, 5]).all()
    assert np.isnan(f[20:45, 12]).all() and (fc[20:45, 12] == 0).all()
    assert 0 < fc[11, 3] < 1
    kinds = {(r["kind"], r["joint"]) for r in rep}
    assert ("long_gap", "l_elbow") in kinds and ("gap_filled", "r_ankle") in kinds
    assert all(r["traj"] == "traj-x" for r in rep)


def test_bone_check_reports_implausible():
    j = skeleton(30)
    assert M.check_bones(j, "ok") == []
    bad = j.copy()
    bad[:, M.J["r_knee"]] += np.array([0, 0, 0.8])   # thigh/shank lengths become absurd
    rep = M.check_bones(bad, "traj-bad")
    assert rep and rep[0]["traj"] == "traj-bad" and "r_knee-r_ankle" in {r["bone"] for r in rep}
    with pytest.raises(M.MotionError, match="traj-bad"):
        M.check_bones(bad, "traj-bad", raise_error=True)


def test_frames_and_floor():
    j = skeleton(10)
    y_up = np.stack([j[..., 0], j[..., 2], -j[..., 1]], axis=-1)
    np.testing.assert_allclose(M.y_up_to_z_up(y_up), j, atol=1e-6)
    lifted = j + np.array([0, 0, 0.3], np.float32)
    np.testing.assert_allclose(M.align_floor(lifted, ankle_height=0.08), j, atol=1e-5)
