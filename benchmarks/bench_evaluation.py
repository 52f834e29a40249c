"""Cost of a run's evaluation (pipeline.runs.evaluate_run) and what the probes' train subsample changes.

    MUJOCO_GL=egl .venv/bin/python -m benchmarks.bench_evaluation --profile cpu --method pharl --seed 0 \
        --variants before,after --cprofile
    MUJOCO_GL=egl .venv/bin/python -m benchmarks.bench_evaluation --profile cpu SETS... \
        --method random,supervised,pharl,vanilla --variants full,after

Variants of one run's evaluation (the run must be trained; its data stages are read, never built anew):

- ``before``: the code before ``evaluation.probe_max_windows``: probes fitted on the whole train split, the
  solver's BLAS threads not limited;
- ``full``: the whole train split (``probe_max_windows=0``), one BLAS thread (the same numbers as ``before``);
- ``after``: the profile's ``probe_max_windows`` (or ``--cap``), one BLAS thread.

A variant whose evaluation is already stored under its evaluation key (``train`` wrote it) is read, with the
``seconds.evaluate`` it recorded, unless ``--recompute``; the others run ``evaluate_run`` into ``--out``.
Prints seconds per run and variant, and for ``--split``/``--target`` each metric's change from the first
variant to the last beside that run's bootstrap 95 % interval width (``ci`` hi - lo of the first).
``--cprofile`` profiles every variant it computes and prints the cost of each stage (cumulative seconds).
"""
from __future__ import annotations

import argparse
import cProfile
import dataclasses
import json
import pstats
import tempfile
import time
from pathlib import Path

from pharl_lib import paths
from pharl_lib.config import load_config
from pharl_lib.evaluation import probes as PR
from pharl_lib.pipeline import runs
from pharl_lib.pipeline.evaluation_world import eval_world
from pharl_lib.pipeline.stages import benchmark, clips, labels

SHOWN = ("spearman_rho", "poa_macro", "contact_ap", "contact_auc", "fall_auc", "pcr", "kendall_tau")
# (label, function name, file suffix): the stages of evaluate_run in the profile table
STAGES = [("embed (training world + evaluation world)", "embed", "learning/inference.py"),
          ("probes: grouped CV (select_probe_C)", "select_probe_C", "evaluation/probes.py"),
          ("probes: all (CV + refit)", "fit_linear_probe", "evaluation/probes.py"),
          ("severity axis", "severity_axis", "evaluation/metrics.py"),
          ("PCR block sums (O(n^2), every split)", "block_distance_sums", "evaluation/metrics.py"),
          ("k-NN consistency", "knn_consistency", "evaluation/metrics.py"),
          ("bootstrap resamples", "__call__", "evaluation/resample.py"),
          ("same-trajectory NN rate", "same_trajectory_nn_rate", "evaluation/metrics.py"),
          ("evaluate() in all", "evaluate", "evaluation/protocol.py"),
          ("evaluate_run in all", "evaluate_run", "pipeline/runs.py")]


def variant_cfg(cfg, name: str, cap: int | None):
    if name in ("before", "full"):
        return dataclasses.replace(cfg, evaluation=dataclasses.replace(cfg.evaluation, probe_max_windows=0))
    if name == "after":
        return cfg if cap is None else dataclasses.replace(
            cfg, evaluation=dataclasses.replace(cfg.evaluation, probe_max_windows=cap))
    raise SystemExit(f"unknown variant {name!r}: before, full or after")


