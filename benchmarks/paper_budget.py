"""What `make paper` costs in a profile, from the seconds every cached run recorded.

Each run's ``metrics.json`` keeps the seconds it spent training (``train.history[*].time_s``) and
evaluating (``seconds.evaluate``), measured when it ran. This sums them over the runs `make runs` trains
(the Makefile's RUN_METHODS x the profile's seeds on the shared schedule, and each tuned method at its chosen
cell x RUN_BEST_SEEDS, ``pharl_lib/pipeline/schedules.py``), says which runs are missing
(estimated from the median measured seconds per epoch), and divides by the number of processes `make runs`
uses side by side. It is a ledger of measured parts, not a wall-clock measurement
of `make paper`: the runs were timed under whatever load the machine had then, and the data stages and
notebooks come on top (their own lines below).

    .venv/bin/python -m benchmarks.paper_budget [--profile cpu] [--parts 2]
"""
from __future__ import annotations

import argparse
import re

import numpy as np
import pandas as pd

from pharl_lib import load_config, pipeline
from pharl_lib.pipeline import schedules
from pharl_lib.paths import REPO, read_json


def make_list(name: str) -> list[str]:
    """A comma-separated ``NAME ?= a,b`` of the Makefile (RUN_METHODS, RUN_BEST_SEEDS: what `make runs` trains)."""
    m = re.search(rf"^{name} \?=(.*)$", (REPO / "Makefile").read_text(), re.M)
    return [x for x in m.group(1).strip().split(",") if x]


def ledger(cfg) -> pd.DataFrame:
    """One row per (schedule, method, seed) of `make runs`: its recorded training and evaluation seconds (NaN
    when it has not run under ``cfg``'s evaluation settings) and its epochs. The shared schedule for the
    profile's seeds, each method's chosen cell for RUN_BEST_SEEDS."""
    lab = pipeline.labels(cfg, progress=False)
    best_seeds = [int(s) for s in make_list("RUN_BEST_SEEDS")]
    chosen = schedules.chosen_overrides(profile=cfg.profile) if best_seeds else {}
    rows = []
    for sched, seeds in (("shared", list(cfg.train.seeds)), ("best", best_seeds)):
        for method in make_list("RUN_METHODS"):
            mcfg = schedules.schedule_config(cfg, method, sched, chosen)
            if mcfg is None:
                continue
            for seed in seeds:
                f = pipeline.eval_dir(mcfg, method, seed, lab) / "metrics.json"
                m = read_json(f) if f.exists() else None
                rows.append({"schedule": sched, "method": method, "seed": seed, "epochs": mcfg.train.epochs,
                             "train_s": pipeline.train_seconds(m) if m else np.nan,
                             "evaluate_s": m["seconds"]["evaluate"] if m else np.nan})
    return pd.DataFrame(rows)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--profile", default="cpu")
    ap.add_argument("--parts", type=int, default=2, help="processes side by side (make runs' RUN_PARTS)")
    args = ap.parse_args()
    cfg = load_config(args.profile)
    t = ledger(cfg)
    per = t.groupby(["schedule", "method", "epochs"], sort=False)[["train_s", "evaluate_s"]].median().round(0)
    print(f"profile {args.profile}: {len(t)} runs ({t.train_s.notna().sum()} measured), median seconds per run:")
    print(per.to_string())
    missing = t[t.train_s.isna()]
    if len(missing):
        print("not yet run:", ", ".join(f"{r.method}/{r.seed} ({r.schedule})" for r in missing.itertuples()))
    done = t.dropna()
    total = float((done.train_s + done.evaluate_s).sum())
    # a missing run: its epochs at the median measured seconds per epoch, plus the median scoring
    per_epoch = float((done.train_s / done.epochs).median()) if len(done) else np.nan
    est = total + float((missing.epochs * per_epoch + done.evaluate_s.median()).sum()) if len(missing) else total
    print(f"measured run seconds: {total / 60:.0f} min on one core; with the missing runs at the median per epoch: "
          f"{est / 60:.0f} min; over {args.parts} processes side by side: {est / 60 / args.parts:.0f} min")


if __name__ == "__main__":
    main()
