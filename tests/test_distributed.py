"""DDP on CPU (gloo, 2 processes): a 2-rank run equals one process on the whole batch (also for SimSiam's
third, phase-bucket view); a rank that dies stops the other with a message naming it, and rerunning
resumes from the last checkpoint."""
import json
import os
import socket
import sys
import traceback
from datetime import timedelta

import multiprocessing as mp
import numpy as np
import pandas as pd
import pytest
import torch

from pharl_lib.config import load_config
from pharl_lib.learning import distributed as D
from pharl_lib.learning.step import make_views
from pharl_lib.learning.train import train_run
from pharl_lib.learning.views import ViewConfig
from pharl_lib.seeding import rng

WORLD = 2


pytestmark = pytest.mark.usefixtures("restore_torch_globals")   # tests/conftest.py


def _cfg(epochs: int):
    # NCHW: these tests measure what splitting a step over ranks changes (summation order). Channels-last,
    # the CPU default, rounds batch norm's statistics differently again (float32 sums; tests/test_fast_path.py):
    # PHARL's 2-rank run still matches within the tolerances below, SimSiam's chaotic +-lr steps do not
    # (val_loss 8.5e-3 apart after 3 steps, where NCHW 1 vs 2 threads alone moves it 1.5e-4).
    t = {"width_mult": 0.0625, "embed_dim": 16, "epochs": epochs, "batch_size": 8, "bank_size": 24,
         "warmup_epochs": 1, "num_threads": 1, "seeds": [0], "lr": 1e-3, "device": "cpu", "channels_last": False}
    return load_config("smoke", {"windows": {"fps": 2.0}, "clips": {"width": 16, "height": 16}, "train": t})


def _data(folder):
    """8 trajectories x 4 windows of 2-frame 16x16 clips; Head/Trunk windows in train and val."""
    g = rng(0, "ddp-test")
    n = 32
    np.save(folder / "clips.npy", g.integers(0, 256, size=(n, 2, 16, 16, 3), dtype=np.uint8))
    label = np.zeros(n, np.int64)
    label[[1, 5, 9, 29]] = 2
    label[[2, 13, 17, 30]] = 1
    split = np.where(np.repeat(np.arange(8), 4) < 6, "train", "val")
    start = np.tile([0.0, 0.5, 1.0, 1.5], 8)              # SimSiam's phase buckets read the window times
    pd.DataFrame({"window_id": [f"w{i:04d}" for i in range(n)], "traj_id": np.repeat([f"t{t}" for t in range(8)], 4),
                  "split": split, "union": label, "start_s": start, "end_s": start + 1.0}).to_csv(
        folder / "windows.csv", index=False)


def _load(folder):
    return np.load(folder / "clips.npy", mmap_mode="r"), pd.read_csv(folder / "windows.csv", dtype={"traj_id": str})


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _rank_main(rank, port, folder, run_dir, epochs, fail_at_enqueue, method="pharl"):
    """One rank (spawned): join the gloo group, train, write its outcome to out<rank>.json."""
    os.environ.update(LOCAL_RANK=str(rank), RANK=str(rank), WORLD_SIZE=str(WORLD))
    torch.distributed.init_process_group("gloo", init_method=f"tcp://127.0.0.1:{port}", rank=rank,
                                         world_size=WORLD, timeout=timedelta(seconds=60))
    out = {"rank": rank}
    try:
        if fail_at_enqueue and rank == 1:   # this rank dies after that many optimiser steps
            from pharl_lib.learning.bank import MemoryBank
            real, calls = MemoryBank.enqueue, {"n": 0}

            def dying(self, *a, **k):
                calls["n"] += 1
                if calls["n"] == fail_at_enqueue:
                    raise RuntimeError("simulated crash of this worker")
                return real(self, *a, **k)
            MemoryBank.enqueue = dying
        clips, windows = _load(folder)
        res = train_run(_cfg(epochs), clips, windows, method, 0, run_dir, progress=False)
        out.update(status=res["status"], history=res.get("history"))
    except BaseException as exc:  # noqa: BLE001
        out.update(status="error", error=f"{type(exc).__name__}: {exc}", tb=traceback.format_exc(limit=3))
    (folder / f"out{rank}.json").write_text(json.dumps(out, default=str))
    if out["status"] == "error":
        os._exit(1)   # like a crashed worker: its sockets close, the peer's collective fails
    torch.distributed.destroy_process_group()


