"""``--set section.field=value``: typed, repeatable, validated by ConfigError with the allowed names."""
import pandas as pd
import pytest

from pharl_lib import __main__ as cli
from pharl_lib.config import ConfigError, load_config, parse_set


@pytest.fixture(autouse=True)
def _no_profile_env(monkeypatch):
    monkeypatch.delenv("PHARL_PROFILE", raising=False)


def test_values_take_the_fields_types():
    cfg = load_config("smoke", sets=["train.epochs=3", "train.lr=3e-4", "data.datasets=simfall,le2i",
                                     "train.seeds=[4, 5]", "physics.boundary_velocity=zero",
                                     "simfall.counts.le2i=[3, 1]", "data.roots.le2i=/data/le2i"])
    assert cfg.train.epochs == 3 and isinstance(cfg.train.epochs, int)
    assert cfg.train.lr == 3e-4 and isinstance(cfg.train.lr, float)
    assert cfg.data.datasets == ["simfall", "le2i"]
    assert cfg.train.seeds == [4, 5]
    assert cfg.physics.boundary_velocity == "zero"
    assert cfg.simfall.counts["le2i"] == [3, 1]
    assert cfg.simfall.counts["urfd"] == load_config("smoke").simfall.counts["urfd"]   # one entry changed
    assert cfg.data.roots["le2i"] == "/data/le2i"


def test_later_sets_win_and_defaults_stay():
    cfg = load_config("smoke", sets=["train.epochs=3", "train.epochs=4"])
    assert cfg.train.epochs == 4 and cfg.train.batch_size == load_config("smoke").train.batch_size


def test_bool_values():
    from pharl_lib.config.sets import _parse_value

    assert _parse_value("yes", False, "x.y", "x.y=yes") is True
    assert _parse_value("0", True, "x.y", "x.y=0") is False
    with pytest.raises(ConfigError, match="x.y.*true or false"):
        _parse_value("maybe", True, "x.y", "x.y=maybe")


@pytest.mark.parametrize("item, words", [
    ("trian.epochs=3", ["unknown config section 'trian'", "simfall, data, windows", "evaluation"]),
    ("train.epoch=3", ["unknown config field 'train.epoch'", "epochs", "label_mode"]),
    ("train.epochs=abc", ["train.epochs", "expected an integer", "'abc'"]),
    ("train.lr=fast", ["train.lr", "expected a number"]),
    ("simfall.counts.le2i=many", ["simfall.counts.le2i", "expected JSON like"]),
    ("simfall.counts.mars=[1, 1]", ["simfall.counts", "caucafall"]),
    ("train.label_mode=severity", ["train.label_mode", "'union', 'window', 'continuation', 'trajectory'"]),
    ("physics.boundary_velocity=sideways", ["physics.boundary_velocity", "'zero'", "'finite-difference'"]),
    ("train.seeds=a,b", ["train.seeds", "integers"]),
    ("train.epochs", ["section.field=value"]),
    ("epochs=3", ["section.field=value", "sections: simfall"]),
    ("train.epochs.x=3", ["train.epochs", "not a dict"]),
])
def test_bad_sets_name_the_field_and_the_allowed_values(item, words):
    with pytest.raises(ConfigError) as e:
        load_config("smoke", sets=[item])
    for w in words:
        assert w in str(e.value), (w, str(e.value))


def test_unknown_override_dict_lists_allowed_fields():
    with pytest.raises(ConfigError, match="fields of train: .*epochs"):
        load_config("smoke", {"train": {"nonexistent": 1}})
    with pytest.raises(ConfigError, match="sections: simfall"):
        load_config("smoke", {"nonsense": {}})


def test_parse_set_returns_path_and_value():
    assert parse_set("windows.stride_s=0.25") == (("windows", "stride_s"), 0.25)


def test_command_line_applies_every_set(monkeypatch, capsys):
    seen = {}

    def fake_benchmark(cfg):
        seen["cfg"] = cfg
        return pd.DataFrame({"dataset": ["simfall"], "split": ["train"]})

    monkeypatch.setattr(cli.pipeline, "benchmark", fake_benchmark)
    rc = cli.main(["benchmark", "--profile", "smoke", "--set", "train.epochs=3", "--set", "simfall.seed=5"])
    assert rc == 0
    assert seen["cfg"].train.epochs == 3 and seen["cfg"].simfall.seed == 5


def test_command_line_rejects_a_bad_set_before_running(monkeypatch, capsys):
    monkeypatch.setattr(cli.pipeline, "benchmark", lambda cfg: pytest.fail("stage ran"))
    rc = cli.main(["benchmark", "--profile", "smoke", "--set", "train.epoch=3"])
    err = capsys.readouterr().err
    assert rc == 2 and "train.epoch" in err and "epochs" in err and len(err.strip().splitlines()) == 1


def test_train_batches_split_into_parts_that_cover_every_job_once():
    parts = [cli.train_jobs("pharl,vanilla,bt", "0,1,2", f"{k}/2") for k in range(2)]
    assert sorted(parts[0] + parts[1]) == sorted((m, s, "shared") for m in ("pharl", "vanilla", "bt") for s in (0, 1, 2))
    assert not set(parts[0]) & set(parts[1])
    assert cli.train_jobs("pharl", "0") == [("pharl", 0, "shared")]
    both = cli.train_jobs("pharl,bt", "0", schedule="shared,best")
    assert both == [("pharl", 0, "shared"), ("bt", 0, "shared"), ("pharl", 0, "best"), ("bt", 0, "best")]
    for bad in (("pharl", "x", "0/1"), ("pharl", "0", "2/2"), ("", "0", "0/1"), ("pharl", "0", "0/1", "tuned")):
        with pytest.raises(ValueError):
            cli.train_jobs(*bad)


def test_command_line_trains_every_job_of_its_part(monkeypatch, capsys, smoke_run):
    seen = []
    metrics = smoke_run.metrics              # what pipeline.train returns for a real run (tests/conftest.py)

    def fake_train(cfg, method, seed, progress=True):
        seen.append((method, seed, cfg.train.num_threads))
        return metrics

    monkeypatch.setattr(cli.pipeline, "train", fake_train)
    rc = cli.main(["train", "--profile", "smoke", "--method", "pharl,random", "--seed", "0,1", "--part", "1/2",
                   "--threads", "1", "--device", "cpu"])
    out = capsys.readouterr().out
    assert rc == 0 and seen == [("random", 0, 1), ("random", 1, 1)]
    rho = metrics["best"]["union"]["world"]["metrics"]["spearman_rho"]
    assert out.count(f"world rho {rho:+.3f}") == 2 and out.count(f"{metrics['seconds']['train']:.0f} s") >= 2


def test_command_line_names_an_unknown_method_in_a_batch(monkeypatch, capsys):
    monkeypatch.setattr(cli.pipeline, "train", lambda *a, **k: pytest.fail("trained"))
    rc = cli.main(["train", "--profile", "smoke", "--method", "pharl,nope", "--device", "cpu"])
    err = capsys.readouterr().err
    assert rc == 2 and "'nope'" in err and "pharl" in err
