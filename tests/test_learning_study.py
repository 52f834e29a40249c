"""The learning study keeps going past a bad row: a lever out of range or a failed run is a ``failed`` row
with its reason, and the other rows are kept."""
from pharl_lib import pipeline
from pharl_lib.config import PAPER_COUNTS
from pharl_lib.studies import learning


def test_rows_are_the_paper_size_world_scored_on_the_selection_world():
    cfg = learning.row_config({})
    assert cfg.simfall.counts == PAPER_COUNTS and sum(map(sum, PAPER_COUNTS.values())) == 550
    assert cfg.eval_world.seed == learning.SELECTION_WORLD_SEED != cfg.simfall.seed
    assert cfg.evaluation.checkpoints == ["best", "final"]
    assert [j[0] for j in learning.jobs()] == sorted(j[0] for j in learning.jobs())
    for _, _, _, overrides, _, _ in learning.jobs():      # every lever value in the table is in range
        learning.row_config(overrides)


def test_a_failed_row_is_marked_with_its_reason_and_the_others_are_kept(monkeypatch):
    def boom(cfg, method, seed, progress=False):
        raise RuntimeError(f"disk full while training {method}")

    monkeypatch.setattr(pipeline, "train", boom)
    monkeypatch.setattr(pipeline, "is_evaluated", lambda cfg, method, seed: False)
    rows = [(2, "lr", "negative lr", {"train": {"lr": -1.0}}, "pharl", 0),
            (2, "dt", "negative dt", {"train": {"traj_pos_dt_s": -1.0}}, "vanilla", 0),
            (2, "form", "unknown form", {"train": {"phys_form": "max"}}, "pharl", 0),
            (1, "start", "start", {}, "supervised", 1)]
    df = learning.run_study(rows=rows)
    assert list(df.status) == ["failed"] * 4 and list(df.method) == ["pharl", "vanilla", "pharl", "supervised"]
    assert "train.lr" in df.reason[0] and "train.traj_pos_dt_s" in df.reason[1] and "train.phys_form" in df.reason[2]
    assert "disk full while training supervised" in df.reason[3]
    collected = learning.run_study(rows=rows[3:] * 2, collect=True)
    assert list(collected.status) == ["not run", "not run"]


def test_keep_written_fills_only_rows_not_run_here(tmp_path):
    from pharl_lib.evaluation.tables import write_table

    def row(variant, seed, status, rho=None):
        return {"stage": 1, "lever": "start", "variant": variant, "method": "pharl", "seed": seed,
                "status": status, "rho": rho}

    import pandas as pd
    written = pd.DataFrame([row("a", 0, "done", 0.25), row("b", 0, "done", 0.5), row("c", 0, "failed")],
                           columns=learning.COLUMNS)
    write_table(written.drop(columns=["stage"]), "03_learning_study", best={}, out_dir=tmp_path, groups=None)
    here = pd.DataFrame([row("a", 0, "not run"), row("b", 0, "done", 0.75), row("c", 0, "not run"),
                         row("a", 1, "not run")], columns=learning.COLUMNS)
    out = learning.keep_written(here, tmp_path / "03_learning_study.csv")
    assert list(out.status) == ["done", "done", "not run", "not run"]
    assert list(out.rho[:2]) == [0.25, 0.75]          # the row run here wins over the written one
    assert learning.keep_written(here, tmp_path / "missing.csv").equals(here)
