"""``python -m pharl_lib.data.readers NAME ROOT [--counting paper] [--report out.csv]``: read one dataset,
print its Table 1 row (total / fall / no-fall), the report's action counts, and optionally save the report."""
from __future__ import annotations

import argparse

import pandas as pd

from . import READERS, read_dataset, table1


def main(argv=None):
    ap = argparse.ArgumentParser(prog="python -m pharl_lib.data.readers", description=__doc__)
    ap.add_argument("name", choices=READERS)
    ap.add_argument("root")
    ap.add_argument("--counting", default=None, help="le2i only: annotations (default) or paper")
    ap.add_argument("--report", default=None, help="write the report CSV here")
    ap.add_argument("--show-report", action="store_true", help="print every report row")
    args = ap.parse_args(argv)
    opts = {"counting": args.counting} if args.counting else {}
    idx, rep = read_dataset(args.name, args.root, **opts)
    counting = args.counting or "annotations"
    print(f"Table 1 ({args.name}, counting: {counting}; trajectories read from disk)")
    print(table1(idx, counting).to_string(index=False))
    if args.name == "gmdcsa24":
        from .gmdcsa24 import annotation_counts
        ac = annotation_counts(args.root)
        listed = ac.groupby("class")["listed"].sum()
        print(f"clips listed in the annotation CSVs: total {int(listed.sum())}, fall {int(listed.get('Fall', 0))}, "
              f"no-fall {int(listed.get('ADL', 0))}")
    print("report:", {k: int(v) for k, v in rep["action"].value_counts().items()})
    if args.show_report and len(rep):
        with pd.option_context("display.max_rows", None, "display.max_colwidth", 120, "display.width", 250):
            print(rep.to_string(index=False))
    if args.report:
        rep.to_csv(args.report, index=False)


if __name__ == "__main__":
    main()
