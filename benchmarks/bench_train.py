"""Training / inference throughput and data-pipeline overhead of the PHARL trainer, on synthetic clips.

    .venv/bin/python benchmarks/bench_train.py --profile smoke
    .venv/bin/python benchmarks/bench_train.py --profile cpu --repeats 7

Prints (medians over ``--repeats``, full and bare steps measured alternately, side by side):

- training throughput (windows/s; each window gives two views) of full steps run as the trainer runs
  them: sampler batch -> memmap read of uint8 clips -> two augmented views (main thread; ``--prefetch``
  prepares the next batch's views in a worker thread) -> forward -> objective (with bank) ->
  backward -> AdamW step -> bank enqueue (sampler cost per epoch amortised over its batches);
  timed in blocks of ``--block`` consecutive steps;
- a bare encoder forward + backward on preloaded float tensors of the same shape (2B, F, 3, H, W);
- ratio = bare / full (target >= 0.85: loading, augmentation and losses are not the bottleneck), as
  the ratio of the medians, the median of adjacent-pair ratios (robust to load changing between
  blocks on a shared machine) and min / min;
- a per-stage breakdown of the full step, and inference throughput of ``embed`` (windows/s).
"""
from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pandas as pd
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from pharl_lib.config import load_config  # noqa: E402
from pharl_lib.learning.bank import MemoryBank  # noqa: E402
from pharl_lib.learning.model import PHARLEncoder  # noqa: E402
from pharl_lib.learning.objectives import lambda_phys_at  # noqa: E402
from pharl_lib.learning.sampler import TrajectoryBatchSampler  # noqa: E402
from pharl_lib.learning.inference import embed  # noqa: E402
from pharl_lib.learning.methods import get_method  # noqa: E402
from pharl_lib.learning.train import _pharl, _prepare, iter_views, loss_on_views, make_optimizer  # noqa: E402
from pharl_lib.learning.views import ViewConfig, augment, to_model_input  # noqa: E402
from pharl_lib.seeding import rng, seed_torch, torch_generator  # noqa: E402


