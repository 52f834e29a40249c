"""The stage keys are the reproducibility contract: each changes exactly when a setting it reads does."""
import json
import subprocess
import sys

import pandas as pd
import pytest

from pharl_lib import pipeline
from pharl_lib.config import load_config

ALL = {"simfall", "benchmark", "motion", "contacts", "labels", "clips", "train", "evaluation"}
INDEX = pd.DataFrame({"traj_id": ["a", "b", "c"], "split": ["train", "val", "test"], "n_frames": [90, 120, 60],
                      "dataset": ["simfall"] * 3})

# (section, field, new value) -> the stages whose key must change (and no other)
CHANGES = [
    ("simfall", "width", 96, {"simfall", "clips", "train", "evaluation"}),
    ("simfall", "duration_s", 5.0, {"simfall", "clips", "train", "evaluation"}),
    ("motion", "noise_level", 0.5, {"motion", "contacts", "labels", "train", "evaluation"}),
    ("physics", "friction", 0.8, {"contacts", "labels", "train", "evaluation"}),
    ("physics", "impulse_threshold", 5.0, {"contacts", "labels", "train", "evaluation"}),
    ("windows", "stride_s", 0.25, {"contacts", "labels", "clips", "train", "evaluation"}),
    ("windows", "fps", 2.0, {"clips", "train", "evaluation"}),          # samples clip frames only
    ("clips", "width", 96, {"clips", "train", "evaluation"}),
    ("clips", "crop", "full", {"clips", "train", "evaluation"}),
    ("train", "epochs", 3, {"train"}),
    ("train", "var_on", "p", {"train"}),
    ("evaluation", "bootstrap", 10, {"evaluation"}),
    ("evaluation", "knn_k", 5, {"evaluation"}),
    ("evaluation", "probe_max_windows", 2000, {"evaluation"}),   # re-scores, never retrains
    ("eval_world", "seed", 7, {"evaluation"}),
]


def _keys(overrides=None, index=INDEX):
    return pipeline.stage_keys(load_config("smoke", overrides), index)


@pytest.mark.parametrize("section,field,value,expected", CHANGES, ids=[f"{c[0]}.{c[1]}" for c in CHANGES])
def test_a_change_reruns_exactly_the_stages_that_read_it(section, field, value, expected):
    base, changed = _keys(), _keys({section: {field: value}})
    assert {k for k in ALL if base[k] != changed[k]} == expected


def test_worker_counts_executors_and_devices_change_no_key():
    assert _keys() == _keys({"simfall": {"workers": 1, "executor": "dask://h:1"},
                             "physics": {"workers": 1, "executor": "dask://h:1"},
                             "train": {"num_threads": 1, "device": "cpu", "amp": False, "channels_last": False}})


def test_another_index_changes_every_stage_built_on_it():
    other = INDEX.assign(n_frames=[90, 121, 60])
    base, changed = _keys(), _keys(index=other)
    assert {k for k in ALL if base[k] != changed[k]} == {"benchmark", "motion", "contacts", "labels", "clips"}


def test_two_builds_give_identical_keys():
    code = ("import json, pandas as pd; from pharl_lib import pipeline; from pharl_lib.config import load_config;"
            f"idx = pd.DataFrame({INDEX.to_dict('list')!r});"
            "print(json.dumps(pipeline.stage_keys(load_config('smoke'), idx)))")
    outs = [subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                           env={"PYTHONHASHSEED": str(h), "PATH": ""}).stdout for h in (1, 2)]
    assert json.loads(outs[0]) == json.loads(outs[1]) == _keys()


def test_a_run_is_refused_on_a_world_built_with_other_settings():
    cfg = load_config("smoke")
    pipeline.check_eval_world(cfg, pipeline.eval_world_config(cfg))                   # its own world: fine
    other = load_config("smoke", {"physics": {"friction": 0.5}})
    with pytest.raises(pipeline.EvalWorldMismatch, match=r"physics\.friction") as e:
        pipeline.check_eval_world(cfg, pipeline.eval_world_config(other))
    assert "settings" in str(e.value) and str(e.value).count("settings") >= 2   # both configurations named


def test_a_setting_a_method_never_reads_does_not_retrain_it():
    a, b = load_config("smoke"), load_config("smoke", {"train": {"var_on": "p"}})
    assert pipeline.run_dir(a, "vanilla", 0) == pipeline.run_dir(b, "vanilla", 0)   # no variance term
    assert pipeline.run_dir(a, "pharl", 0) != pipeline.run_dir(b, "pharl", 0)
