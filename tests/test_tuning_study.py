"""The tuning study: its grid (lr x epochs x seeds per method, Barlow Twins' extra cells) on the `cpu` profile
scored on the selection world, the chosen cell per method and its overrides, and a real smoke-size grid in
which a cell forced to fail is kept with its reason while the others are kept."""
import dataclasses
import json
import shutil

import numpy as np
import pandas as pd
import pytest

from pharl_lib.config import load_config
from pharl_lib.pipeline import eval_dir, eval_world_key, schedules
from pharl_lib.studies import tuning


def test_the_grid_is_every_method_at_every_cell_on_the_selection_world(monkeypatch):
    monkeypatch.delenv("PHARL_PROFILE", raising=False)
    grid = tuning.cells()
    assert set(tuning.METHODS) == {"vanilla", "hnm", "bt", "simsiam", "cd", "mgc", "vanilla-var", "pharl",
                                   "pharl-paper", "supervised"}
    assert len(grid) == len(tuning.METHODS) * 2 * 2 * 2 + len(tuning.BT_VARIANTS) * 2 * len(tuning.BT_VARIANT_EPOCHS) * 2
    assert {(c.lr, c.epochs) for c in grid} == {(1e-4, 2), (1e-4, 6), (1e-3, 2), (1e-3, 6)}
    assert [c.epochs for c in grid] == sorted(c.epochs for c in grid)             # the cheap half first
    cpu = load_config("cpu")
    base = dataclasses.asdict(cpu.train)
    for c in grid:
        cfg = tuning.cell_config(c.overrides())
        assert cfg.eval_world.seed == tuning.SELECTION_WORLD_SEED != cpu.eval_world.seed
        assert cfg.eval_world.counts == cpu.eval_world.counts
        for sec in ("simfall", "data", "windows", "clips", "motion", "physics", "evaluation"):
            assert cfg.section_hash(sec) == cpu.section_hash(sec), sec
        moved = {k for k, v in dataclasses.asdict(cfg.train).items() if v != base[k]}
        allowed = {"lr", "epochs"} | ({"bt_dim", "bt_batch_size", "bt_lambda"} if c.method == "bt" else set())
        assert moved <= allowed, (c.label, moved)
    assert len(tuning.cells(only="bt D 512")) == 2 * len(tuning.BT_VARIANT_EPOCHS) * 2


def _grid(rows):
    return pd.DataFrame([dict(zip(["method", "variant", "lr", "epochs", "seed", "status", "rho", "rho_gt"], r))
                         for r in rows], columns=tuning.GRID_COLUMNS)


def test_the_chosen_cell_has_the_best_mean_rho_and_ties_go_to_the_papers_lr_then_fewer_epochs(tmp_path):
    own = tuning.BASE_VARIANT
    g = _grid([("a", own, 1e-3, 2, 0, "done", 0.30, 0.2), ("a", own, 1e-3, 2, 1, "done", 0.20, 0.1),    # 0.25
               ("a", own, 1e-4, 6, 0, "done", 0.25, 0.2), ("a", own, 1e-4, 6, 1, "done", 0.2502, 0.2),  # tie: 1e-4
               ("a", own, 1e-3, 6, 0, "done", 0.90, 0.9), ("a", own, 1e-3, 6, 1, "failed", np.nan, np.nan),
               ("b", own, 1e-4, 6, 0, "done", 0.4, 0.3), ("b", own, 1e-4, 2, 0, "done", 0.4, 0.3),      # tie: 2 epochs
               ("bt", own, 1e-4, 2, 0, "done", 0.1, 0.1), ("bt", "D 512", 1e-4, 2, 0, "done", 0.2, 0.1),
               ("c", own, 1e-4, 2, 0, "failed", np.nan, np.nan),
               (tuning.REFERENCE, "untrained", np.nan, 0, 0, "done", 0.95, 0.9)])
    ch = tuning.choose(g).set_index("method")
    assert (ch.loc["a", "lr"], ch.loc["a", "epochs"]) == (1e-4, 6)            # the incomplete 0.9 cell is out
    assert (ch.loc["b", "lr"], ch.loc["b", "epochs"], ch.loc["b", "seeds"]) == (1e-4, 2, 1)
    assert ch.loc["bt", "variant"] == "D 512" and ch.loc["c", "status"] == "no complete cell"
    assert tuning.REFERENCE not in ch.index                                   # a reference, not a method
    tuning.write_tables(g, out_dir=tmp_path)
    got = schedules.chosen_overrides(tmp_path / "04_tuning_chosen.csv")
    assert got == {"a": {"train": {"lr": 1e-4, "epochs": 6}}, "b": {"train": {"lr": 1e-4, "epochs": 2}},
                   "bt": {"train": {"lr": 1e-4, "epochs": 2, "bt_dim": 512}}}
    assert tuning.cell_config(got["bt"]).train.bt_dim == 512
    with pytest.raises(ValueError, match="missing.csv: no chosen-cell table"):
        schedules.chosen_overrides(tmp_path / "missing.csv")
    (tmp_path / "bad.csv").write_text("method,lr\na,0.1\n")
    with pytest.raises(ValueError, match=r"bad.csv: not a chosen-cell table"):
        schedules.chosen_overrides(tmp_path / "bad.csv")