def synthetic(cfg, n_traj: int, per: int, folder: Path):
    f = int(round(cfg.windows.length_s * cfg.windows.fps))
    h, w = cfg.clips.height, cfg.clips.width
    g = rng(0, "bench")
    n = n_traj * per
    path = folder / "clips.npy"
    arr = np.lib.format.open_memmap(path, mode="w+", dtype=np.uint8, shape=(n, f, h, w, 3))
    for i in range(0, n, 64):
        arr[i:i + 64] = g.integers(0, 256, size=arr[i:i + 64].shape, dtype=np.uint8)
    arr.flush()
    del arr
    label = g.choice([0, 1, 2], size=n, p=[0.7, 0.15, 0.15])
    windows = pd.DataFrame({"window_id": np.arange(n), "traj_id": np.repeat(np.arange(n_traj), per),
                            "split": "train", cfg.train.label_mode: label})
    return np.load(path, mmap_mode="r"), windows


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--profile", default="smoke", choices=["smoke", "cpu", "paper"])
    ap.add_argument("--method", default="pharl")
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--block", type=int, default=5, help="steps per timed block")
    ap.add_argument("--prefetch", action="store_true", help="prepare the next views in a worker thread")
    ap.add_argument("--trajectories", type=int, default=32)
    ap.add_argument("--per-traj", type=int, default=6)
    ap.add_argument("--json", action="store_true", help="also print the figures as one JSON line")
    args = ap.parse_args(argv)

    cfg = load_config(args.profile)
    tcfg = cfg.train
    spec = get_method(args.method)
    seed_torch(0, tcfg.num_threads)
    with tempfile.TemporaryDirectory() as tmp:
        clips, windows = synthetic(cfg, args.trajectories, args.per_traj, Path(tmp))
        data = _prepare(cfg, clips, windows, spec)
        model = PHARLEncoder(tcfg.width_mult, tcfg.embed_dim).train()
        opt = make_optimizer(model, tcfg)
        bank = MemoryBank(tcfg.bank_size, tcfg.embed_dim)
        sampler = TrajectoryBatchSampler(data.train_rows, data.traj, data.label, batch_size=tcfg.batch_size, seed=0,
                                         stratified=spec.stratified)
        vcfg = ViewConfig()
        g = torch_generator(0, "bench-views")

        t = time.perf_counter()
        batches = sampler.batches(0)
        sampler_per_batch = (time.perf_counter() - t) / len(batches)
        full_batches = [b for b in batches if len(b) == tcfg.batch_size] or batches
        b_size = len(full_batches[0])
        f, h, w = clips.shape[1:4]
        x_bare = to_model_input(np.asarray(clips[full_batches[0]])).repeat(2, 1, 1, 1, 1)   # (2B, F, 3, H, W)

        def full_block(i0: int) -> float:
            """Mean time per step of ``--block`` consecutive training steps, as the trainer runs them."""
            rows_list = [full_batches[(i0 + j) % len(full_batches)] for j in range(args.block)]
            t0 = time.perf_counter()
            for j, (rows, views) in enumerate(iter_views(rows_list, clips, g, vcfg, prefetch=args.prefetch)):
                lam = lambda_phys_at(i0 + j, len(batches), tcfg.lambda_phys, tcfg.warmup_epochs)
                total, _, _, z, (traj, label, window) = loss_on_views(model, views, rows, data, bank.candidates(),
                                                                      spec, tcfg, lam)
                opt.zero_grad(set_to_none=True)
                total.backward()
                opt.step()
                bank.enqueue(z.detach(), traj, label, window)
            return (time.perf_counter() - t0) / args.block + sampler_per_batch

        def bare_block() -> float:
            t0 = time.perf_counter()
            for _ in range(args.block):
                z = model(x_bare)                                          # (2B, D)
                model.zero_grad(set_to_none=True)
                z.sum().backward()
            return (time.perf_counter() - t0) / args.block

        def stages(i: int) -> dict:
            rows = full_batches[i % len(full_batches)]
            out = {}
            t0 = time.perf_counter()
            x = torch.from_numpy(np.ascontiguousarray(clips[rows]))
            out["read"] = time.perf_counter() - t0
            t0 = time.perf_counter()
            views = augment(torch.cat([x, x]), g, vcfg)                    # (2B, F, 3, H, W)
            out["views"] = time.perf_counter() - t0
            t0 = time.perf_counter()
            _, p, z = model.project(views)
            out["forward"] = time.perf_counter() - t0
            t0 = time.perf_counter()
            meta = [torch.from_numpy(a) for a in (data.traj[rows], data.label[rows], rows.astype(np.int64))]
            traj, label, window = (torch.cat([m, m]) for m in meta)
            total, _, _ = _pharl(z=z, p=p, traj=traj, label=label, window=window, bank=bank.candidates(), tcfg=tcfg,
                                 lambda_phys=tcfg.lambda_phys, spec=spec)
            out["loss"] = time.perf_counter() - t0
            t0 = time.perf_counter()
            opt.zero_grad(set_to_none=True)
            total.backward()
            opt.step()
            bank.enqueue(z.detach(), traj, label, window)
            out["backward+step"] = time.perf_counter() - t0
            return out

        full_block(0)
        bare_block()
        full_t, bare_t = [], []
        for i in range(args.repeats):   # alternate, so both see the same machine load
            full_t.append(full_block((i + 1) * args.block))
            bare_t.append(bare_block())
        st = [stages(i) for i in range(max(3, args.repeats // 2))]
        breakdown = {k: statistics.median(s[k] for s in st) for k in st[0]}

        inf_t = []
        for _ in range(3):
            t0 = time.perf_counter()
            embed(model, clips, batch_size=2 * tcfg.batch_size)
            inf_t.append(time.perf_counter() - t0)

    full_med, bare_med = statistics.median(full_t), statistics.median(bare_t)
    res = {"profile": args.profile, "method": args.method, "threads": torch.get_num_threads(),
           "batch_windows": b_size, "prefetch": args.prefetch, "clip": [int(f), int(h), int(w)],
           "width_mult": tcfg.width_mult,
           "full_step_s": full_med, "bare_step_s": bare_med, "ratio_bare_over_full": bare_med / full_med,
           "ratio_pairwise_median": statistics.median(b / f for f, b in zip(full_t, bare_t)),
           "full_step_min_s": min(full_t), "bare_step_min_s": min(bare_t),
           "train_windows_per_s": b_size / full_med, "infer_windows_per_s": len(windows) / statistics.median(inf_t),
           "sampler_per_batch_s": sampler_per_batch, "breakdown_s": breakdown,
           "full_blocks_s": full_t, "bare_blocks_s": bare_t}
    print(f"prefetch {args.prefetch}  block {args.block} steps  repeats {args.repeats}")
    print(f"profile {args.profile}  method {args.method}  threads {res['threads']}  batch {b_size} windows "
          f"(x2 views)  clip F,H,W = {f},{h},{w}  width_mult {tcfg.width_mult}")
    print(f"full training step   {1e3 * full_med:8.1f} ms   -> {res['train_windows_per_s']:8.1f} windows/s")
    print(f"bare fwd+bwd         {1e3 * bare_med:8.1f} ms")
    print(f"ratio bare/full      {res['ratio_bare_over_full']:8.3f}   (target >= 0.85; median of per-pair ratios "
          f"{res['ratio_pairwise_median']:.3f}; min/min {min(bare_t) / min(full_t):.3f})")
    print("breakdown (ms)       " + "  ".join(f"{k} {1e3 * v:.1f}" for k, v in breakdown.items())
          + f"  sampler {1e3 * sampler_per_batch:.2f}")
    print(f"inference (embed)    {res['infer_windows_per_s']:8.1f} windows/s over {len(windows)} windows")
    if args.json:
        print(json.dumps(res))
    return res


if __name__ == "__main__":
    main()
