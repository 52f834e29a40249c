"""DDP on CPU (gloo, 2 processes): a 2-rank run equals one process on the whole batch (also for SimSiam's
third, phase-bucket view) to float32 round-off; a rank that dies stops the other with a message naming it,
and rerunning resumes from the last checkpoint (bit for bit: the same ranks replay the same ops)."""
import dataclasses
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
from pharl_lib.learning.methods import get_method
from pharl_lib.learning.train import train_run
from pharl_lib.learning.views import ViewConfig
from pharl_lib.seeding import rng
from roundoff import encoder_rho

WORLD = 2

# What a 2-rank step changes against one process is summation order: each rank's convolutions run on half
# the batch (other kernel blocking), SyncBatchNorm2d sums its statistics per rank and then across ranks,
# and the weight gradients are two half-batch sums averaged. The runs compared below step with plain SGD
# (_sgd), whose update is linear in the gradient, so round-off stays round-off. Under AdamW (the trainer's
# optimiser) it does not: the first step is lr * g / (|g| + eps), about lr * sign(g), and a gradient within
# its round-off of zero takes a +-lr step decided by the last bits; measured (AVX-512 CPU, settings below),
# PHARL's weights then differ by 1.7e-3 after 6 steps and its epoch-2 val_loss by 8.6e-4 (relative),
# SimSiam's val_loss by 3.5e-3 to 1e-2 after 3 steps -- as far as one process moves when only its kernels
# change (ONEDNN_MAX_CPU_ISA=AVX2 alone moves SimSiam's val_loss by 4.6e-3). AdamW's update on each rank is
# elementwise on the averaged gradient, so equal gradients are what DDP must give; SGD shows them.
RHO = encoder_rho()               # 2.0e-5: float32 round-off of the unit embeddings (tests/roundoff.py)
TAU = 0.2                         # the smoke profile's tau and tau_p: the objectives divide similarities by it
LOSS_RTOL = 2 * RHO / TAU         # 2.0e-4: a logit z.z'/tau moves by <= 2 RHO / tau, a log-sum-exp as much
# Measured on an AVX-512 CPU, PHARL and SimSiam, under 6 kernel settings (default, ONEDNN_MAX_CPU_ISA=AVX2 /
# SSE41, ATEN_CPU_CAPABILITY=default, MKL_CBWR=COMPATIBLE, OMP_NUM_THREADS=1): losses <= 1.0e-6 relative,
# weights <= 1.2e-4 of the largest update, BatchNorm buffers <= 8.7e-5 of their scale, bank embeddings
# <= 2.2e-5. The same runs with SyncBatchNorm2d or DDP's gradient averaging taken out: losses 1.1e-3 to
# 9.6e-2 apart, weights 0.9 to 1.5 updates, bank embeddings 0.4 to 0.7.


def weight_rtol(steps: int) -> float:
    """Weights (and BatchNorm buffers, and embeddings made with them) after ``steps`` SGD steps, relative to
    the largest update: each step's gradient carries twice the loss's round-off (backward is the forward
    chain again), and the errors of the steps add: steps * 2 * LOSS_RTOL (2.4e-3 after 6 steps)."""
    return steps * 2 * LOSS_RTOL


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


def _sgd(model, tcfg, extra=None):
    """Plain SGD at the trainer's learning rate, in place of ``train.make_optimizer``'s AdamW (see above)."""
    return torch.optim.SGD(list(model.parameters()) + ([] if extra is None else list(extra.parameters())), lr=tcfg.lr)


def _rank_main(rank, port, folder, run_dir, epochs, fail_at_enqueue, method="pharl", sgd=False):
    """One rank (spawned): join the gloo group, train, write its outcome to out<rank>.json."""
    if sgd:
        import pharl_lib.learning.train as tr
        tr.make_optimizer = _sgd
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
        res = train_run(_cfg(epochs), clips, windows, _method(method), 0, run_dir, progress=False)
        out.update(status=res["status"], history=res.get("history"))
    except BaseException as exc:  # noqa: BLE001
        out.update(status="error", error=f"{type(exc).__name__}: {exc}", tb=traceback.format_exc(limit=3))
    (folder / f"out{rank}.json").write_text(json.dumps(out, default=str))
    if out["status"] == "error":
        os._exit(1)   # like a crashed worker: its sockets close, the peer's collective fails
    torch.distributed.destroy_process_group()


SHARED_HEAD = "simsiam-shared-head"


def _method(name: str):
    """The method a test trains: a registered name, or SimSiam on the shared MLP head (:data:`SHARED_HEAD`).

    SimSiam's own BN projector normalises with each rank's own batch statistics (``pharl_lib/learning/baselines/heads.py``),
    so two ranks of B/2 rows do not compute one process's B-row statistics, by design. The phase-view
    test checks the 3B-row sharding and the predictor outside DDP, which that head does not touch."""
    if name == SHARED_HEAD:
        return dataclasses.replace(get_method("simsiam"), head=None)
    return name


