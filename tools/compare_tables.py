"""Compare the CSV tables of two figure folders (the `make identical` check): byte for byte, or cell by cell.

    python tools/compare_tables.py figures artifacts/identical/figures            # the same machine
    python tools/compare_tables.py --numeric figures artifacts/identical/figures  # another machine

Every CSV of the second folder (the re-run) is compared with the file of the same name in the first.

Byte mode (the default; the same machine runs the same float path): one line per table; exits 1 when any
differs or is missing from the first folder.

Numeric mode (``--numeric``; another CPU rounds the training runs' sums differently): each cell against its
column's tolerance in ``tools/table_tolerances.csv`` (the first row whose ``table`` and ``column`` patterns
match: |a - b| <= atol + rtol * |a|; ``inf`` leaves a column out, text cells must be equal, NaN equals NaN).
Rows are matched by position (the tables are written in a fixed order) and named by their leading text
cells. Prints one line per table and the largest differences (file, row, column, a, b, |diff|, tol); exits
1 when any cell exceeds its tolerance or a table is missing from the first folder, 2 when two tables of
one name differ in shape or columns (the message names the file and the column) or an input is unreadable.
"""
from __future__ import annotations

import argparse
import fnmatch
import math
import sys
from dataclasses import dataclass
from pathlib import Path

TOLERANCES = Path(__file__).resolve().parent / "table_tolerances.csv"


def compare(reference: Path, rerun: Path) -> dict[str, str]:
    """``{table name: "identical" | "differs" | "missing"}`` for every CSV in ``rerun``."""
    out = {}
    for f in sorted(rerun.glob("*.csv")):
        ref = reference / f.name
        out[f.name] = "missing" if not ref.exists() else (
            "identical" if ref.read_bytes() == f.read_bytes() else "differs")
    return out


# ------------------------------------------------------------------------------------------- numeric mode
class BadInput(ValueError):
    """Tables that cannot be compared cell by cell (shape, columns, an unreadable file): exit 2."""


@dataclass(frozen=True)
class Tolerance:
    table: str      # glob on the file name
    column: str     # glob on the column name
    atol: float
    rtol: float
    basis: str      # where the value comes from (measured, derived, placeholder)

    def of(self, a: float) -> float:
        return self.atol + self.rtol * abs(a)


@dataclass(frozen=True)
class Cell:
    table: str
    row: str
    column: str
    a: object
    b: object
    diff: float     # |a - b|; inf for unequal text or a NaN against a number
    tol: float

    @property
    def exceeds(self) -> bool:
        return self.diff > self.tol

    @property
    def ratio(self) -> float:
        """|diff| / tol: how much of its tolerance the cell uses (inf where tol is 0 and it differs)."""
        if self.diff == 0:
            return 0.0
        return self.diff / self.tol if self.tol > 0 else math.inf


def read_tolerances(path: Path = TOLERANCES) -> list[Tolerance]:
    """The rows of a tolerance table (``table,column,atol,rtol,basis``; ``#`` lines are comments)."""
    import pandas as pd

    try:
        df = pd.read_csv(path, comment="#", dtype={"table": str, "column": str, "basis": str})
    except (OSError, ValueError) as e:
        raise BadInput(f"{path}: cannot read the tolerance table ({e})") from None
    missing = {"table", "column", "atol", "rtol", "basis"} - set(df.columns)
    if missing:
        raise BadInput(f"{path}: the tolerance table has no column {sorted(missing)[0]!r}")
    out = []
    for i, r in df.iterrows():
        try:
            atol, rtol = float(r["atol"]), float(r["rtol"])
        except (TypeError, ValueError):
            raise BadInput(f"{path}: row {i + 1} ({r['table']}, {r['column']}): atol and rtol must be numbers") from None
        if not (atol >= 0 and rtol >= 0):
            raise BadInput(f"{path}: row {i + 1} ({r['table']}, {r['column']}): atol and rtol must be >= 0")
        out.append(Tolerance(str(r["table"]), str(r["column"]), atol, rtol, str(r["basis"])))
    if not out or (out[-1].table, out[-1].column) != ("*", "*"):
        raise BadInput(f"{path}: the last row must be the catch-all '*,*'")
    return out


def tolerance_for(tolerances: list[Tolerance], table: str, column: str) -> Tolerance:
    """The first row whose patterns match ``table`` and ``column``."""
    return next(t for t in tolerances
                if fnmatch.fnmatchcase(table, t.table) and fnmatch.fnmatchcase(column, t.column))


def _read(path: Path):
    import pandas as pd

    try:
        return pd.read_csv(path, keep_default_na=True)
    except (OSError, ValueError) as e:
        raise BadInput(f"{path}: cannot read the table ({e})") from None


def _check_same_shape(name: str, a, b) -> None:
    ca, cb = list(a.columns), list(b.columns)
    if ca != cb:
        only_a = [c for c in ca if c not in cb]
        only_b = [c for c in cb if c not in ca]
        if only_a:
            raise BadInput(f"{name}: column {only_a[0]!r} is in the reference but not in the re-run")
        if only_b:
            raise BadInput(f"{name}: column {only_b[0]!r} is in the re-run but not in the reference")
        first = next(x for x, y in zip(ca, cb) if x != y)
        raise BadInput(f"{name}: the columns are in another order (reference has {first!r} where the re-run "
                       f"has {cb[ca.index(first)]!r})")
    if len(a) != len(b):
        raise BadInput(f"{name}: {len(a)} rows in the reference, {len(b)} in the re-run")


