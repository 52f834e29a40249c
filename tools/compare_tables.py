"""Compare the CSV tables of two figure folders byte for byte (the `make identical` check).

    python tools/compare_tables.py figures artifacts/identical/figures

Every CSV of the second folder is compared with the file of the same name in the first; the script
prints one line per table and exits 1 when any differs or is missing from the first folder.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path


def compare(reference: Path, rerun: Path) -> dict[str, str]:
    """``{table name: "identical" | "differs" | "missing"}`` for every CSV in ``rerun``."""
    out = {}
    for f in sorted(rerun.glob("*.csv")):
        ref = reference / f.name
        out[f.name] = "missing" if not ref.exists() else (
            "identical" if ref.read_bytes() == f.read_bytes() else "differs")
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("reference", type=Path)
    ap.add_argument("rerun", type=Path)
    args = ap.parse_args(argv)
    res = compare(args.reference, args.rerun)
    for name, verdict in res.items():
        print(f"{verdict:>9s}  {name}")
    bad = [n for n, v in res.items() if v != "identical"]
    print(f"{len(res) - len(bad)} of {len(res)} CSV tables byte-identical")
    return 1 if bad or not res else 0


if __name__ == "__main__":
    sys.exit(main())
