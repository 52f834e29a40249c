"""Command line: ``python -m pharl_lib STAGE --profile P`` (DESIGN §4).

Stages: benchmark, windows, motion, contacts, labels, clips, train. A stage builds the stages it needs.
Any config field can be overridden with ``--set section.field=value`` (repeatable), e.g.
``python -m pharl_lib train --profile smoke --set train.epochs=3 --set simfall.seed=5``.
"""
from __future__ import annotations

import argparse
import json
import sys

from . import pipeline
from .config import ConfigError, load_config

STAGES = ("benchmark", "windows", "motion", "contacts", "labels", "clips", "train")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m pharl_lib", description=__doc__.splitlines()[0])
    ap.add_argument("stage", choices=STAGES)
    ap.add_argument("--profile", default=None, help="smoke | cpu | paper (PHARL_PROFILE overrides)")
    ap.add_argument("--datasets", default=None, help="comma-separated: simfall,le2i,urfd,caucafall,gmdcsa24")
    ap.add_argument("--method", default="pharl", help="train: method name (pharl, pharl-binary, vanilla, ...)")
    ap.add_argument("--seed", type=int, default=0, help="train: seed")
    ap.add_argument("--label-mode", default=None, help="train: union | window | continuation | trajectory")
    ap.add_argument("--set", dest="sets", action="append", default=[], metavar="SECTION.FIELD=VALUE",
                    help="override one config field (repeatable), e.g. --set train.epochs=3")
    args = ap.parse_args(argv)
    overrides: dict = {}
    if args.datasets:
        overrides["data"] = {"datasets": [d.strip() for d in args.datasets.split(",") if d.strip()]}
    if args.label_mode:
        overrides["train"] = {"label_mode": args.label_mode}
    try:
        cfg = load_config(args.profile, overrides, sets=args.sets)
    except ConfigError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    if args.stage == "benchmark":
        idx = pipeline.benchmark(cfg)
        print(idx.groupby(["dataset", "split"]).size().unstack(fill_value=0).to_string())
    elif args.stage == "windows":
        w = pipeline.windows(cfg)
        print(w.groupby(["dataset", "split"]).size().unstack(fill_value=0).to_string())
    elif args.stage == "motion":
        print(pipeline.motion(cfg))
    elif args.stage == "contacts":
        print(pipeline.contacts(cfg))
    elif args.stage == "labels":
        lab = pipeline.labels(cfg)
        print(lab.groupby("split")[cfg.train.label_mode].value_counts().unstack(fill_value=0).to_string())
    elif args.stage == "clips":
        arr = pipeline.clips(cfg)
        print(f"clips {arr.shape} {arr.dtype}")
    elif args.stage == "train":
        m = pipeline.train(cfg, args.method, args.seed)
        print(json.dumps({k: m["best"]["test"]["metrics"] for k in ["best"]}, indent=1, default=str))
    return 0


if __name__ == "__main__":
    sys.exit(main())
