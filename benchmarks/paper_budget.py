"""What `make paper` costs in a profile, from the seconds every cached run recorded.

Each run's ``metrics.json`` keeps the seconds it spent training (``train.history[*].time_s``) and
evaluating (``seconds.evaluate``), measured when it ran. This sums them over the runs `make runs` trains
(the Makefile's RUN_METHODS x the profile's seeds), says which runs are missing, and divides by the number
of processes `make runs` uses side by side. It is a ledger of measured parts, not a wall-clock measurement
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
from pharl_lib.paths import REPO, read_json


def run_methods() -> list[str]:
    """RUN_METHODS from the Makefile (the one list `make runs` trains)."""
    m = re.search(r"^RUN_METHODS \?= (.+)$", (REPO / "Makefile").read_text(), re.M)
    return m.group(1).strip().split(",")


def ledger(cfg) -> pd.DataFrame:
    """One row per (method, seed) of `make runs`: its recorded training and evaluation seconds (NaN when
    it has not run under ``cfg``'s evaluation settings)."""
    lab = pipeline.labels(cfg, progress=False)
    rows = []
    for method in run_methods():
        for seed in cfg.train.seeds:
            f = pipeline.eval_dir(cfg, method, seed, lab) / "metrics.json"
            m = read_json(f) if f.exists() else None
            rows.append({"method": method, "seed": seed,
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
    per = t.groupby("method", sort=False)[["train_s", "evaluate_s"]].median().round(0)
    print(f"profile {args.profile}: {len(t)} runs ({t.train_s.notna().sum()} measured), median seconds per run:")
    print(per.to_string())
    missing = t[t.train_s.isna()]
    if len(missing):
        print("not yet run:", ", ".join(f"{r.method}/{r.seed}" for r in missing.itertuples()))
    done = t.dropna()
    total = float((done.train_s + done.evaluate_s).sum())
    est = total + (len(missing) * float((done.train_s + done.evaluate_s).median()) if len(done) else 0.0)
    print(f"measured run seconds: {total / 60:.0f} min on one core; with the missing runs at the median: "
          f"{est / 60:.0f} min; over {args.parts} processes side by side: {est / 60 / args.parts:.0f} min")


if __name__ == "__main__":
    main()
