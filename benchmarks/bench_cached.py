"""Wall time of fully cached calls: what a notebook or the CLI pays when every stage and run is built.

Times (median of ``--repeats``):
- ``python -m pharl_lib train --profile P --method M --seed S`` as a fresh process (imports included);
- ``pipeline.paired_table(cfg, M, OTHERS, SEEDS)`` in this process (notebook 04's paired table when the
  defaults are used), after one warm-up call so the bootstrap cache of a previous call is not what is timed.

Every run must exist already (``make runs``): a missing one would be trained inside the timing, so the script
checks first and stops. Run it against another checkout with ``PYTHONPATH=/other/checkout``.

    python -m benchmarks.bench_cached --profile cpu --method pharl --others vanilla,hnm,bt,simsiam,cd,mgc --seeds 0,1,2
"""
from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import time


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--profile", default="cpu")
    ap.add_argument("--method", default="pharl")
    ap.add_argument("--others", default="vanilla,hnm,bt,simsiam,cd,mgc")
    ap.add_argument("--seeds", default="0,1,2")
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    os.environ.setdefault("MUJOCO_GL", "egl")
    from pharl_lib import pipeline
    from pharl_lib.config import load_config

    cfg = load_config(args.profile)
    seeds = [int(s) for s in args.seeds.split(",")]
    others = [m for m in args.others.split(",") if m]
    missing = [(m, s) for m in [args.method, *others] for s in seeds if not pipeline.is_evaluated(cfg, m, s)]
    if missing:
        print(f"not cached under {args.profile}: {missing}; run make runs first", file=sys.stderr)
        return 2
    cli = [sys.executable, "-m", "pharl_lib", "train", "--profile", args.profile, "--method", args.method,
           "--seed", str(seeds[0])]
    t_cli = []
    for _ in range(args.repeats):
        t0 = time.perf_counter()
        subprocess.run(cli, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        t_cli.append(time.perf_counter() - t0)
    pipeline.paired_table(cfg, args.method, others, seeds)        # warm-up: imports, worker start
    t_pair = []
    for _ in range(args.repeats):
        t0 = time.perf_counter()
        pipeline.paired_table(cfg, args.method, others, seeds)
        t_pair.append(time.perf_counter() - t0)
    print(f"cached `train` CLI ({args.method}, seed {seeds[0]}): median {statistics.median(t_cli):.2f} s "
          f"of {args.repeats} ({', '.join(f'{t:.2f}' for t in t_cli)})")
    print(f"cached paired_table ({args.method} vs {','.join(others)}, seeds {args.seeds}): median "
          f"{statistics.median(t_pair):.2f} s of {args.repeats} ({', '.join(f'{t:.2f}' for t in t_pair)})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