def _launch(folder, run_dir, epochs, fail_at_enqueue=0, method="pharl") -> list[dict]:
    ctx = mp.get_context("spawn")
    port = _free_port()
    procs = [ctx.Process(target=_rank_main, args=(r, port, folder, run_dir, epochs, fail_at_enqueue, method))
             for r in range(WORLD)]
    for p in procs:
        p.start()
    for p in procs:
        p.join(120)
    for p in procs:
        if p.is_alive():
            p.kill()
    outs = []
    for r in range(WORLD):
        f = folder / f"out{r}.json"
        outs.append(json.loads(f.read_text()) if f.exists() else {"rank": r, "status": "no output"})
        f.unlink(missing_ok=True)
    return outs


def _weights(path):
    return torch.load(path, map_location="cpu", weights_only=True)["model"]


def _close(a: dict, b: dict, atol=2e-5, rtol=1e-4):
    assert a.keys() == b.keys()
    worst = max(float((a[k].double() - b[k].double()).abs().max()) for k in a if a[k].is_floating_point())
    assert all(torch.allclose(a[k].double(), b[k].double(), atol=atol, rtol=rtol) for k in a
               if a[k].is_floating_point()), f"max abs difference {worst}"
    return worst


def test_shards_and_gather_order():
    assert D.shard_bounds(9, 2) == [(0, 4), (4, 9)] or D.shard_bounds(9, 2) == [(0, 5), (5, 9)]
    b = D.shard_bounds(9, 2)
    assert b[0][0] == 0 and b[-1][1] == 9 and b[0][1] == b[1][0]
    idx = D.shard_view_index(9, *b[1])
    assert idx.tolist() == list(range(b[1][0], 9)) + list(range(9 + b[1][0], 18))
    with pytest.raises(ValueError, match="cannot be split over 4 ranks"):
        D.shard_bounds(3, 4)


def test_three_view_shards_and_gather_order(monkeypatch):
    """A phase-view method stacks 3 views: rank slices index all three, and the gather restores
    view-major one-process order (the collective replaced by the ranks' padded parts)."""
    n, b = 9, D.shard_bounds(9, 2)
    lo, hi = b[1]
    assert D.shard_view_index(n, lo, hi, 3).tolist() == [v * n + i for v in range(3) for i in range(lo, hi)]
    full = torch.arange(3 * n, dtype=torch.float32).unsqueeze(1)           # (3B, 1): row = its own index
    m = max(h - l for l, h in b)
    parts = []
    for l, h in b:
        x = full[D.shard_view_index(n, l, h, 3)]
        parts.append(torch.nn.functional.pad(x, [0, 0, 0, 3 * (m - (h - l))]))
    monkeypatch.setattr(D, "all_gather", lambda x: tuple(parts))
    mine = full[D.shard_view_index(n, lo, hi, 3)]
    assert torch.equal(D.gather_batch(mine, b, 3), full)


def test_rank_slices_of_phase_views_are_the_one_process_views(tmp_path):
    """Each rank's [anchor, anchor, partner] views are its rows of the views one process makes."""
    _data(tmp_path)
    clips, _ = _load(tmp_path)
    rows = np.array([3, 7, 0, 12, 21, 5, 9, 30, 17])
    third = np.roll(np.arange(len(clips)), 4)
    vcfg = ViewConfig()
    one = make_views(clips, rows, torch.Generator().manual_seed(5), vcfg, third)             # (3B, ...)
    assert one.shape[0] == 3 * len(rows)
    for r, (lo, hi) in enumerate(D.shard_bounds(len(rows), WORLD)):
        place = D.Placement(torch.device("cpu"), None, False, D.DistContext(r, WORLD, r))
        mine = place.make_views(clips, rows, torch.Generator().manual_seed(5), vcfg, third)
        assert torch.allclose(mine, one[D.shard_view_index(len(rows), lo, hi, 3)], atol=1e-6)
    solo = D.Placement(torch.device("cpu"), None, False, None)
    assert torch.equal(solo.make_views(clips, rows, torch.Generator().manual_seed(5), vcfg, third), one)


