"""Training throughput of the PHARL trainer: today's CPU path against the fast path, side by side, on synthetic clips.

    .venv/bin/python -m benchmarks.bench_train --profile cpu
    .venv/bin/python -m benchmarks.bench_train --profile cpu --repeats 7 --block 4 --json

Two step implementations, each in worker processes of their own (process-wide settings differ):

- ``today``: the path before the CPU levers: NCHW convolutions, NaN-filled new tensors under
  deterministic mode, glibc's default malloc (``train.channels_last=false``, ``train.fill_uninitialized=
  true``, ``train.malloc_keep_mib=0``);
- ``fast``: every lever on (channels-last on the CPU, no fill, ``malloc_keep_mib=32``); the `cpu` profile keeps
  NCHW until its committed results are re-made (``--set train.channels_last=true`` opts in).

Both run the trainer's own step (``train.train_step``: memmap read -> two augmented views -> encoder ->
objective against a full bank -> backward -> AdamW -> enqueue; sampler cost per epoch amortised), both
with OpenMP's passive wait policy as ``python -m pharl_lib`` sets it, in two layouts:

- ``1x2``: one process with 2 threads (``train.num_threads`` = 2, a single run); blocks of ``--block``
  steps of ``today`` and ``fast`` alternate (ABBA), so both see the same machine load;
- ``2x1``: two single-thread processes side by side (``make runs``: ``--threads 1``); a pair of ``today``
  workers runs a block concurrently, then a pair of ``fast`` workers, alternating (ABBA); per-process
  windows/s and the pair's total.

Prints medians over ``--repeats`` (windows/s; each window gives two views), the ratio fast / today (ratio
of medians, and the median of adjacent-pair ratios, robust to load drifting between blocks), windows per
CPU-second, and for each path a per-stage breakdown of the step and bare forward + backward / full step
(target >= 0.85: loading, augmentation and losses are not the bottleneck); then inference throughput.
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pharl_lib  # noqa: F401  (first: sets OMP_WAIT_POLICY before torch loads, as the CLI does)
import numpy as np
import pandas as pd

PATHS = {"today": {"channels_last": False, "fill_uninitialized": True, "malloc_keep_mib": 0},
         "fast": {"channels_last": True, "fill_uninitialized": False, "malloc_keep_mib": 32}}


def synthetic(cfg, n_traj: int, per: int, folder: Path):
    """Random uint8 clips (memmap) of the profile's shape and a windows table (70/15/15 % classes)."""
    from pharl_lib.seeding import rng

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
    windows.to_csv(folder / "windows.csv", index=False)
    return path


