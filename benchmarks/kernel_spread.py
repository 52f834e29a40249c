"""How far one run moves when only the CPU's kernels move, against how far it moves between seeds.

Two artifacts roots hold the same runs of a profile: ``--base``, trained as this machine trains, and
``--moved``, trained with the kernels moved (e.g. ``ONEDNN_MAX_CPU_ISA=AVX2 ATEN_CPU_CAPABILITY=avx2`` on an
AVX-512 machine, ``make numerics``' setting; the data stages can be shared by linking them). For each method
it prints, per metric on the evaluation world: seed ``--seed`` in both roots, their difference, and the spread
of ``--seeds`` in the base root (sample sd and range).

    PHARL_ARTIFACTS=... ONEDNN_MAX_CPU_ISA=AVX2 ATEN_CPU_CAPABILITY=avx2 \\
        python -m pharl_lib train --profile cpu --method pharl,supervised,random --seed 0    # the moved runs
    python -m benchmarks.kernel_spread --base ROOT --moved ROOT2 [--methods pharl,supervised,random]
"""
from __future__ import annotations

import argparse
import os

import numpy as np
import pandas as pd

from pharl_lib import paths, pipeline
from pharl_lib.config import load_config

METRICS = ("spearman_rho", "poa_macro", "contact_auc", "fall_auc", "kendall_tau")


def world_metrics(root: str, cfg, method: str, seed: int, target: str) -> dict:
    """The run's evaluation-world metrics for ``target`` from the artifacts ``root``."""
    old = os.environ.get("PHARL_ARTIFACTS")
    os.environ["PHARL_ARTIFACTS"] = root
    try:
        m = paths.read_json(pipeline.eval_dir(cfg, method, seed) / "metrics.json")
    finally:
        if old is None:
            os.environ.pop("PHARL_ARTIFACTS", None)
        else:
            os.environ["PHARL_ARTIFACTS"] = old
    return m["best"][target]["world"]["metrics"]


def spread_table(base: str, moved: str, methods, seed: int, seeds, profile: str = "cpu") -> pd.DataFrame:
    cfg = load_config(profile)
    rows = []
    for method in methods:
        for target in ("union", "gt_union"):
            b = world_metrics(base, cfg, method, seed, target)
            k = world_metrics(moved, cfg, method, seed, target)
            per_seed = [world_metrics(base, cfg, method, s, target) for s in seeds]
            for metric in METRICS:
                if metric not in b:
                    continue
                vals = np.array([p[metric] for p in per_seed], float)
                rows.append({"method": method, "target": target, "metric": metric, "base": b[metric],
                             "kernels_moved": k[metric], "kernel_delta": k[metric] - b[metric],
                             "seed_sd": float(np.std(vals, ddof=1)) if len(vals) > 1 else np.nan,
                             "seed_range": float(np.ptp(vals))})
    return pd.DataFrame(rows)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--base", required=True, help="artifacts root of the runs as this machine trains them")
    ap.add_argument("--moved", required=True, help="artifacts root of the same runs trained with the kernels moved")
    ap.add_argument("--methods", default="pharl,supervised,random")
    ap.add_argument("--seed", type=int, default=0, help="the seed trained in both roots")
    ap.add_argument("--seeds", default="0,1,2", help="the base root's seeds for the seed spread")
    ap.add_argument("--profile", default="cpu")
    args = ap.parse_args(argv)
    df = spread_table(args.base, args.moved, args.methods.split(","), args.seed,
                      [int(s) for s in args.seeds.split(",")], args.profile)
    pd.set_option("display.width", 200)
    print(df.round(4).to_string(index=False))
    rho = df[(df.metric == "spearman_rho")]
    print(f"\nSpearman rho: |kernel delta| median {rho.kernel_delta.abs().median():.4f}, max "
          f"{rho.kernel_delta.abs().max():.4f}; seed sd median {rho.seed_sd.median():.4f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
