"""Render the result prose from the committed CSV tables in ``figures/``.

    python tools/render_results.py            # rewrite docs/results.md and README.md's results block
    python tools/render_results.py --check    # write nothing; print a diff and exit 1 when they disagree

A template is Markdown with placeholders that name where each number comes from:

    {{ TABLE | SELECTOR | COLUMN | FORMAT }}

- TABLE: a CSV in ``figures/``, by stem (``04_paired_pharl_vs_baselines``; ``.csv`` may be added).
- SELECTOR: comma-separated conditions on columns, all of which a row must meet: ``col=value``,
  ``col!=value``, or a numeric ``col>x``, ``col<x``, ``col>=x``, ``col<=x``; ``*`` selects every row. A
  value with a comma is written in double quotes (``variant="person crop, 4 frames"``).
- COLUMN: a column of the one selected row; several (``delta,lo,hi``) for the formats ``ci``, ``pm`` and
  ``zero``; or over every selected row ``count``, ``min:col``, ``max:col``, ``sum:col``.
- FORMAT (optional, default ``.3f``): a Python format spec (``.3f``, ``+.2f``, ``.1%``, ``d``, ``s`` for
  text), or ``ci`` (value [lo, hi], value signed), ``pm`` (value ± spread) or ``zero`` (lo, hi ->
  "excludes 0" / "covers 0"); ``ci`` and ``pm`` take a spec after a colon (``ci:.2f``). Minus signs are
  written as U+2212.

A placeholder whose table, row or column does not exist stops the rendering with the template's file and
line. So does a decimal number typed into the template outside a placeholder, an inline code span or an
HTML comment: every result in the generated prose comes from a CSV. Integers (Table 2, 3 seeds, 95 %)
may be typed.

Targets: ``docs/templates/results.md`` -> ``docs/results.md`` (the whole file) and
``docs/templates/readme.md`` -> the lines between ``<!-- results:begin`` and ``<!-- results:end`` in
``README.md``.
"""
from __future__ import annotations

import argparse
import csv
import difflib
import math
import re
import sys
from dataclasses import dataclass, field
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
FIGURES = ROOT / "figures"
MINUS = "\u2212"

PLACEHOLDER = re.compile(r"\{\{(.*?)\}\}")
# a decimal number typed by hand: 0.48, .5, 12.25 (not part of a word, a version, a file name or a §4.2)
DECIMAL = re.compile(r"(?<![\w.§])[+\-\u2212]?\d*\.\d+(?![\w.]*\w)")
CODE_SPAN = re.compile(r"`[^`\n]*`")
COMMENT = re.compile(r"<!--.*?-->", re.S)
CONDITION = re.compile(r"^\s*(.+?)\s*(!=|>=|<=|=|>|<)\s*(.*?)\s*$")
AGGREGATES = ("min", "max", "sum")
BEGIN, END = "<!-- results:begin", "<!-- results:end"


class TemplateError(Exception):
    """A placeholder or a line of a template that cannot be rendered; the message starts with file:line."""


@dataclass
class Rendered:
    text: str
    spans: list[tuple[int, int]] = field(default_factory=list)   # where each placeholder's output lies in text


@dataclass(frozen=True)
class Target:
    template: str
    output: str
    block: bool        # True: only between the results markers of ``output``


TARGETS = (Target("docs/templates/results.md", "docs/results.md", block=False),
           Target("docs/templates/readme.md", "README.md", block=True))


def _rel(path: Path) -> str:
    try:
        return str(Path(path).resolve().relative_to(ROOT))
    except ValueError:
        return str(path)


class Tables:
    """The CSV tables of one figures folder, read once each."""

    def __init__(self, figures: Path):
        self.figures = Path(figures)
        self._cache: dict[str, tuple[list[str], list[dict]]] = {}

    def get(self, stem: str) -> tuple[list[str], list[dict]]:
        stem = stem.removesuffix(".csv")
        if stem not in self._cache:
            path = self.figures / f"{stem}.csv"
            if not path.is_file():
                raise ValueError(f"no table {_rel(path)}")
            with path.open(newline="") as fh:
                reader = csv.DictReader(fh)
                rows = list(reader)
                self._cache[stem] = (list(reader.fieldnames or []), rows)
        return self._cache[stem]