def _row_names(df) -> list[str]:
    """``row i (col=value, ...)``: the leading text columns, or (a table that starts with a number) the first
    column and the text columns among the next three."""
    import pandas as pd

    text = [not pd.api.types.is_numeric_dtype(df[c]) for c in df.columns]
    lead = list(df.columns[:text.index(False) if False in text else len(text)])
    if not lead:
        lead = [df.columns[0]] + [c for c, t in zip(df.columns[1:4], text[1:4]) if t]
    return [f"row {i} (" + ", ".join(f"{c}={df[c].iat[i]}" for c in lead) + ")" for i in range(len(df))]


def compare_cells(name: str, a, b, tolerances: list[Tolerance]) -> list[Cell]:
    """Every compared cell of one pair of tables (same shape and columns, else :class:`BadInput`)."""
    import numpy as np
    import pandas as pd

    _check_same_shape(name, a, b)
    rows = _row_names(a)
    cells = []
    for col in a.columns:
        tol = tolerance_for(tolerances, name, col)
        if math.isinf(tol.atol):
            continue                                                      # not compared (e.g. a timing)
        x, y = a[col], b[col]
        if pd.api.types.is_numeric_dtype(x) and pd.api.types.is_numeric_dtype(y):
            xv, yv = x.to_numpy(np.float64), y.to_numpy(np.float64)
            both_nan = np.isnan(xv) & np.isnan(yv)
            with np.errstate(invalid="ignore"):
                diff = np.where(both_nan, 0.0, np.abs(xv - yv))
            diff = np.where(np.isnan(diff), np.inf, diff)                 # NaN against a number
            cells += [Cell(name, rows[i], col, x.iat[i], y.iat[i], float(diff[i]), tol.of(xv[i]))
                      for i in range(len(a))]
        else:                                                             # text: equal, or both empty
            for i in range(len(a)):
                u, v = x.iat[i], y.iat[i]
                same = (pd.isna(u) and pd.isna(v)) or (not pd.isna(u) and not pd.isna(v) and str(u) == str(v))
                cells.append(Cell(name, rows[i], col, u, v, 0.0 if same else math.inf, 0.0))
    return cells


def compare_numeric(reference: Path, rerun: Path, tolerances: list[Tolerance]) -> tuple[dict[str, str], list[Cell]]:
    """``({table name: "within" | "exceeds" | "missing"}, every compared cell)`` for every CSV in ``rerun``."""
    verdicts, cells = {}, []
    for f in sorted(rerun.glob("*.csv")):
        ref = reference / f.name
        if not ref.exists():
            verdicts[f.name] = "missing"
            continue
        try:
            these = compare_cells(f.name, _read(ref), _read(f), tolerances)
        except BadInput as e:
            raise BadInput(f"{ref} against {f}: {e}") from None
        verdicts[f.name] = "exceeds" if any(c.exceeds for c in these) else "within"
        cells += these
    return verdicts, cells


def _fmt(v) -> str:
    return f"{v:.6g}" if isinstance(v, float) else str(v)


def report_numeric(verdicts: dict[str, str], cells: list[Cell], tolerances: list[Tolerance], show: int = 10,
                   source: Path = TOLERANCES) -> None:
    for name, verdict in verdicts.items():
        mine = [c for c in cells if c.table == name]
        n_bad = sum(c.exceeds for c in mine)
        extra = "" if verdict == "missing" else f"  {len(mine)} cells" + (f", {n_bad} beyond tolerance" if n_bad else "")
        print(f"{verdict:>9s}  {name}{extra}")
    worst = sorted((c for c in cells if c.diff > 0), key=lambda c: (-c.ratio, -c.diff))[:show]
    if worst:
        print(f"largest differences (of {sum(c.diff > 0 for c in cells)} cells that differ), by |diff| / tol:")
        print("  " + "\t".join(("file", "row", "column", "a", "b", "|diff|", "tol")))
        for c in worst:
            print("  " + "\t".join((c.table, c.row, c.column, _fmt(c.a), _fmt(c.b), _fmt(c.diff), _fmt(c.tol)))
                  + ("\t<- beyond" if c.exceeds else ""))
    placeholders = {t for t in tolerances if t.basis.lower().startswith("placeholder")}
    used = {tolerance_for(tolerances, c.table, c.column) for c in cells} & placeholders
    if used:
        print(f"note: {len(used)} tolerance rows used here are placeholders ({source.name}): "
              + ", ".join(sorted(f"{t.table}:{t.column}" for t in used)))
    bad = [n for n, v in verdicts.items() if v != "within"]
    print(f"{len(verdicts) - len(bad)} of {len(verdicts)} CSV tables within their tolerances")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("reference", type=Path)
    ap.add_argument("rerun", type=Path)
    ap.add_argument("--numeric", action="store_true", help="cell by cell within tools/table_tolerances.csv")
    ap.add_argument("--tolerances", type=Path, default=TOLERANCES, help="another tolerance table (numeric mode)")
    ap.add_argument("--show", type=int, default=10, help="how many of the largest differences to print")
    args = ap.parse_args(argv)
    if not args.numeric:
        res = compare(args.reference, args.rerun)
        for name, verdict in res.items():
            print(f"{verdict:>9s}  {name}")
        bad = [n for n, v in res.items() if v != "identical"]
        print(f"{len(res) - len(bad)} of {len(res)} CSV tables byte-identical")
        return 1 if bad or not res else 0
    try:
        tolerances = read_tolerances(args.tolerances)
        verdicts, cells = compare_numeric(args.reference, args.rerun, tolerances)
    except BadInput as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    report_numeric(verdicts, cells, tolerances, args.show, args.tolerances)
    return 1 if not verdicts or any(v != "within" for v in verdicts.values()) else 0


if __name__ == "__main__":
    sys.exit(main())
