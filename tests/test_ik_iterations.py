"""physics.ik_iters / ik_iters_first: the retargeting IK's iteration counts are config fields, so the
contacts stage's key follows them and the labeller uses them."""
import numpy as np
import pytest

from pharl_lib.config import ConfigError, load_config
from pharl_lib.motion import validate_motion
from pharl_lib.physics import labeller as S
from synthetic_fall import synthetic_fall


def test_the_iterations_key_the_contacts_stage_and_are_checked():
    cfg = load_config("smoke")
    assert (cfg.physics.ik_iters, cfg.physics.ik_iters_first) == (12, 60)
    fewer = load_config("smoke", {"physics": {"ik_iters": 6}})
    assert fewer.section_hash("physics") != cfg.section_hash("physics")
    # at their defaults (the iterations before they were fields) they key nothing, so the `paper` profile's
    # and the studies' stages keep the keys they had before the fields existed
    import dataclasses
    from pharl_lib.config import hashed_fields
    assert not {"ik_iters", "ik_iters_first"} & set(hashed_fields(dataclasses.asdict(cfg.physics)))
    assert hashed_fields(dataclasses.asdict(fewer.physics))["ik_iters"] == 6
    for field, bad in (("ik_iters", 0), ("ik_iters_first", 2.5)):
        with pytest.raises(ConfigError, match=field):
            load_config("smoke", {"physics": {field: bad}})


def test_the_labeller_retargets_with_the_configured_iterations(monkeypatch):
    f = synthetic_fall(direction="backward", duration_s=2.0)
    m = validate_motion(f["joints"], np.ones(f["joints"].shape[:2]), f["fps"], "test", name="f")
    seen = []
    real = S.RT.fit_joints

    def spy(model, joints, conf=None, iters_first=60, iters=12, **kw):
        seen.append((iters_first, iters))
        return real(model, joints, conf, iters_first=iters_first, iters=iters, **kw)

    monkeypatch.setattr(S.RT, "fit_joints", spy)
    cfg = load_config("smoke", {"physics": {"workers": 1, "ik_iters": 3, "ik_iters_first": 7, "horizon_s": 0.0}})
    out = S.label_trajectory_contacts(m, [(0, 30), (30, 60)], cfg, traj_id="f")
    assert seen == [(7, 3)]
    assert np.isfinite(out["meta"]["fit_error_mean_m"])