def test_a_smoke_grid_runs_and_keeps_a_failed_cell_with_its_reason(smoke_run_session, tmp_path, monkeypatch):
    """Two real cells of one method (smoke profile, its world copied from the session's smoke run; the
    selection world is built here), beside two cells forced to fail: an lr out of range and an unknown method."""
    art = tmp_path / "artifacts"
    shutil.copytree(smoke_run_session.artifacts, art)
    monkeypatch.setenv("PHARL_ARTIFACTS", str(art))
    monkeypatch.setenv("PHARL_FIGURES", str(tmp_path / "figures"))
    monkeypatch.delenv("PHARL_PROFILE", raising=False)
    grid = [tuning.Cell("vanilla", 1e-4, 1, 0), tuning.Cell("no-such-method", 1e-4, 1, 0),
            tuning.Cell("vanilla", 1e-3, 1, 0), tuning.Cell("vanilla", -1.0, 1, 0)]
    df = tuning.run_study(grid, profile="smoke", threads=1)
    assert list(df.status) == ["done", "failed", "done", "failed"]
    assert "unknown method 'no-such-method'" in df.reason[1] and "train.lr" in df.reason[3]
    done = df[df.status == "done"]
    assert done.rho.between(-1, 1).all() and done.rho_gt.notna().all() and (done.best_epoch == 0).all()
    cfg = tuning.cell_config(grid[0].overrides(), "smoke")
    metrics = json.loads((eval_dir(cfg, "vanilla", 0) / "metrics.json").read_text())
    assert metrics["eval_world"] == eval_world_key(cfg)                   # scored on the selection world
    assert cfg.eval_world.seed == tuning.SELECTION_WORLD_SEED
    # collecting trains nothing and finds both done cells
    again = tuning.run_study(grid, profile="smoke", collect=True)
    assert list(again.status) == ["done", "failed", "done", "failed"] and np.allclose(again.rho[[0, 2]], df.rho[[0, 2]])
    ref = tuning.reference_rows([0], profile="smoke", threads=1)                # the untrained encoder beside it
    assert list(ref.status) == ["done"] and ref.rho.between(-1, 1).all() and ref.epochs.tolist() == [0]
    df = pd.concat([df, ref], ignore_index=True)
    chosen = tuning.write_tables(df, out_dir=tmp_path / "figures", profile="smoke").set_index("method")
    assert chosen.loc["vanilla", "status"] == "chosen" and chosen.loc["no-such-method", "status"] == "no complete cell"
    assert tuning.REFERENCE not in chosen.index
    got = schedules.chosen_overrides(tmp_path / "figures" / "04_tuning_chosen.csv", profile="smoke")
    assert got["vanilla"]["train"]["epochs"] == 1
