"""Labelling throughput on a Dask LocalCluster with 1 and with 2 workers (and their ratio).

Each job is one trajectory of the ``contacts`` stage (``pipeline.contacts_job``: retarget, tracking
simulation and window-boundary continuations, result written atomically), submitted through
``executors.run_jobs`` exactly as ``python -m pharl_lib contacts --executor dask://HOST:PORT`` does.
Test motion: :func:`pharl_lib.physics.synthetic_fall.synthetic_fall` (falls in four directions and
non-falls), so no SimFall generation is needed. Throughput = seconds of video labelled per wall-clock second; every worker is
single-threaded. The outputs of both runs are compared byte for byte (the jobs' timing fields blanked).

    .venv/bin/python -m benchmarks.bench_dask_labels [--trajectories 8] [--duration 4] [--workers 1,2]
"""
from __future__ import annotations

import argparse
import logging
import re
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

import pharl_lib  # noqa: F401  (MUJOCO_GL before mujoco)
from pharl_lib import load_config
from pharl_lib.data.windows import make_windows
from pharl_lib.executors import run_jobs
from pharl_lib.motion import save_motion
from pharl_lib.physics.synthetic_fall import synthetic_fall
from pharl_lib.pipeline import contacts_job

DIRECTIONS = ("backward", "forward", "left", "right")
TIMING = re.compile(rb'"(cpu_s|sim_wall_s)": [0-9.e+-]+')   # a job's own timings differ between any two runs


def make_jobs(cfg, n: int, duration_s: float, folder: Path, out: Path):
    import pandas as pd

    rows, seconds = [], 0.0
    for k in range(n):
        fall = k % 4 != 3
        s = synthetic_fall(duration_s=duration_s, direction=DIRECTIONS[k % 4], seed=k, fall=fall, fps=15.0)
        j = s["joints"].astype(np.float32)
        save_motion(folder / f"b{k:03d}.npz", j, np.ones(j.shape[:2], np.float32), s["fps"], "external:bench")
        rows.append({"traj_id": f"b{k:03d}", "dataset": "le2i", "fps": s["fps"], "n_frames": len(j), "fall": fall,
                     "split": "train", "meta": ""})
        seconds += len(j) / s["fps"]
    win = make_windows(pd.DataFrame(rows), cfg.windows)
    jobs = [(tid, folder / f"{tid}.npz", [(int(a), int(b)) for a, b in zip(w.t0, w.t1)], cfg, out / f"{tid}.json")
            for tid, w in win.groupby("traj_id", sort=True)]
    return jobs, seconds


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trajectories", type=int, default=8)
    ap.add_argument("--duration", type=float, default=4.0, help="seconds of video per trajectory")
    ap.add_argument("--workers", default="1,2")
    ap.add_argument("--profile", default="cpu")
    args = ap.parse_args()
    from distributed import LocalCluster

    cfg = load_config(args.profile, {"physics": {"workers": 1}})
    tmp = Path(tempfile.mkdtemp(prefix="bench-dask-"))
    rates, outputs = {}, {}
    for n_workers in [int(x) for x in args.workers.split(",")]:
        out = tmp / f"out{n_workers}"
        out.mkdir()
        jobs, seconds = make_jobs(cfg, args.trajectories, args.duration, tmp, out)
        with LocalCluster(n_workers=n_workers, threads_per_worker=1, processes=True, dashboard_address=None,
                          silence_logs=logging.ERROR) as cluster:
            spec = "dask://" + cluster.scheduler_address.replace("tcp://", "")
            list(run_jobs(contacts_job, jobs[:n_workers], spec))          # warm-up: imports, model build
            for f in out.glob("*.json"):
                f.unlink()
            t0 = time.perf_counter()
            errors = [e for _, _, e in run_jobs(contacts_job, jobs, spec) if e is not None]
            wall = time.perf_counter() - t0
        rates[n_workers] = seconds / wall
        outputs[n_workers] = {p.name: TIMING.sub(rb'"\1": 0', p.read_bytes()) for p in sorted(out.glob("*.json"))}
        print(f"{n_workers} worker(s): {len(jobs)} trajectories, {seconds:.1f} s of video in {wall:.1f} s wall "
              f"-> {rates[n_workers]:.2f} video-s/s{'' if not errors else f' ({len(errors)} errors)'}")
    ks = sorted(rates)
    if len(ks) >= 2:
        print(f"ratio {ks[-1]} / {ks[0]} workers: {rates[ks[-1]] / rates[ks[0]]:.2f}x")
        same = all(outputs[k] == outputs[ks[0]] for k in ks)
        print(f"outputs byte-identical across worker counts (timing fields aside): {same}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