def _launch(folder, run_dir, epochs, fail_at_enqueue=0, method="pharl", sgd=False) -> list[dict]:
    ctx = mp.get_context("spawn")
    port = _free_port()
    procs = [ctx.Process(target=_rank_main, args=(r, port, folder, run_dir, epochs, fail_at_enqueue, method, sgd))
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


def _one_process_sgd(folder, run_dir, epochs, method):
    """The one-process run of the same config and seed, stepping with :func:`_sgd`."""
    import pharl_lib.learning.train as tr

    clips, windows = _load(folder)
    with pytest.MonkeyPatch.context() as m:
        m.setattr(tr, "make_optimizer", _sgd)
        return train_run(_cfg(epochs), clips, windows, _method(method), 0, run_dir, progress=False)["history"]


def _initial_weights(folder, run_dir, epochs):
    """The encoder both runs started from: ``random``, the method without training, saves it."""
    clips, windows = _load(folder)
    train_run(_cfg(epochs), clips, windows, "random", 0, run_dir, progress=False)
    return _weights(run_dir / "final.pt")


def _assert_same_losses(one: list[dict], two: list[dict], keys=("loss", "val_loss")):
    assert _cfg(1).train.tau == _cfg(1).train.tau_p == TAU                # LOSS_RTOL's temperature
    assert [h["step"] for h in two] == [h["step"] for h in one]
    for h1, h2 in zip(one, two):
        for k in keys:
            assert h2[k] == pytest.approx(h1[k], rel=LOSS_RTOL, abs=1e-6), (k, h1["epoch"])


def _assert_same_weights(one_dir, two_dir, init: dict, steps: int) -> None:
    """Both runs took SGD steps (their checkpoints hold SGD's state); weights and BatchNorm buffers agree
    within :func:`weight_rtol` of the largest update (buffers: of their own scale); step counters exactly."""
    for d in (one_dir, two_dir):
        assert "momentum" in torch.load(d / "checkpoint.pt", weights_only=True)["optimizer"]["param_groups"][0]
    a, b = _weights(one_dir / "final.pt"), _weights(two_dir / "final.pt")
    assert a.keys() == b.keys() == init.keys()
    params = [k for k in a if a[k].is_floating_point() and "running_" not in k]
    update = max(float((a[k] - init[k]).abs().max()) for k in params)
    assert update > 1e-4, update              # the runs trained: the tolerances are a fraction of real steps
    for k in a:
        if not a[k].is_floating_point():
            assert torch.equal(a[k], b[k]), k                             # num_batches_tracked
            continue
        scale = update if k in params else float(a[k].abs().max())
        worst = float((a[k].double() - b[k].double()).abs().max())
        assert worst <= weight_rtol(steps) * scale, (k, worst, scale)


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


@pytest.mark.numerics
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


@pytest.mark.numerics
def test_two_ranks_equal_one_process_with_a_phase_view(tmp_path):
    """SimSiam on the shared head (3B rows: view 1, view 2, the phase partner's view; a trained predictor
    outside DDP; :func:`_method` says why not its BN projector): one epoch (3 SGD steps) on 2 ranks gives the one-process losses and weights to round-off."""
    _data(tmp_path)
    outs = _launch(tmp_path, tmp_path / "two", epochs=1, method=SHARED_HEAD, sgd=True)
    assert [o["status"] for o in outs] == ["done", "done"], outs
    one = _one_process_sgd(tmp_path, tmp_path / "one", 1, SHARED_HEAD)
    for o in outs:
        _assert_same_losses(one, o["history"])
    _assert_same_weights(tmp_path / "one", tmp_path / "two", _initial_weights(tmp_path, tmp_path / "init", 1),
                         steps=3)


@pytest.mark.numerics
def test_two_ranks_equal_one_process_on_the_whole_batch(tmp_path):
    """PHARL, 2 epochs of 3 SGD steps (steps 2+ use the bank filled by gathered embeddings): both ranks
    compute the one-process losses, weights and bank to round-off."""
    _data(tmp_path)
    outs = _launch(tmp_path, tmp_path / "two", epochs=2, sgd=True)
    assert [o["status"] for o in outs] == ["done", "done"], outs
    one = _one_process_sgd(tmp_path, tmp_path / "one", 2, "pharl")
    assert [h["step"] for h in one] == [3, 6]
    for o in outs:   # the full-batch objective, every term, train and validation
        _assert_same_losses(one, o["history"], ("loss", "motion", "physics", "var", "val_loss"))
    _assert_same_weights(tmp_path / "one", tmp_path / "two", _initial_weights(tmp_path, tmp_path / "init", 2),
                         steps=6)
    two = torch.load(tmp_path / "two" / "checkpoint.pt", weights_only=True)
    ref = torch.load(tmp_path / "one" / "checkpoint.pt", weights_only=True)
    assert two["epoch"] == ref["epoch"] == 2 and two["step"] == ref["step"] == 6
    assert torch.equal(two["bank"]["window"], ref["bank"]["window"])       # the same batches: same candidates
    # the bank's unit embeddings, made by the weights above
    assert torch.allclose(two["bank"]["emb"], ref["bank"]["emb"], rtol=0, atol=weight_rtol(6))
    # rank 0 alone wrote the run folder; the log says where it ran
    start = json.loads((tmp_path / "two" / "log.jsonl").read_text().splitlines()[0])
    assert start["placement"]["world_size"] == 2 and start["placement"]["device"] == "cpu"


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """Three 2-rank launches with the trainer's AdamW, 2 epochs of 3 optimiser steps each: uninterrupted;
    rank 1 dies in epoch 2; rerun."""
    d = tmp_path_factory.mktemp("ddp")
    _data(d)
    out = {"dir": d, "full": _launch(d, d / "full", epochs=2), "killed": _launch(d, d / "run", epochs=2, fail_at_enqueue=4)}
    out["failed_file"] = (d / "run" / "rank1.failed").exists()
    out["resumed"] = _launch(d, d / "run", epochs=2)
    return out


def test_killed_rank_stops_the_other_and_the_run_resumes(runs):
    d = runs["dir"]
    assert [o["status"] for o in runs["full"]] == ["done", "done"], runs["full"]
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