def stage_table(prof: cProfile.Profile) -> list[tuple[str, float, int]]:
    st = pstats.Stats(prof).stats
    out = []
    for label, fn, suffix in STAGES:
        hits = [(v[3], v[1]) for (f, _, name), v in st.items() if name == fn and f.endswith(suffix)]
        out.append((label, sum(h[0] for h in hits), sum(h[1] for h in hits)))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--profile", default="cpu")
    ap.add_argument("--set", action="append", default=[], dest="sets", metavar="SECTION.FIELD=VALUE")
    ap.add_argument("--method", default="pharl")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--variants", default="full,after", help="comma-separated: before, full, after")
    ap.add_argument("--cap", type=int, default=None, help="probe_max_windows of 'after' (default: the profile's)")
    ap.add_argument("--split", default="world")
    ap.add_argument("--target", default="union,gt_union")
    ap.add_argument("--recompute", action="store_true", help="never read a stored evaluation")
    ap.add_argument("--cprofile", action="store_true")
    ap.add_argument("--out", default=None, help="where computed evaluations go (default: a temporary folder)")
    ap.add_argument("--json", default=None, help="also write the results here")
    args = ap.parse_args()
    cfg = load_config(args.profile, sets=args.sets)
    variants = args.variants.split(",")
    out_root = Path(args.out or tempfile.mkdtemp(prefix="bench_eval_"))
    index = benchmark(cfg, progress=False)
    lab = labels(cfg, index, progress=False)
    clip_arr = clips(cfg, index, lab)
    _, wlab, wclips = eval_world(cfg, progress=False)
    n_train = int((lab.split == "train").sum())
    print(f"profile {args.profile} {' '.join(args.sets)}: {len(index)} trajectories, {len(lab)} windows "
          f"({n_train} train), evaluation world {len(wlab)} windows; after = probe_max_windows "
          f"{variant_cfg(cfg, 'after', args.cap).evaluation.probe_max_windows}")
    report = {}
    for method in args.method.split(","):
        rdir = runs.run_dir(cfg, method, args.seed)
        if not (rdir / "best.pt").exists():
            raise SystemExit(f"{method} seed {args.seed} is not trained ({rdir})")
        got = {}
        for v in variants:
            vcfg = variant_cfg(cfg, v, args.cap)
            stored = runs.eval_dir(vcfg, method, args.seed, lab) / "metrics.json"
            if v != "before" and stored.exists() and not args.recompute:
                m = paths.read_json(stored)
                got[v] = {"res": m["best"], "seconds": m["seconds"]["evaluate"], "source": "stored"}
                continue
            threads = PR.PROBE_BLAS_THREADS
            PR.PROBE_BLAS_THREADS = None if v == "before" else threads   # None: threadpoolctl limits nothing
            prof = cProfile.Profile() if args.cprofile else None
            try:
                t0 = time.perf_counter()
                if prof:
                    prof.enable()
                res = runs.evaluate_run(vcfg, rdir, lab, clip_arr, wlab, wclips, args.seed,
                                        out_dir=out_root / method / v)
                if prof:
                    prof.disable()
                secs = time.perf_counter() - t0
            finally:
                PR.PROBE_BLAS_THREADS = threads
            got[v] = {"res": json.loads(json.dumps(res["best"])), "seconds": secs, "source": "computed"}
            if prof:
                print(f"\n{method} / {v}: cProfile, cumulative seconds (calls)")
                for label, cum, calls in stage_table(prof):
                    print(f"  {label:<44} {cum:8.1f}  ({calls})")
        print(f"\n{method} seed {args.seed}: seconds per evaluation "
              + ", ".join(f"{v} {g['seconds']:.0f} ({g['source']})" for v, g in got.items()))
        first, last = variants[0], variants[-1]
        rows = {}
        for target in args.target.split(","):
            a, b = got[first]["res"][target][args.split], got[last]["res"][target][args.split]
            print(f"  {target}/{args.split}: metric, {first}, {last}, delta, CI width ({first}), |delta|/width")
            for name in SHOWN:
                x, y = a["metrics"][name], b["metrics"][name]
                w = a["ci"][name]["hi"] - a["ci"][name]["lo"]
                rows[f"{target}/{name}"] = {"first": x, "last": y, "delta": y - x, "ci_width": w}
                print(f"    {name:<13} {x:8.4f} {y:8.4f} {y - x:+8.4f} {w:8.4f} {abs(y - x) / w:6.3f}")
        report[method] = {"seconds": {v: g["seconds"] for v, g in got.items()},
                          "source": {v: g["source"] for v, g in got.items()}, "deltas": rows,
                          "probe": {v: g["res"][args.target.split(",")[0]][args.split]["settings"]["probe"]
                                    for v, g in got.items()}}
    if args.json:
        Path(args.json).write_text(json.dumps(report, indent=1, default=float))


if __name__ == "__main__":
    main()