def _number(text: str, what: str) -> float:
    try:
        return float(text)
    except (TypeError, ValueError):
        raise ValueError(f"{what} is {text!r}, not a number") from None


def _select(cols: list[str], rows: list[dict], selector: str, table: str) -> list[dict]:
    if selector.strip() == "*":
        return rows
    out = rows
    for cond in re.findall(r'(?:[^,"]|"[^"]*")+', selector):
        m = CONDITION.match(cond)
        if not m:
            raise ValueError(f"condition {cond.strip()!r}: write col=value, col!=value, col>x or col<x")
        col, op, value = m.groups()
        if len(value) >= 2 and value[0] == value[-1] == '"':
            value = value[1:-1]
        if col not in cols:
            raise ValueError(f"no column {col!r} in {table}.csv (columns: {', '.join(cols)})")
        if op == "=":
            out = [r for r in out if r[col] == value]
        elif op == "!=":
            out = [r for r in out if r[col] != value]
        else:
            x = _number(value, f"the bound of {cond.strip()!r}")
            cmp = {">": float.__gt__, "<": float.__lt__, ">=": float.__ge__, "<=": float.__le__}[op]
            out = [r for r in out if r[col] != "" and cmp(_number(r[col], f"{table}.csv column {col!r}"), x)]
    return out


def _fmt(value: float | str, spec: str) -> str:
    if spec == "s":
        return str(value)
    if isinstance(value, str):
        value = _number(value, "the value")
    if math.isnan(value):
        raise ValueError("the value is empty (NaN)")
    if spec.endswith("d"):
        if not float(value).is_integer():
            raise ValueError(f"format {spec!r} needs an integer, the value is {value!r}")
        value = int(value)
    try:
        text = format(value, spec)
    except ValueError as exc:
        raise ValueError(f"format {spec!r}: {exc}") from None
    return text.replace("-", MINUS)


def _render_placeholder(body: str, tables: Tables) -> str:
    parts = [p.strip() for p in body.split("|")]
    if len(parts) not in (3, 4) or not all(parts[:3]):
        raise ValueError("write {{ TABLE | SELECTOR | COLUMN | FORMAT }} (FORMAT optional)")
    table, selector, column = parts[:3]
    fmt = parts[3] if len(parts) == 4 and parts[3] else None
    table = table.removesuffix(".csv")
    cols, rows = tables.get(table)
    chosen = _select(cols, rows, selector, table)
    if column == "count":
        return _fmt(len(chosen), fmt or "d")
    agg, _, col = column.partition(":") if ":" in column else ("", "", column)
    names = [c.strip() for c in col.split(",")]
    for c in names:
        if c not in cols:
            raise ValueError(f"no column {c!r} in {table}.csv (columns: {', '.join(cols)})")
    if not chosen:
        raise ValueError(f"no row of {table}.csv matches {selector!r}")
    if agg:
        if agg not in AGGREGATES or len(names) != 1:
            raise ValueError(f"column {column!r}: an aggregate is min:col, max:col or sum:col")
        vals = [_number(r[names[0]], f"{table}.csv column {names[0]!r}") for r in chosen]
        return _fmt({"min": min, "max": max, "sum": sum}[agg](vals), fmt or ".3f")
    if len(chosen) > 1:
        raise ValueError(f"{len(chosen)} rows of {table}.csv match {selector!r}; name more columns")
    row = chosen[0]
    kind, _, spec = (fmt or ".3f").partition(":")
    need = {"ci": 3, "pm": 2, "zero": 2}.get(kind, 1)
    if len(names) != need:
        raise ValueError(f"format {kind!r} takes {need} column(s), the placeholder names {len(names)}")
    if kind == "ci":
        v, lo, hi = (row[c] for c in names)
        spec = spec or ".3f"
        signed = spec if spec.startswith(("+", "-", " ")) else "+" + spec
        return f"{_fmt(v, signed)} [{_fmt(lo, spec)}, {_fmt(hi, spec)}]"
    if kind == "pm":
        spec = spec or ".3f"
        return f"{_fmt(row[names[0]], spec)} ± {_fmt(row[names[1]], spec)}"
    if kind == "zero":
        lo, hi = (_number(row[c], f"{table}.csv column {c!r}") for c in names)
        return "excludes 0" if lo > 0 or hi < 0 else "covers 0"
    return _fmt(row[names[0]], fmt or ".3f")


