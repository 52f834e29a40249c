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