# ----------------------------------------------------------------------------------------------- worker
class Worker:
    """One step implementation in this process: the trainer's model, optimiser, full bank and sampler."""

    def __init__(self, profile: str, path: str, threads: int, method: str, folder: Path, prefetch: bool):
        import torch

        from pharl_lib.config import load_config
        from pharl_lib.learning.bank import MemoryBank
        from pharl_lib.learning.device import configure_host
        from pharl_lib.learning.distributed import Placement
        from pharl_lib.learning.methods import get_method
        from pharl_lib.learning.model import PHARLEncoder
        from pharl_lib.learning.sampler import TrajectoryBatchSampler
        from pharl_lib.learning.run_data import prepare_data
        from pharl_lib.learning.train import make_optimizer
        from pharl_lib.learning.views import VIEW_PRESETS
        from pharl_lib.seeding import seed_torch, torch_generator

        self.torch = torch
        self.cfg = load_config(profile, {"train": {**PATHS[path], "num_threads": threads}})
        t = self.tcfg = self.cfg.train
        self.clips = np.load(folder / "clips.npy", mmap_mode="r")
        windows = pd.read_csv(folder / "windows.csv")
        self.spec = get_method(method)
        self.data = prepare_data(self.cfg, self.clips, windows, self.spec)
        seed_torch(0, t.num_threads)
        self.host = configure_host(t)
        self.place = Placement.for_run(t, "cpu")
        self.model = self.place.prepare(PHARLEncoder(t.width_mult, t.embed_dim)).train()
        self.opt = make_optimizer(self.model, t)
        self.bank = MemoryBank(t.bank_size if self.spec.bank else 0, t.embed_dim)
        g = torch_generator(0, "bench-bank")   # a full bank, as from the second epoch on
        rows = torch.randint(len(windows), (self.bank.size,), generator=g).numpy()
        self.bank.enqueue(torch.nn.functional.normalize(torch.randn(self.bank.size, t.embed_dim, generator=g), dim=1),
                          *(torch.from_numpy(a) for a in (self.data.traj[rows], self.data.label[rows], rows)))
        sampler = TrajectoryBatchSampler(self.data.train_rows, self.data.traj, self.data.label,
                                         batch_size=t.batch_size, seed=0, stratified=self.spec.stratified)
        t0 = time.perf_counter()
        batches = sampler.batches(0)
        self.sampler_s = (time.perf_counter() - t0) / len(batches)
        self.batches = [b for b in batches if len(b) == t.batch_size] or batches
        self.vcfg = VIEW_PRESETS[t.augment]
        self.g = torch_generator(0, "bench-views")
        self.prefetch = prefetch
        self.i = 0
        self.x_bare = self.place.make_views(self.clips, self.batches[0], self.g, self.vcfg)   # (2B, F, 3, H, W)

    def _rows(self, n):
        out = [self.batches[(self.i + j) % len(self.batches)] for j in range(n)]
        self.i += n
        return out

    def steps(self, n: int) -> dict:
        """``n`` consecutive training steps as the trainer runs them: seconds (wall, CPU) per step."""
        from pharl_lib.learning.objectives import lambda_phys_at
        from pharl_lib.learning.step import iter_views, train_step

        t = self.tcfg
        rows_list = self._rows(n)
        t0, c0 = time.perf_counter(), time.process_time()
        for j, (rows, views) in enumerate(iter_views(rows_list, self.clips, self.g, self.vcfg, self.prefetch, None,
                                                     self.place.make_views)):
            lam = lambda_phys_at(self.i + j, len(self.batches), t.lambda_phys, t.warmup_epochs)
            train_step(self.model, self.opt, self.bank, views, rows, self.data, self.spec, t, lam, place=self.place)
        return {"wall": (time.perf_counter() - t0) / n + self.sampler_s, "cpu": (time.process_time() - c0) / n,
                "windows": len(rows_list[0])}

    def bare(self, n: int) -> dict:
        """Encoder forward + backward on preloaded views of the same shape, in the path's layout."""
        t0, c0 = time.perf_counter(), time.process_time()
        for _ in range(n):
            _, p, z = self.place.project(self.model, self.x_bare, len(self.batches[0]))
            self.model.zero_grad(set_to_none=True)
            (z.sum() + p.pow(2).mean()).backward()
        return {"wall": (time.perf_counter() - t0) / n, "cpu": (time.process_time() - c0) / n}

    def stages(self, n: int) -> dict:
        """Median seconds per stage of ``n`` steps, in ``train_step``'s order: ``{"wall": {...}, "cpu": {...}}``."""
        from pharl_lib.learning.run_data import batch_meta
        from pharl_lib.learning.step import check_finite, pharl_loss

        torch, t, out = self.torch, self.tcfg, {"wall": {}, "cpu": {}}
        objective = self.spec.objective or pharl_loss
        clocks = {"wall": time.perf_counter, "cpu": time.process_time}
        for rows in self._rows(n):
            rec = {c: {} for c in clocks}
            marks = {c: f() for c, f in clocks.items()}

            def lap(name):
                for c, f in clocks.items():
                    now = f()
                    rec[c][name] = rec[c].get(name, 0.0) + now - marks[c]
                    marks[c] = now

            views = self.place.make_views(self.clips, rows, self.g, self.vcfg)   # memmap read + augmentation
            lap("views")
            cands = self.bank.candidates()
            lap("bank")
            h, p, z = self.place.project(self.model, views, len(rows))
            lap("forward")
            traj, label, window = (torch.cat([m, m]) for m in batch_meta(rows, self.data))
            total, terms, _ = objective(z=z, p=p, h=h, traj=traj, label=label, window=window, bank=cands, tcfg=t,
                                        lambda_phys=t.lambda_phys, spec=self.spec, extra=None, epoch=0)
            check_finite(total, terms, 0, 0, rows, self.data)
            lap("loss")
            self.opt.zero_grad(set_to_none=True)
            total.backward()
            lap("backward")
            self.opt.step()
            lap("optimizer")
            self.bank.enqueue(z.detach(), traj, label, window)
            lap("bank")
            for c in clocks:
                for k, v in rec[c].items():
                    out[c].setdefault(k, []).append(v)
        res = {c: {k: statistics.median(v) for k, v in d.items()} for c, d in out.items()}
        for c in clocks:
            res[c]["sampler"] = self.sampler_s
        return res

    def infer(self) -> dict:
        from pharl_lib.learning.inference import embed_clips

        times = []
        for _ in range(3):
            t0 = time.perf_counter()
            embed_clips(self.model, self.clips, batch_size=2 * self.tcfg.batch_size)
            times.append(time.perf_counter() - t0)
        return {"windows_per_s": len(self.clips) / statistics.median(times)}


