"""Keep each ``notebooks/NN_name.ipynb`` and its jupytext pair ``notebooks/NN_name.py`` (py:percent) in sync.

    python tools/sync_notebooks.py [--check] [NOTEBOOK ...]        # make sync; default: every notebooks/NN_*.ipynb

The pairing is declared in ``notebooks/jupytext.toml``. The newer file of a pair updates the other, as
``jupytext --sync`` does: the inputs come from the newer side, the outputs always from the ``.ipynb``.
When the ``.ipynb`` is the newer side (after ``make paper``), what papermill adds and no author wrote is
removed from it first: the ``injected-parameters`` cell (the profile and datasets of the run are in the
first cell's output) and the empty ``tags`` lists it puts on every cell. ``--check`` writes nothing and
exits 1 when a pair's cells differ.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import jupytext
import nbformat
from jupytext.cli import jupytext as jupytext_cli

NB_DIR = Path(__file__).resolve().parent.parent / "notebooks"


def cells(path: Path) -> list[tuple[str, str, tuple]]:
    """(cell type, source, tags) of every cell, read through jupytext (either format)."""
    nb = jupytext.read(path)
    return [(c.cell_type, c.source.strip(), tuple(c.metadata.get("tags", ()))) for c in nb.cells]


def differences(ipynb: Path) -> list[str]:
    """Why ``ipynb`` and its ``.py`` pair are out of sync (empty when in sync)."""
    text = ipynb.with_suffix(".py")
    if not text.exists():
        return [f"{text.name} is missing"]
    a, b = cells(ipynb), cells(text)
    out = [f"{ipynb.name} has {len(a)} cells, {text.name} has {len(b)}"] if len(a) != len(b) else []
    out += [f"cell {i}: {x[0]} {x[1][:40]!r} != {y[0]} {y[1][:40]!r}"
            for i, (x, y) in enumerate(zip(a, b)) if x != y]
    return out


def tidy(ipynb: Path) -> bool:
    """Drop papermill's injected-parameters cell and empty tag lists; True when the file changed."""
    nb = nbformat.read(ipynb, as_version=4)
    keep = [c for c in nb.cells if "injected-parameters" not in c.metadata.get("tags", ())]
    changed = len(keep) != len(nb.cells)
    for c in keep:
        if c.metadata.get("tags", None) == []:
            del c.metadata["tags"]
            changed = True
    if changed:
        nb.cells = keep
        nbformat.write(nb, ipynb)
    return changed


def sync(ipynb: Path) -> None:
    text = ipynb.with_suffix(".py")
    if not ipynb.exists():
        jupytext_cli(["--sync", "--quiet", str(text)])
        return
    if not text.exists() or ipynb.stat().st_mtime >= text.stat().st_mtime:
        tidy(ipynb)
    jupytext_cli(["--sync", "--quiet", str(ipynb)])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--check", action="store_true", help="only report pairs that differ")
    ap.add_argument("notebooks", nargs="*", type=Path)
    args = ap.parse_args(argv)
    # every pair, and a new NN_name.py that has no .ipynb yet (jupytext --sync creates it)
    nbs = [nb.with_suffix(".ipynb") for nb in args.notebooks] or sorted(
        {p.with_suffix(".ipynb") for p in [*NB_DIR.glob("[0-9][0-9]_*.ipynb"), *NB_DIR.glob("[0-9][0-9]_*.py")]})
    bad = 0
    for nb in nbs:
        if args.check:
            diff = differences(nb)
            bad += bool(diff)
            for d in diff:
                print(f"{nb.name}: {d}", file=sys.stderr)
        else:
            sync(nb)
            print(f"{nb.name} <-> {nb.with_suffix('.py').name}")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
