"""physics.pd_gain_scale: the labeller's PD gains as a config field (the label study's ceiling lever)."""
import dataclasses

import numpy as np
import pytest

from pharl_lib.config import ConfigError, hashed_fields, load_config
from pharl_lib.motion import validate_motion
from pharl_lib.physics import labeller as S
from pharl_lib.physics import rollout as R
from synthetic_fall import synthetic_fall


def test_the_scale_keys_the_contacts_stage_only_away_from_its_default():
    cfg = load_config("smoke")
    assert cfg.physics.pd_gain_scale == 1.0
    assert "pd_gain_scale" not in hashed_fields(dataclasses.asdict(cfg.physics))
    stiff = load_config("smoke", {"physics": {"pd_gain_scale": 2.0}})
    assert stiff.section_hash("physics") != cfg.section_hash("physics")
    for bad in (0.0, -1.0):
        with pytest.raises(ConfigError, match="physics.pd_gain_scale"):
            load_config("smoke", {"physics": {"pd_gain_scale": bad}})


def test_the_scale_multiplies_every_actuator_gain_and_the_perturbed_runs_keep_it():
    cfg = load_config("smoke", {"physics": {"pd_gain_scale": 2.0}})
    base = R.params_from_cfg(cfg.physics)
    assert base.gain_scale == 2.0
    _, m1 = R.build_model(1.7, 70.0, "male", R.params_from_cfg(load_config("smoke").physics), True)
    _, m2 = R.build_model(1.7, 70.0, "male", base, True)
    np.testing.assert_allclose(m2.actuator_gainprm[:, 0], 2 * m1.actuator_gainprm[:, 0])
    np.testing.assert_allclose(m2.actuator_biasprm[:, 1:3], 2 * m1.actuator_biasprm[:, 1:3])
    one = R.perturbed_params(R.replace(base, gain_scale=1.0), 1, 0, "t")
    two = R.perturbed_params(base, 1, 0, "t")
    assert two.gain_scale == pytest.approx(2 * one.gain_scale)
    assert (two.mass_scale, two.friction) == (one.mass_scale, one.friction)


def test_the_labeller_simulates_with_the_configured_gains():
    f = synthetic_fall(direction="backward", duration_s=2.0)
    m = validate_motion(f["joints"], np.ones(f["joints"].shape[:2]), f["fps"], "test", name="f")
    out = {}
    for g in (1.0, 4.0):
        cfg = load_config("smoke", {"physics": {"workers": 1, "horizon_s": 0.0, "pd_gain_scale": g}})
        out[g] = S.label_trajectory_contacts(m, [(0, 30), (30, 60)], cfg, traj_id="f")
        assert out[g]["meta"]["runs"][0]["gain_scale"] == g
    # the stiffer body is a different simulation: its contact records differ
    key = lambda o: [(r["body"], round(r["t_start"], 3), round(r["impulse"], 3)) for r in o["records"]]  # noqa: E731
    assert key(out[1.0]) != key(out[4.0])