def worker_main(args) -> int:
    w = Worker(args.profile, args.worker, args.threads, args.method, Path(args.data), args.prefetch)
    print(json.dumps({"ready": True, "host": w.host, "threads": w.torch.get_num_threads()}), flush=True)
    for line in sys.stdin:
        cmd = json.loads(line)
        if cmd["cmd"] == "quit":
            break
        res = getattr(w, cmd["cmd"])(*cmd.get("args", []))
        print(json.dumps(res), flush=True)
    return 0


# ----------------------------------------------------------------------------------------------- parent
class Proc:
    """A worker process: ``send`` a command, ``recv`` its JSON answer."""

    def __init__(self, args, path: str, threads: int, folder: Path):
        cmd = [sys.executable, str(Path(__file__).resolve()), "--worker", path, "--threads", str(threads),
               "--profile", args.profile, "--method", args.method, "--data", str(folder)]
        if args.prefetch:
            cmd.append("--prefetch")
        env = {**os.environ, "OMP_WAIT_POLICY": os.environ.get("OMP_WAIT_POLICY", "PASSIVE")}
        self.path, self.p = path, subprocess.Popen(cmd, stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True, env=env)
        self.info = self.recv()

    def send(self, name: str, *a) -> None:
        self.p.stdin.write(json.dumps({"cmd": name, "args": list(a)}) + "\n")
        self.p.stdin.flush()

    def recv(self) -> dict:
        line = self.p.stdout.readline()
        if not line:
            raise RuntimeError(f"bench worker ({self.path}) exited with {self.p.wait()}")
        return json.loads(line)

    def call(self, name: str, *a) -> dict:
        self.send(name, *a)
        return self.recv()

    def close(self) -> None:
        self.send("quit")
        self.p.wait(timeout=60)


def _abba(repeats: int):
    """The order of the two paths in each repeat: today fast, fast today, ..."""
    return [("today", "fast") if r % 2 == 0 else ("fast", "today") for r in range(repeats)]


def _summary(times: dict, windows: int, n_proc: int = 1) -> dict:
    """Per path: median windows/s per process and for all ``n_proc`` processes; CPU-seconds per step."""
    out = {}
    for path, blocks in times.items():
        per_proc = [windows / statistics.median(b["wall"] for b in blk) for blk in zip(*blocks)] if n_proc > 1 else None
        walls = [statistics.mean(b["wall"] for b in blk) if n_proc > 1 else blk["wall"] for blk in blocks]
        total = [sum(windows / b["wall"] for b in blk) if n_proc > 1 else windows / blk["wall"] for blk in blocks]
        out[path] = {"windows_per_s": statistics.median(total), "step_s": statistics.median(walls),
                     "windows_per_cpu_s": windows / statistics.median(
                         statistics.mean(b["cpu"] for b in blk) if n_proc > 1 else blk["cpu"] for blk in blocks),
                     "blocks_windows_per_s": total}
        if per_proc:
            out[path]["per_process_windows_per_s"] = per_proc
    pair = [f / t for t, f in zip(out["today"]["blocks_windows_per_s"], out["fast"]["blocks_windows_per_s"])]
    out["ratio"] = out["fast"]["windows_per_s"] / out["today"]["windows_per_s"]
    out["ratio_pairwise_median"] = statistics.median(pair)
    out["ratio_cpu"] = out["fast"]["windows_per_cpu_s"] / out["today"]["windows_per_cpu_s"]
    return out


