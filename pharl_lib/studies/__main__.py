"""``python -m pharl_lib.studies``: list the studies (name, command, the first paragraph of its docstring).

``--names`` prints the names alone, one per line (what ``make studies STUDY=all`` runs in turn).
The docstrings are read from the source, so listing imports none of the studies.
"""
from __future__ import annotations

import argparse
import ast
import textwrap
from pathlib import Path

from . import STUDIES


def summary(name: str) -> str:
    """The first paragraph of study ``name``'s module docstring, on one line."""
    src = Path(__file__).with_name(f"{name}.py")
    doc = ast.get_docstring(ast.parse(src.read_text(), str(src))) or ""
    return " ".join(doc.split("\n\n")[0].split())


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m pharl_lib.studies", description=__doc__.splitlines()[0])
    ap.add_argument("--names", action="store_true", help="print the study names only")
    args = ap.parse_args(argv)
    if args.names:
        print("\n".join(STUDIES))
        return 0
    print("studies (docs/studies.md); run one with `make studies STUDY=NAME ARGS=\"...\"` or the command shown:")
    for name in STUDIES:
        print(f"  python -m pharl_lib.studies.{name}")
        print(textwrap.fill(summary(name), width=110, initial_indent=" " * 6, subsequent_indent=" " * 6))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