def _blank(m: re.Match) -> str:
    return re.sub(r"[^\n]", " ", m.group(0))


def _masked(text: str) -> list[str]:
    """The lines of ``text`` with comments (across lines), code spans and placeholders blanked."""
    text = COMMENT.sub(_blank, text)
    return [CODE_SPAN.sub(_blank, PLACEHOLDER.sub(_blank, line)) for line in text.splitlines(keepends=True)]


def render_template(path: Path | str, figures: Path | str = FIGURES, tables: Tables | None = None) -> Rendered:
    """Render one template; a :class:`TemplateError` names ``path:line`` and what is wrong."""
    path = Path(path)
    tables = tables or Tables(Path(figures))
    text = path.read_text()
    out, spans, pos = [], [], 0
    for lineno, (line, scan) in enumerate(zip(text.splitlines(keepends=True), _masked(text)), 1):
        where = f"{_rel(path)}:{lineno}"
        if "{{" in scan or "}}" in scan:
            raise TemplateError(f"{where}: an unclosed placeholder (write {{{{ TABLE | SELECTOR | COLUMN | FORMAT }}}} "
                                "on one line)")
        if m := DECIMAL.search(scan):
            raise TemplateError(f"{where}: hand-typed number {m.group(0)!r}: write it as a "
                                "{{ TABLE | SELECTOR | COLUMN | FORMAT }} placeholder that names its CSV")
        last = 0
        for m in PLACEHOLDER.finditer(line):
            try:
                value = _render_placeholder(m.group(1), tables)
            except ValueError as exc:
                raise TemplateError(f"{where}: {m.group(0)}: {exc}") from None
            out.append(line[last:m.start()])
            pos += m.start() - last
            out.append(value)
            spans.append((pos, pos + len(value)))
            pos += len(value)
            last = m.end()
        out.append(line[last:])
        pos += len(line) - last
    return Rendered("".join(out), spans)


def header(target: Target) -> str:
    return (f"<!-- generated by tools/render_results.py from {target.template} and the CSV tables in figures/; "
            f"edit the template, then run the tool -->\n")


def splice(document: str, block: str, name: str) -> tuple[str, int]:
    """``document`` with the lines between its results markers replaced by ``block``; and where it starts."""
    lines = document.splitlines(keepends=True)
    begins = [i for i, l in enumerate(lines) if l.startswith(BEGIN)]
    ends = [i for i, l in enumerate(lines) if l.startswith(END)]
    if len(begins) != 1 or len(ends) != 1 or ends[0] < begins[0]:
        raise TemplateError(f"{name}: needs one '{BEGIN} ... -->' line and one '{END} -->' line after it")
    head = "".join(lines[:begins[0] + 1])
    return head + block + "".join(lines[ends[0]:]), len(head)


def build(target: Target, root: Path = ROOT, figures: Path = FIGURES, tables: Tables | None = None) -> Rendered:
    """The full text ``target.output`` should have, and the spans of the generated numbers in it."""
    r = render_template(root / target.template, figures, tables)
    if target.block:
        text, offset = splice((root / target.output).read_text(), r.text, target.output)
    else:
        offset = len(header(target))
        text = header(target) + r.text
    return Rendered(text, [(a + offset, b + offset) for a, b in r.spans])


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--check", action="store_true", help="write nothing; exit 1 with a diff when a file is stale")
    ap.add_argument("--figures", type=Path, default=FIGURES, help="folder of the CSV tables (default figures/)")
    args = ap.parse_args(argv)
    tables = Tables(args.figures)
    stale = 0
    for t in TARGETS:
        try:
            want = build(t, ROOT, args.figures, tables).text
        except TemplateError as exc:
            print(f"error: {exc}", file=sys.stderr)
            return 2
        out = ROOT / t.output
        have = out.read_text() if out.is_file() else ""
        if have == want:
            continue
        if args.check:
            stale += 1
            sys.stdout.writelines(difflib.unified_diff(have.splitlines(keepends=True), want.splitlines(keepends=True),
                                                       f"{t.output} (committed)", f"{t.output} (from the CSVs)"))
        else:
            out.write_text(want)
            print(f"wrote {t.output}")
    if stale:
        print(f"{stale} file(s) disagree with the CSV tables in {_rel(args.figures)}: run python tools/render_results.py",
              file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
