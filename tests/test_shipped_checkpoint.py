"""The run shipped with the repository (checkpoints/pharl-cpu, tools/ship_checkpoint.py) loads and scores video on
a fresh clone, and its files are the ones its checksums name."""
import hashlib
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

SHIPPED = Path(__file__).resolve().parents[1] / "checkpoints" / "pharl-cpu"


@pytest.fixture
def shipped():
    if not (SHIPPED / "shipped.json").exists():
        pytest.skip("no shipped checkpoint (make paper writes checkpoints/pharl-cpu)")
    return SHIPPED


def test_shipped_files_match_their_checksums(shipped):
    lines = (shipped / "SHA256SUMS").read_text().splitlines()
    assert lines
    for line in lines:
        digest, name = line.split("  ", 1)
        assert hashlib.sha256((shipped / name).read_bytes()).hexdigest() == digest, name
    assert {"best.pt", "run.json", "shipped.json"} <= {ln.split("  ", 1)[1] for ln in lines}


def test_shipped_run_loads_without_artifacts_and_scores_a_video(shipped, tmp_path, monkeypatch):
    from pharl_lib import embed as E
    from pharl_lib.video import write_video

    monkeypatch.setenv("PHARL_ARTIFACTS", str(tmp_path / "empty-artifacts"))      # a fresh clone: nothing built
    run = E.load_run(shipped, device="cpu")
    assert run["method"] == "pharl" and run["domain"] and np.isfinite(run["axis"]).all()
    run["cfg"].clips.person_source = "background"      # no pose environment needed for this check
    frames = np.full((30, 96, 128, 3), 140, np.uint8)
    for t in range(30):
        frames[t, 40:80, 10 + 3 * t:22 + 3 * t] = (40, 60, 150)
    write_video(tmp_path / "walk.mp4", frames, 15.0)
    table = E.embed_video(tmp_path / "walk.mp4", run, pose_dir=tmp_path / "pose")
    assert len(table) >= 1 and np.isfinite(table.score).all()
    assert isinstance(table, pd.DataFrame) and {"start_s", "end_s", "score", "person"} <= set(table.columns)


def _ship_tool():
    import importlib.util
    spec = importlib.util.spec_from_file_location("ship_checkpoint", SHIPPED.parents[1] / "tools" / "ship_checkpoint.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_the_shipped_run_is_the_best_scored_one_over_both_schedules(smoke_run, restore_torch_globals, tmp_path,
                                                                      monkeypatch):
    """The tool picks the (schedule, seed) with the highest own-axis real rho in notebook 07's two scorecards,
    as notebook 07 writes them (scorecard_rows, then tables.write_table)."""
    from pharl_lib.evaluation import tables
    from pharl_lib.pipeline import sim_to_real as R
    from as_real import as_real

    tool = _ship_tool()
    monkeypatch.setenv("PHARL_FIGURES", str(tmp_path / "figures"))
    figures = tmp_path / "figures"
    assert tool.best_run("pharl", figures) == ("shared", 0)          # nothing scored yet
    _, lab, arr = as_real(smoke_run.cfg)
    lab.attrs["clips_key"] = "smoke-as-real"
    card, _ = R.scorecard_rows(smoke_run.cfg, ["pharl"], [0], world=(smoke_run.cfg, lab, arr), n_boot=20)
    tables.write_table(card, "07_scorecard", digits=3, best=None)
    assert tool.best_run("pharl", figures) == ("shared", 0)
    better = card.assign(seed=4, rho_own=card.rho_own + 0.1)        # another seed, at its chosen cell, scored higher
    tables.write_table(better, "07_scorecard_best", digits=3, best=None)
    assert tool.best_run("pharl", figures) == ("best", 4)
    assert tool.best_run("supervised", figures) == ("shared", 0)     # a method neither table scores
