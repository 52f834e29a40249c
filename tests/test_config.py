import pytest

from pharl_lib.config import ConfigError, load_config
from pharl_lib import seeding


def test_profiles_resolve_and_differ(monkeypatch):
    monkeypatch.delenv("PHARL_PROFILE", raising=False)
    smoke, cpu, paper = (load_config(p) for p in ("smoke", "cpu", "paper"))
    assert sum(map(sum, smoke.simfall.counts.values())) < sum(map(sum, cpu.simfall.counts.values()))
    # the paper profile reproduces Table 1's counts
    assert paper.simfall.counts == {"caucafall": [50, 50], "gmdcsa24": [79, 81], "le2i": [130, 60], "urfd": [60, 40]}
    assert paper.train.width_mult == 1.0 and paper.train.epochs == 100


def test_env_override(monkeypatch):
    monkeypatch.setenv("PHARL_PROFILE", "smoke")
    assert load_config("paper").profile == "smoke"


def test_bad_values_name_the_field(monkeypatch):
    monkeypatch.delenv("PHARL_PROFILE", raising=False)
    with pytest.raises(ConfigError, match="windows.length_s"):
        load_config("smoke", {"windows": {"length_s": -1.0}})
    with pytest.raises(ConfigError, match="physics.boundary_velocity"):
        load_config("smoke", {"physics": {"boundary_velocity": "sideways"}})
    with pytest.raises(ConfigError, match="evaluation.features"):
        load_config("smoke", {"evaluation": {"features": "p"}})
    with pytest.raises(ConfigError, match="train.nonexistent"):
        load_config("smoke", {"train": {"nonexistent": 1}})
    with pytest.raises(ConfigError, match="profile"):
        load_config("huge")
    with pytest.raises(ConfigError, match="train.epochs"):
        load_config("smoke", {"train": {"epochs": "many"}})


def test_section_hash_tracks_only_its_sections(monkeypatch):
    monkeypatch.delenv("PHARL_PROFILE", raising=False)
    a = load_config("smoke")
    b = load_config("smoke", {"train": {"epochs": 5}})
    assert a.section_hash("simfall") == b.section_hash("simfall")
    assert a.section_hash("train") != b.section_hash("train")


def test_seeding_is_keyed_and_repeatable():
    assert seeding.rng(0, "a").random() == seeding.rng(0, "a").random()
    assert seeding.rng(0, "a").random() != seeding.rng(0, "b").random()
    assert seeding.derive_seed(1, "x") == seeding.derive_seed(1, "x")


def test_worker_count_does_not_change_stage_keys(monkeypatch):
    monkeypatch.delenv("PHARL_PROFILE", raising=False)
    a = load_config("smoke")
    b = load_config("smoke", {"simfall": {"workers": 1}, "physics": {"workers": 1}})
    assert a.section_hash("simfall", "physics") == b.section_hash("simfall", "physics")


def test_the_studies_set_the_cpu_profile(monkeypatch):
    """The `cpu` profile's input came from the lever study and its training world and schedule from the
    learning study: the lever study's CPU variant sees exactly the `cpu` profile's inputs, the learning study's
    physics-anchors row (lambda_phys 25) with the last epoch's weights trains exactly what the `cpu` profile trains (only the world they
    are scored on differs), and each study's starting point keeps the keys it was run under. Its labelling
    came later, from the label study (docs/pose.md §8): both training studies keep the labelling they were
    measured with (levers.STUDY_LABELLING), which is the `cpu` profile's but for those physics settings."""
    from pharl_lib.studies import learning, levers

    monkeypatch.delenv("PHARL_PROFILE", raising=False)
    cpu, row = load_config("cpu"), levers.variant_config(levers.CPU)
    cpu_then = load_config("cpu", levers.STUDY_LABELLING)
    assert cpu.section_hash("physics") != cpu_then.section_hash("physics")
    for section in ("windows", "clips", "motion", "physics"):
        assert cpu_then.section_hash(section) == row.section_hash(section), section
    chosen = learning.row_config(levers.deep_merge(learning.ANCHORS, {"train": {"checkpoint": "last_epoch"}}))
    for section in ("simfall", "windows", "clips", "motion", "physics", "train"):
        assert cpu_then.section_hash(section) == chosen.section_hash(section), section
    assert row.eval_world.seed == chosen.eval_world.seed == levers.SELECTION_WORLD_SEED != cpu.eval_world.seed
    assert sum(map(sum, row.simfall.counts.values())) == 140
    base = levers.variant_config({})
    assert (base.train.augment, base.windows.fps, base.train.epochs) == ("default", 8.0, 10)