def layout_1x2(args, folder: Path) -> dict:
    procs = {p: Proc(args, p, 2, folder) for p in PATHS}
    try:
        for p in procs.values():
            p.call("steps", args.block)                                    # warm-up
        times = {p: [] for p in PATHS}
        for order in _abba(args.repeats):
            for p in order:
                times[p].append(procs[p].call("steps", args.block))
        windows = times["fast"][0]["windows"]
        res = _summary(times, windows)
        for p, proc in procs.items():
            full = [b["wall"] for b in times[p]]
            bare = [proc.call("bare", args.block)["wall"] for _ in range(max(3, args.repeats // 2))]
            res[p]["bare_over_full"] = statistics.median(bare) / statistics.median(full)
            res[p]["stages_s"] = proc.call("stages", max(3, args.block))["wall"]
            res[p]["infer_windows_per_s"] = proc.call("infer")["windows_per_s"]
            res[p]["host"] = proc.info["host"]
        res["windows_per_step"] = windows
        return res
    finally:
        for p in procs.values():
            p.close()


def layout_2x1(args, folder: Path) -> dict:
    procs = {p: [Proc(args, p, 1, folder) for _ in range(2)] for p in PATHS}
    try:
        def pair(p):
            for w in procs[p]:
                w.send("steps", args.block)
            return [w.recv() for w in procs[p]]
        for p in PATHS:
            pair(p)                                                        # warm-up
        times = {p: [] for p in PATHS}
        for order in _abba(args.repeats):
            for p in order:
                times[p].append(pair(p))
        windows = times["fast"][0][0]["windows"]
        res = _summary(times, windows, n_proc=2)
        for p in PATHS:   # one worker at a time (its pair idle): the single-thread step's profile
            st = procs[p][0].call("stages", max(3, args.block))
            res[p]["stages_cpu_s"], res[p]["stages_s"] = st["cpu"], st["wall"]
        res["windows_per_step"] = windows
        return res
    finally:
        for ws in procs.values():
            for w in ws:
                w.close()


def _print_layout(name: str, res: dict, n_proc: int) -> None:
    print(f"layout {name}: {'one process, 2 threads' if n_proc == 1 else 'two single-thread processes side by side'}")
    for p in PATHS:
        r = res[p]
        extra = ""
        if "per_process_windows_per_s" in r:
            extra = "  per process " + " / ".join(f"{v:.1f}" for v in r["per_process_windows_per_s"])
        print(f"  {p:6s} {r['windows_per_s']:8.1f} windows/s{' total' if n_proc > 1 else ''}  "
              f"({1e3 * r['step_s']:.0f} ms/step{extra}; {r['windows_per_cpu_s']:.1f} windows per CPU-s)")
    print(f"  ratio fast/today {res['ratio']:.2f}  (median of per-pair ratios {res['ratio_pairwise_median']:.2f}; "
          f"per CPU-second {res['ratio_cpu']:.2f})")


def main(argv=None) -> dict | int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--profile", default="cpu", choices=["smoke", "cpu", "paper"])
    ap.add_argument("--method", default="pharl")
    ap.add_argument("--repeats", type=int, default=6, help="timed blocks per path and layout")
    ap.add_argument("--block", type=int, default=4, help="steps per timed block")
    ap.add_argument("--layouts", default="1x2,2x1", help="comma-separated: 1x2 (one process, 2 threads), 2x1")
    ap.add_argument("--prefetch", action="store_true", help="prepare the next views in a worker thread")
    ap.add_argument("--trajectories", type=int, default=32)
    ap.add_argument("--per-traj", type=int, default=6)
    ap.add_argument("--json", action="store_true", help="also print the figures as one JSON line")
    ap.add_argument("--worker", choices=list(PATHS), help=argparse.SUPPRESS)
    ap.add_argument("--threads", type=int, default=1, help=argparse.SUPPRESS)
    ap.add_argument("--data", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.worker:
        return worker_main(args)

    from pharl_lib.config import load_config

    cfg = load_config(args.profile)
    t = cfg.train
    layouts = [x.strip() for x in args.layouts.split(",") if x.strip()]
    res = {"profile": args.profile, "method": args.method, "prefetch": args.prefetch, "block": args.block,
           "repeats": args.repeats, "clip": [int(round(cfg.windows.length_s * cfg.windows.fps)), cfg.clips.height,
                                             cfg.clips.width], "width_mult": t.width_mult, "paths": PATHS}
    print(f"profile {args.profile}  method {args.method}  batch {t.batch_size} windows (x2 views)  clip F,H,W = "
          f"{res['clip'][0]},{res['clip'][1]},{res['clip'][2]}  width_mult {t.width_mult}  block {args.block} steps  "
          f"repeats {args.repeats}  prefetch {args.prefetch}  OMP_WAIT_POLICY "
          f"{os.environ.get('OMP_WAIT_POLICY', 'PASSIVE')}")
    print("today = " + ", ".join(f"{k}={v}" for k, v in PATHS["today"].items()) + "; fast = the trainer's defaults")
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        synthetic(cfg, args.trajectories, args.per_traj, folder)
        t0 = time.perf_counter()
        if "1x2" in layouts:
            res["1x2"] = r = layout_1x2(args, folder)
            _print_layout("1x2", r, 1)
            for p in PATHS:
                st = r[p]["stages_s"]
                print(f"  {p:6s} stages (ms)  " + "  ".join(f"{k} {1e3 * v:.1f}" for k, v in st.items())
                      + f"   bare/full {r[p]['bare_over_full']:.2f} (target >= 0.85)   inference "
                        f"{r[p]['infer_windows_per_s']:.0f} windows/s")
        if "2x1" in layouts:
            res["2x1"] = r = layout_2x1(args, folder)
            _print_layout("2x1", r, 2)
            for p in PATHS:
                st = r[p]["stages_cpu_s"]
                print(f"  {p:6s} one-thread step, CPU ms per stage  " + "  ".join(f"{k} {1e3 * v:.1f}" for k, v in st.items())
                      + f"  (sum {1e3 * sum(st.values()):.0f})")
        res["wall_s"] = time.perf_counter() - t0
    print(f"bench wall time {res['wall_s']:.0f} s")
    if args.json:
        print(json.dumps(res))
    return res


if __name__ == "__main__":
    out = main()
    sys.exit(out if isinstance(out, int) else 0)
