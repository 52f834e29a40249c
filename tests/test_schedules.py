"""Table 2's two schedules: each method's chosen cell, read from the table the tuning study writes, applied to
a config, declared in the freeze file as a variant whose hash is that config's, and turned into training jobs."""
import numpy as np
import pandas as pd
import pytest

from pharl_lib import __main__ as cli
from pharl_lib.config import ConfigError, load_config, with_overrides
from pharl_lib.pipeline import schedules, seal
from pharl_lib.studies import tuning


@pytest.fixture
def chosen_table(tmp_path, monkeypatch):
    """figures/04_tuning_chosen.csv as the tuning study writes it, from a small grid of the cpu profile: vanilla
    best at lr 1e-4 x 6 epochs, bt at its D 512 variant, pharl at the shared schedule, cd without a complete cell."""
    own = tuning.BASE_VARIANT
    rows = [("vanilla", own, 1e-4, 6, s, "done", 0.3) for s in (0, 1)] + \
           [("vanilla", own, 1e-3, 2, s, "done", 0.1) for s in (0, 1)] + \
           [("bt", "D 512", 1e-3, 2, s, "done", 0.2) for s in (0, 1)] + [("bt", own, 1e-3, 2, 0, "done", 0.1)] + \
           [("pharl", own, 1e-3, 2, s, "done", 0.4) for s in (0, 1)] + [("cd", own, 1e-4, 2, 0, "failed", np.nan)]
    grid = pd.DataFrame([dict(zip(["method", "variant", "lr", "epochs", "seed", "status", "rho"], r)) for r in rows],
                        columns=tuning.GRID_COLUMNS)
    monkeypatch.setenv("PHARL_FIGURES", str(tmp_path / "figures"))
    monkeypatch.setenv("PHARL_FREEZE", str(tmp_path / "freeze"))
    monkeypatch.delenv("PHARL_PROFILE", raising=False)
    tuning.write_tables(grid, out_dir=tmp_path / "figures", profile="cpu")
    return tmp_path / "figures" / schedules.CHOSEN_TABLE


def test_chosen_cells_are_read_for_their_profile_only(chosen_table):
    got = schedules.chosen_overrides(profile="cpu")
    assert got == {"vanilla": {"train": {"lr": 1e-4, "epochs": 6}}, "bt": {"train": {"lr": 1e-3, "epochs": 2, "bt_dim": 512}},
                   "pharl": {"train": {"lr": 1e-3, "epochs": 2}}}
    assert schedules.chosen_overrides(profile="smoke") == {}              # chosen on cpu: nothing for smoke
    t = pd.read_csv(chosen_table, keep_default_na=False)
    t.loc[t.method == "vanilla", "overrides"] = '{"simfall": {"seed": 5}}'
    with pytest.raises(ValueError, match=r"row \d \(vanilla\): a cell overrides train settings only"):
        schedules.chosen_overrides(t)
    with pytest.raises(ValueError, match="nothing.csv: no chosen-cell table"):
        schedules.chosen_overrides(chosen_table.parent / "nothing.csv")


def test_at_best_moves_only_the_cells_settings():
    cpu = load_config("cpu")
    chosen = {"vanilla": {"train": {"lr": 1e-4, "epochs": 6}}}
    best = schedules.at_best(cpu, "vanilla", chosen)
    assert (best.train.lr, best.train.epochs, cpu.train.lr, cpu.train.epochs) == (1e-4, 6, 1e-3, 2)
    assert all(best.section_hash(s) == cpu.section_hash(s) for s in ("simfall", "data", "clips", "physics", "eval_world"))
    assert schedules.at_best(cpu, "pharl", chosen) is cpu
    with pytest.raises(ConfigError, match="train.lr"):
        with_overrides(cpu, {"train": {"lr": -1.0}})
    assert schedules.variant_sets({"train": {"lr": 1e-4, "epochs": 6}}) == ["train.epochs=6", "train.lr=0.0001"]


def test_freeze_at_best_declares_every_chosen_cell_and_the_seal_admits_exactly_those(chosen_table, capsys):
    assert cli.main(["freeze", "--profile", "cpu", "--at-best", "--reason", "tuned cells"]) == 0
    d = seal.current_declaration()
    cpu = load_config("cpu")
    chosen = schedules.chosen_overrides(profile="cpu")
    for m in chosen:                                        # pharl's cell is the profile's own: no variant
        seal.check_seal(schedules.at_best(cpu, m, chosen))
    assert len(d.variants) == 2
    with pytest.raises(seal.SealRefused):
        seal.check_seal(with_overrides(cpu, {"train": {"lr": 1e-4, "epochs": 2}}))


def test_best_jobs_train_the_chosen_cells_and_skip_what_the_shared_jobs_train(chosen_table):
    cpu = load_config("cpu")
    jobs = cli.job_configs(cpu, cli.train_jobs("pharl,vanilla,bt,cd", "0", schedule="shared,best"))
    assert [(m, s) for m, s, _ in jobs] == [("pharl", 0), ("vanilla", 0), ("bt", 0), ("cd", 0), ("vanilla", 0), ("bt", 0)]
    assert all(c is cpu for _, _, c in jobs[:4])
    assert (jobs[4][2].train.lr, jobs[4][2].train.epochs, jobs[5][2].train.bt_dim) == (1e-4, 6, 512)
    assert cli.job_configs(load_config("smoke"), cli.train_jobs("vanilla", "0", schedule="best")) == []


def test_a_figures_folder_without_the_chosen_table_reads_the_committed_one(chosen_table, tmp_path, monkeypatch):
    """A notebook re-run into a scratch figures folder (make identical) still finds the committed cells; a folder
    the tuning study wrote into reads its own."""
    assert schedules.chosen_path() == chosen_table
    monkeypatch.setenv("PHARL_FIGURES", str(tmp_path / "scratch"))
    assert schedules.chosen_path() == schedules.paths.REPO / "figures" / schedules.CHOSEN_TABLE
