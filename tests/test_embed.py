"""``python -m pharl_lib embed``: CSV + plot for a readable video, the report for an unreadable one, and
clear errors for a run folder without an axis or checkpoint."""
import numpy as np
import pandas as pd
import pytest
import torch

from pharl_lib import paths
from pharl_lib.__main__ import main
from pharl_lib.config import load_config
from pharl_lib.video import write_video
from pharl_lib.embed import EmbedError, load_run
from pharl_lib.learning.model import PHARLEncoder


def fake_run(tmp_path, axis=True, ckpt=True):
    cfg = load_config("smoke")
    d = tmp_path / "run"
    d.mkdir()
    torch.manual_seed(0)
    m = PHARLEncoder(0.125, 16)
    if ckpt:
        torch.save({"model": m.state_dict(), "extra": {}, "width_mult": 0.125, "embed_dim": 16}, d / "best.pt")
    v = np.ones(16) / 4.0
    test = {"axis": v.tolist(), "category_means": {"Supported": {"mean": -0.1}, "Head": {"mean": 0.2}}} if axis else {}
    paths.write_json(d / "metrics.json", {"method": "vanilla", "seed": 0, "best": {"test": test},
                                          "provenance": {"config": cfg.to_dict()}})
    return d


def test_embed_writes_csv_plot_and_reports_bad_video(tmp_path, capsys):
    run = fake_run(tmp_path)
    rng = np.random.default_rng(0)
    write_video(tmp_path / "clip.mp4", rng.integers(0, 255, (40, 48, 64, 3), dtype=np.uint8), 10.0)
    (tmp_path / "bad.mp4").write_bytes(b"not a video")
    out = tmp_path / "out"
    rc = main(["embed", str(tmp_path / "clip.mp4"), str(tmp_path / "bad.mp4"), "--run", str(run), "--out", str(out)])
    assert rc == 1                                    # one video failed, the other was processed
    err = capsys.readouterr().err
    assert "bad.mp4" in err
    t = pd.read_csv(out / "clip_windows.csv")
    cfg = load_config("smoke")
    assert len(t) == int((4.0 - cfg.windows.length_s) / cfg.windows.stride_s) + 1
    assert [f"e{i}" for i in range(16)] == [c for c in t.columns if c.startswith("e") and c[1:].isdigit()]
    emb = t[[f"e{i}" for i in range(16)]].to_numpy()
    assert np.allclose(np.linalg.norm(emb, axis=1), 1, atol=1e-4)
    assert np.allclose(t.score, emb @ (np.ones(16) / 4.0), atol=1e-5)
    assert (out / "clip_score.png").exists() and (out / "clip_score.pdf").exists()
    rep = pd.read_csv(out / "embed_report.csv")
    assert rep.status.tolist() == ["ok", "unreadable"]


def test_embed_run_errors(tmp_path, capsys):
    with pytest.raises(EmbedError, match="does not exist"):
        load_run(tmp_path / "nope")
    run = fake_run(tmp_path, axis=False)
    with pytest.raises(EmbedError, match="no severity axis"):
        load_run(run)
    assert main(["embed", "x.mp4", "--run", str(run)]) == 2
    assert "metrics.json: no severity axis" in capsys.readouterr().err
    run2 = fake_run(tmp_path / "b" if (tmp_path / "b").mkdir() is None else tmp_path, ckpt=False)
    with pytest.raises(EmbedError, match="best.pt: missing"):
        load_run(run2)
