"""The pose reference (pharl_lib/pipeline/pose_geometry.py): features of the motion the labeller sees, per
window, on motion files written by the motion stage's own writer; the small model; the reference scored by
the evaluation protocol on the smoke run's worlds."""
import numpy as np
import pandas as pd
import pytest

from pharl_lib.motion import J, save_motion
from pharl_lib.pipeline import pose_geometry as PR

FPS = 20.0


def _body(pelvis_z: float, lying: bool) -> np.ndarray:
    """One frame of 17 joints (m): standing upright, or lying along x with every joint near the floor."""
    j = np.zeros((17, 3))
    up = {"pelvis": 0.95, "r_hip": 0.9, "l_hip": 0.9, "r_knee": 0.5, "l_knee": 0.5, "r_ankle": 0.08,
          "l_ankle": 0.08, "spine": 1.15, "thorax": 1.35, "neck": 1.5, "head": 1.7, "l_shoulder": 1.4,
          "r_shoulder": 1.4, "l_elbow": 1.15, "r_elbow": 1.15, "l_wrist": 0.9, "r_wrist": 0.9}
    for name, z in up.items():
        if lying:
            j[J[name]] = [z - 0.95, 0.0, 0.1]              # the height becomes the position along the floor
        else:
            j[J[name]] = [0.0, 0.0, z - 0.95 + pelvis_z]
    return j


def _fall(T: int = 60) -> np.ndarray:
    """(T, 17, 3): 1 s standing, 1 s falling (blend), 1 s lying."""
    stand, lie = _body(0.95, False), _body(0.1, True)
    a = np.clip((np.arange(T) - 20) / 20.0, 0, 1)[:, None, None]
    return (1 - a) * stand + a * lie


def test_the_features_see_a_person_stand_fall_and_lie(tmp_path):
    from pharl_lib.motion import load_motion

    joints = _fall()
    conf = np.ones(joints.shape[:2])
    conf[45:47, J["head"]] = 0                               # two dropped frames: the features skip them
    joints[45:47, J["head"]] = np.nan
    m = load_motion(save_motion(tmp_path / "t.npz", joints.astype(np.float32), conf, FPS, "test"))
    f = dict(zip(PR.POSE_FEATURES, PR.window_pose_features(m.joints, m.fps, [0, 20, 40], [20, 40, 60]).T))
    stand, fall, lie = 0, 1, 2
    assert f["head_z_min"][stand] == pytest.approx(1.7, abs=1e-5) and f["head_z_min"][lie] == pytest.approx(0.1, abs=1e-5)
    assert f["trunk_tilt_max"][stand] < 1 and f["trunk_tilt_mean"][lie] > 89
    assert f["head_vz_min"][fall] < -1.0 < f["head_vz_min"][stand] and f["head_dz"][fall] < -1.0
    assert f["height_extent_mean"][stand] > 1.5 > 0.1 >= f["height_extent_mean"][lie] - 1e-6
    assert f["width_extent_max"][lie] > 1.5 > f["width_extent_max"][stand]
    out = PR.window_pose_features(m.joints, m.fps, [70, 59], [80, 60])      # past the motion; one frame
    assert np.isnan(out[0]).all() and np.isnan(out[1][PR.POSE_FEATURES.index("head_vz_min")])
    assert out[1][PR.POSE_FEATURES.index("head_z_min")] == pytest.approx(0.1, abs=1e-5)


def test_pose_features_read_the_motion_stage_folder_and_leave_missing_trajectories_nan(tmp_path, monkeypatch):
    save_motion(tmp_path / "a.npz", _fall().astype(np.float32), np.ones((60, 17)), FPS, "test")
    monkeypatch.setattr(PR, "motion_dir", lambda cfg, index: tmp_path)
    lab = pd.DataFrame({"traj_id": ["a", "a", "b"], "t0": [0, 40, 0], "t1": [20, 60, 20]})
    x = PR.pose_features(None, lab, index=pd.DataFrame())
    assert x.shape == (3, len(PR.POSE_FEATURES)) and np.isfinite(x[:2]).all() and np.isnan(x[2]).all()
    plain = PR.window_pose_features(_fall(), FPS, [0, 40], [20, 60])
    np.testing.assert_allclose(x[:2], plain, atol=1e-5)


def _toy(n=300, seed=0):
    g = np.random.default_rng(seed)
    y = g.integers(0, 3, n)
    x = np.c_[y + 0.3 * g.standard_normal(n), g.standard_normal((n, 3))]          # one informative feature
    split = np.where(np.arange(n) % 5 == 0, "val", "train")
    return x, y, split == "train", split == "val"


def test_the_model_orders_the_classes_is_seeded_and_stops_at_the_least_validation_loss():
    from scipy.stats import spearmanr

    x, y, tr, va = _toy()
    embed, info = PR.fit_pose_model(x, y, tr, va, seed=0, steps=150)
    z = embed(x)
    assert z.shape == (len(y), 3)
    assert spearmanr(z[:, 2] - z[:, 0], y).statistic > 0.8              # Head logit over Supported's
    again, info2 = PR.fit_pose_model(x, y, tr, va, seed=0, steps=150)
    np.testing.assert_array_equal(again(x), z)
    other, _ = PR.fit_pose_model(x, y, tr, va, seed=1, steps=150)
    assert not np.array_equal(other(x), z)
    assert 1 <= info["best_step"] <= 150 and info == info2
    short, info_short = PR.fit_pose_model(x, y, tr, va, seed=0, steps=info["best_step"])
    np.testing.assert_allclose(short(x), z, rtol=1e-6)                   # the chosen step's weights


def test_the_pose_reference_on_the_smoke_worlds(smoke_run):
    res = PR.pose_reference(smoke_run.cfg)
    assert set(res) == {"union", "gt_union"} and set(res["union"]) == {"world", "test"}
    r = res["union"]["world"]
    assert "spearman_rho" in r["metrics"] and "scores" not in r
    assert r["reference"]["train_label"] == "union" and r["reference"]["features"] == list(PR.POSE_FEATURES)
    assert PR.pose_reference(smoke_run.cfg)["union"]["world"]["metrics"] == r["metrics"]          # deterministic
