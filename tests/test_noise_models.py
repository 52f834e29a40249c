"""The noise model's BlazePose-like components (pharl_lib/motion.py): off by default without changing a draw
of the default model, and each doing what it says."""
import numpy as np
import pytest

from pharl_lib import motion as M
from pharl_lib.config import ConfigError, load_config
from pharl_lib.motion import NOISE_DEFAULTS, NOISE_MODELS, add_estimator_noise

PELVIS = M.H36M_JOINTS.index("pelvis")


def _fall(T=120):
    """A skeleton standing for the first half, then lying 1 m away (pelvis at 0.15 m)."""
    rng = np.random.default_rng(0)
    j = rng.normal(0.0, 0.2, (T, 17, 3)) + np.array([0.0, 0.0, 1.0])
    j[T // 2:] = rng.normal(0.0, 0.05, (T - T // 2, 17, 3)) + np.array([1.0, 0.0, 0.15])
    return j


def test_the_default_model_has_the_components_off_and_another_model_keys_the_motion_stage():
    # (that the default model's output did not change with the new components was checked against the
    # previous code, 20 motions bit-identical; its draws come first, the components draw from their own stream)
    j = _fall()
    a = add_estimator_noise(j, 30.0, np.array([4.0, 0.0, 1.5]), 1.0, 3, ("t",), params=NOISE_MODELS["default"])
    b = add_estimator_noise(j, 30.0, np.array([4.0, 0.0, 1.5]), 1.0, 3, ("t",), params={"down_drop_p": 0.0})
    assert all(np.array_equal(x, y, equal_nan=True) for x, y in zip(a, b))
    assert NOISE_DEFAULTS["down_drop_p"] == 0 and NOISE_DEFAULTS["tilt_sd_deg"] == 0
    cpu = load_config("cpu")
    assert cpu.motion.noise_model == "default"
    # the default value is left out of the key (config.HASHED_UNLESS_DEFAULT): the stage keys did not move
    import dataclasses
    from pharl_lib.config import hashed_fields
    assert "noise_model" not in hashed_fields(dataclasses.asdict(cpu.motion))
    other = load_config("cpu", {"motion": {"noise_model": "blazepose"}})
    assert hashed_fields(dataclasses.asdict(other.motion))["noise_model"] == "blazepose"
    assert other.section_hash("motion") != cpu.section_hash("motion")
    with pytest.raises(ConfigError, match="motion.noise_model"):
        load_config("cpu", {"motion": {"noise_model": "openpose"}})


def test_frames_are_lost_only_while_the_body_is_down():
    j = _fall()
    cam = np.array([4.0, 0.0, 1.5])
    base, _ = add_estimator_noise(j, 30.0, cam, 1.0, 0, ("t",))
    lost, conf = add_estimator_noise(j, 30.0, cam, 1.0, 0, ("t",), params={"down_drop_p": 0.6})
    newly = np.isnan(lost).all(axis=(1, 2)) & ~np.isnan(base).all(axis=(1, 2))
    down = j[:, PELVIS, 2] < NOISE_DEFAULTS["down_height_m"]
    assert newly.sum() > 10
    burst = NOISE_DEFAULTS["drop_burst"][1]
    assert not newly[: int(np.argmax(down))].any()                  # no new loss before the body is down
    assert (conf[newly] == 0).all()
    # where nothing new was dropped, the joints are exactly the default model's
    keep = ~np.isnan(lost).all(axis=(1, 2))
    assert np.array_equal(lost[keep], base[keep], equal_nan=True)
    assert burst >= 1


def test_the_tilt_moves_heights_in_proportion_to_the_distance_from_the_first_root():
    j = _fall()
    cam = np.array([4.0, 0.0, 1.5])
    base, _ = add_estimator_noise(j, 30.0, cam, 1.0, 0, ("t",))
    tilted, _ = add_estimator_noise(j, 30.0, cam, 1.0, 0, ("t",), params={"tilt_sd_deg": 20.0})
    ok = np.isfinite(base).all(-1) & np.isfinite(tilted).all(-1)
    dz = np.abs(tilted[..., 2] - base[..., 2])[ok]
    dist = np.linalg.norm(base[..., :2] - j[0, PELVIS, :2], axis=-1)[ok]
    near, far = dz[dist < 0.3], dz[dist > 0.8]
    assert far.mean() > 3 * near.mean() and far.mean() > 0.01
    # a rotation: distances between joints of one frame are kept
    f = 100
    d0 = np.linalg.norm(base[f, 0] - base[f, 8])
    d1 = np.linalg.norm(tilted[f, 0] - tilted[f, 8])
    assert d1 == pytest.approx(d0, rel=1e-5)