def test_two_ranks_equal_one_process_with_a_phase_view(tmp_path):
    """SimSiam (3B rows: view 1, view 2, the phase partner's view; a trained predictor outside DDP):
    one epoch on 2 ranks gives the one-process losses and weights."""
    _data(tmp_path)
    outs = _launch(tmp_path, tmp_path / "two", epochs=1, method="simsiam")
    assert [o["status"] for o in outs] == ["done", "done"], outs
    clips, windows = _load(tmp_path)
    one = train_run(_cfg(1), clips, windows, "simsiam", 0, tmp_path / "one", progress=False)["history"]
    # SimSiam's stop-gradient leaves parameters with near-zero gradients, which AdamW turns into +-lr steps
    # whatever their float noise: after 3 steps at lr 1e-3 they could differ by up to 2 * 3 * lr. Measured:
    # losses within 6e-4 relative, weights within 7.4e-4 (the PHARL test above holds 2e-5).
    for o in outs:
        for h1, h2 in zip(one, o["history"]):
            for k in ("loss", "val_loss"):
                assert h2[k] == pytest.approx(h1[k], rel=1e-3, abs=1e-6), k
    assert _close(_weights(tmp_path / "one" / "final.pt"), _weights(tmp_path / "two" / "final.pt"),
                  atol=2e-3) < 2e-3


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """Three 2-rank launches (uninterrupted; rank 1 dies in epoch 2; rerun) and one process, 2 epochs of
    3 optimiser steps each (steps 2+ use the bank filled by gathered embeddings)."""
    d = tmp_path_factory.mktemp("ddp")
    _data(d)
    out = {"dir": d, "full": _launch(d, d / "full", epochs=2), "killed": _launch(d, d / "run", epochs=2, fail_at_enqueue=4)}
    out["ckpt_after_kill"] = torch.load(d / "run" / "checkpoint.pt", weights_only=True)
    out["failed_file"] = (d / "run" / "rank1.failed").exists()
    out["resumed"] = _launch(d, d / "run", epochs=2)
    clips, windows = _load(d)
    out["one_epoch1"] = train_run(_cfg(2), clips, windows, "pharl", 0, d / "one1", stop_after_epoch=1, progress=False)
    out["one"] = train_run(_cfg(2), clips, windows, "pharl", 0, d / "one", progress=False)
    return out


def test_two_ranks_equal_one_process_on_the_whole_batch(runs):
    d = runs["dir"]
    assert [o["status"] for o in runs["full"]] == ["done", "done"], runs["full"]
    one = runs["one"]["history"]
    assert [h["step"] for h in one] == [3, 6]
    # both ranks computed the one-process losses (the full-batch objective), train and validation; in
    # epoch 2 AdamW's normalised steps have amplified round-off on near-zero gradients a little
    for o in runs["full"]:
        for h1, h2, rel in zip(one, o["history"], (1e-5, 2e-3)):
            for k in ("loss", "motion", "physics", "var", "val_loss"):
                assert h2[k] == pytest.approx(h1[k], rel=rel, abs=1e-6), (k, h1["epoch"])
    # weights after the first 3 optimiser steps (the checkpoint the killed run left at epoch 1)
    two = runs["ckpt_after_kill"]
    ref = torch.load(d / "one1" / "checkpoint.pt", weights_only=True)
    assert two["epoch"] == ref["epoch"] == 1 and two["step"] == 3
    assert _close(ref["model"], two["model"]) < 2e-5
    assert torch.equal(two["bank"]["window"], ref["bank"]["window"])       # same bank candidates
    assert torch.allclose(two["bank"]["emb"], ref["bank"]["emb"], atol=1e-5)
    # rank 0 alone wrote the run folder; the log says where it ran
    start = json.loads((d / "full" / "log.jsonl").read_text().splitlines()[0])
    assert start["placement"]["world_size"] == 2 and start["placement"]["device"] == "cpu"


def test_killed_rank_stops_the_other_and_the_run_resumes(runs):
    d = runs["dir"]
    killed = runs["killed"]
    assert killed[1]["status"] == "error" and "simulated crash" in killed[1]["error"]
    assert killed[0]["status"] == "error" and killed[0]["error"].startswith("RankFailed"), killed[0]
    assert "rank 1 stopped" in killed[0]["error"]
    assert "resume from the last checkpoint (epoch 1)" in killed[0]["error"]
    assert runs["failed_file"]
    assert [o["status"] for o in runs["resumed"]] == ["done", "done"], runs["resumed"]
    assert not (d / "run" / "rank1.failed").exists()
    events = [json.loads(x).get("event") for x in (d / "run" / "log.jsonl").read_text().splitlines()]
    assert [e for e in events if e] == ["start", "resume"]
    # the resumed run continues exactly as the uninterrupted 2-rank run
    strip = [{k: v for k, v in h.items() if k not in ("time_s", "windows_per_s")} for h in runs["resumed"][0]["history"]]
    full = [{k: v for k, v in h.items() if k not in ("time_s", "windows_per_s")} for h in runs["full"][0]["history"]]
    assert strip == full
    a, b = _weights(d / "full" / "final.pt"), _weights(d / "run" / "final.pt")
    assert all(torch.equal(a[k], b[k]) for k in a)


if __name__ == "__main__":   # pragma: no cover
    sys.exit(pytest.main([__file__, "-q"]))
