"""physics.head_clearance_m: head contacts the input motion contradicts are dropped; off by default, and
keyed like every physics setting."""

import numpy as np
import pandas as pd
import pytest

from pharl_lib.config import ConfigError, load_config
from pharl_lib.motion import J
from pharl_lib.physics import labels as L
from pharl_lib.physics.labeller import annotate_head_clearance

FPS = 10.0


def _joints(head_z):
    """(T, 17, 3) joints at 1 m, the head joint at ``head_z`` (T,)."""
    j = np.ones((len(head_z), 17, 3), np.float32)
    j[:, J["head"], 2] = head_z
    return j


def _records():
    head = {"source": "window", "boundary_frame": None, "group": "head", "body": "head", "t_start": 1.0,
            "t_end": 1.1, "impulse": 30.0, "impact_impulse": 30.0, "approach_speed": 2.0, "peak_force": 900.0}
    trunk = dict(head, group="trunk", body="thorax", impulse=80.0, impact_impulse=80.0)
    late = dict(head, source="continuation", boundary_frame=20, t_start=2.2, t_end=2.3)   # past the video
    return [head, trunk, late]


def _window():
    return pd.DataFrame({"window_id": ["w0"], "traj_id": ["t"], "t0": [5], "t1": [15], "start_s": [0.5],
                         "end_s": [1.5], "fall": [True]})


def test_annotation_takes_the_lowest_head_near_the_contact():
    z = np.full(20, 0.6)
    z[9] = 0.04                                          # the head reaches the floor 0.1 s before t_start
    z[14] = 0.0                                          # ... and later, out of reach of the record
    recs = annotate_head_clearance(_records(), _joints(z), FPS, floor_shift=-0.05)
    assert recs[0]["ref_head_z"] == pytest.approx(0.04 + 0.05)   # the floor shift raised the reference
    assert "ref_head_z" not in recs[1]                    # only head records
    assert np.isnan(recs[2]["ref_head_z"])                # no frame of the video: unknown
    recs = annotate_head_clearance(_records(), _joints(z), FPS, tol_s=0.0)
    assert recs[0]["ref_head_z"] == pytest.approx(0.6)


@pytest.mark.parametrize("head_z, clearance, label", [(0.6, None, 2), (0.6, 0.25, 1), (0.05, 0.25, 2)])
def test_labels_drop_the_heads_the_motion_contradicts(head_z, clearance, label):
    recs = annotate_head_clearance(_records(), _joints(np.full(20, head_z)), FPS)
    lab = L.window_labels(_window(), {"t": recs}, head_clearance=clearance)
    assert lab.union.iloc[0] == label and lab.window.iloc[0] == label
    assert L.label_window(recs, 0.5, 1.5, 15, head_clearance=clearance) == label


def test_records_without_annotation_are_kept():
    lab = L.window_labels(_window(), {"t": _records()}, head_clearance=0.25)
    assert lab.union.iloc[0] == 2


def test_the_setting_is_off_by_default_and_keys_the_labeller():
    cfg = load_config("paper")
    assert cfg.physics.head_clearance_m == 0.0 and load_config("smoke").physics.head_clearance_m == 0.0
    assert load_config("cpu").physics.head_clearance_m == 0.2      # the label study's choice (docs/pose.md §7)
    on = load_config("paper", {"physics": {"head_clearance_m": 0.25}})
    assert on.section_hash("physics") != cfg.section_hash("physics")
    with pytest.raises(ConfigError, match="head_clearance_m"):
        load_config("cpu", {"physics": {"head_clearance_m": -0.1}})


def test_a_run_and_a_world_with_other_clearances_are_not_compared():
    from pharl_lib.pipeline.evaluation_world import check_eval_world, eval_world_config

    cfg = load_config("cpu")
    check_eval_world(cfg, eval_world_config(cfg))
    with pytest.raises(Exception, match="head_clearance_m"):
        check_eval_world(cfg, eval_world_config(load_config("cpu", {"physics": {"head_clearance_m": 0.25}})))


def test_the_contacts_stage_annotates_only_when_on():
    from pharl_lib.motion import validate_motion
    from pharl_lib.physics.labeller import label_trajectory_contacts
    from synthetic_fall import synthetic_fall

    f = synthetic_fall(direction="backward", duration_s=3.0)
    m = validate_motion(f["joints"], np.ones(f["joints"].shape[:2]), f["fps"], "test", name="f")
    bounds = [(0, 30), (30, 60), (60, 90)]
    off = label_trajectory_contacts(m, bounds, load_config("smoke", {"physics": {"workers": 1}}), traj_id="f")
    on_cfg = load_config("smoke", {"physics": {"workers": 1, "head_clearance_m": 0.25}})
    on = label_trajectory_contacts(m, bounds, on_cfg, traj_id="f")
    assert not any("ref_head_z" in r for r in off["records"]) and "head_clearance_m" not in off["meta"]
    heads = [r for r in on["records"] if r["group"] == "head"]
    assert heads and all(r["ref_head_z"] < 0.25 for r in heads if r["source"] == "window")   # a real head strike
    assert on["meta"]["head_clearance_m"] == 0.25
    strip = [{k: v for k, v in r.items() if k != "ref_head_z"} for r in on["records"]]
    assert strip == off["records"]                        # the simulation itself is unchanged
