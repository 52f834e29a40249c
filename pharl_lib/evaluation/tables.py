"""Results tables: the CSV is canonical; LaTeX (booktabs) and Markdown are rendered from it.

``write_table(df, name, best=..., caption=...)`` writes ``figures/<name>.csv``, then reads that CSV back
and renders ``<name>.tex`` and ``<name>.md`` from it, so the three never disagree. As in the paper's
Table 2, the best value of each ranked column is bold and the second best underlined (ties share the mark;
values are compared as displayed, i.e. rounded to ``digits``).

Companion columns are merged into their metric's cell when rendering (the CSV keeps plain numbers):
``<col>_lo`` and ``<col>_hi`` give ``mean [lo, hi]`` (:func:`format_with_ci`), ``<col>_std`` gives
``mean ± std`` (:func:`format_with_std`). Ranking always uses ``<col>`` itself.
"""
from __future__ import annotations

import math
import re
from pathlib import Path
from typing import Iterable, Mapping, Sequence

import numpy as np
import pandas as pd

from .. import paths
from .metrics import METRICS

LATEX_LABELS = {
    "method": "Method",
    "spearman_rho": r"Spearman \(\rho\)",
    "poa_macro": "POA (Macro)",
    "poa_macro_sampled": "POA (Macro, sampled)",
    "contact_ap": "AP",
    "contact_auc": "AUC",
    "fall_auc": "Fall Detection AUC",
    "pcr": "PCR",
    "kendall_tau": r"Kendall \(\tau\)",
}
MD_LABELS = {
    "method": "Method",
    "spearman_rho": "Spearman ρ",
    "poa_macro": "POA (Macro)",
    "poa_macro_sampled": "POA (Macro, sampled)",
    "contact_ap": "Binary Contact AP",
    "contact_auc": "Binary Contact AUC",
    "fall_auc": "Fall Detection AUC",
    "pcr": "PCR",
    "kendall_tau": "Kendall τ",
}
# Column groups spanning two header rows, as in Table 2 ("Binary Contact" over AP and AUC).
DEFAULT_GROUPS = (("Binary Contact", ("contact_ap", "contact_auc")),)
_COMPANIONS = ("_lo", "_hi", "_std")
_NUM = re.compile(r"^\s*([-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)")


class TableFiles(dict):
    """``{"csv": Path, "tex": Path, "md": Path}``; its repr shows repository-relative paths only."""

    def __repr__(self) -> str:
        return repr({k: paths.relpath(v) for k, v in self.items()})


def _isnan(x) -> bool:
    if isinstance(x, str):
        return x.strip() == ""
    try:
        return bool(pd.isna(x))
    except (TypeError, ValueError):
        return False


def format_with_ci(mean, lo, hi, digits: int = 4) -> str:
    """``"0.4800 [0.4500, 0.5100]"``; missing bounds give just the mean, a missing mean ``"n/a"``."""
    if _isnan(mean):
        return "n/a"
    m = f"{float(mean):.{digits}f}"
    if _isnan(lo) or _isnan(hi):
        return m
    return f"{m} [{float(lo):.{digits}f}, {float(hi):.{digits}f}]"


def format_with_std(mean, std, digits: int = 4) -> str:
    """``"0.4800 ± 0.0100"`` (mean over seeds and its spread)."""
    if _isnan(mean):
        return "n/a"
    m = f"{float(mean):.{digits}f}"
    return m if _isnan(std) else f"{m} ± {float(std):.{digits}f}"


def aggregate_seeds(df: pd.DataFrame, by: str = "method", metrics: Iterable[str] = METRICS) -> pd.DataFrame:
    """Mean and sample standard deviation (``<metric>_std``, ddof=1; NaN for one seed, shown as the mean
    alone) per ``by`` value.

    Row order follows the first appearance of each ``by`` value.
    """
    metrics = [m for m in metrics if m in df.columns]
    order = list(dict.fromkeys(df[by].tolist()))
    g = df.groupby(by, sort=False)[metrics]
    mean, std = g.mean(), g.std(ddof=1)
    out = pd.DataFrame({by: order})
    for m in metrics:
        out[m] = mean.loc[order, m].to_numpy()
        out[f"{m}_std"] = std.loc[order, m].to_numpy()
    return out


def seed_rows(results: Mapping[str, Mapping], split: str, target: str = "union", ckpt: str = "best",
              metrics: Iterable[str] = METRICS) -> pd.DataFrame:
    """One row per (method, seed) of stored run metrics ``{method: {seed: metrics.json}}`` on ``split``
    against ``target``; runs without that split or target are left out."""
    rows = []
    for method, runs in results.items():
        for seed, m in runs.items():
            r = m.get(ckpt, {}).get(target, {}).get(split, {})
            if "metrics" in r:
                rows.append({"method": method, "seed": seed, **{k: r["metrics"][k] for k in metrics}})
    return pd.DataFrame(rows, columns=["method", "seed", *metrics])


def seed_table(results: Mapping[str, Mapping], split: str, target: str = "union", ckpt: str = "best",
               metrics: Iterable[str] = METRICS) -> pd.DataFrame:
    """Mean ± sd over seeds per method (:func:`aggregate_seeds` of :func:`seed_rows`), with ``seeds``."""
    rows = seed_rows(results, split, target, ckpt, metrics)
    out = aggregate_seeds(rows, metrics=metrics)
    out.insert(1, "seeds", rows.groupby("method", sort=False).size().reindex(out.method).to_numpy())
    return out


# --------------------------------------------------------------------------------------------- ranking

def _value(x) -> float:
    """Number used for ranking a cell: numbers as is, strings by their leading number, else NaN."""
    if isinstance(x, (int, float, np.integer, np.floating)) and not isinstance(x, bool):
        return float(x)
    if isinstance(x, str):
        m = _NUM.match(x)
        if m:
            return float(m.group(1))
    return float("nan")


_UNRANKED = frozenset({"seed", "seeds"})    # counts, not results: never marked best


def _directions(df: pd.DataFrame, best, shown: Sequence[str]) -> dict:
    if isinstance(best, Mapping):
        return {c: best.get(c) for c in shown}
    first = shown[0] if shown else None
    out = {}
    for c in shown:
        vals = [_value(v) for v in df[c]]
        numeric = any(not math.isnan(v) for v in vals)
        out[c] = best if (c != first and numeric and c not in _UNRANKED) else None
    return out


def rank_marks(df: pd.DataFrame, best="max", digits: int = 4) -> pd.DataFrame:
    """``"best"`` / ``"second"`` / ``""`` per cell. ``best`` is ``"max"``, ``"min"``, ``None`` or a mapping
    column -> direction (columns left out are not ranked). By default every column but the first (the row
    label) that holds numbers is ranked; companion columns (``_lo``/``_hi``/``_std``) never are."""
    shown = _shown_columns(df)
    dirs = _directions(df, best, shown)
    marks = pd.DataFrame("", index=df.index, columns=df.columns)
    for c, d in dirs.items():
        if d is None:
            continue
        if d not in ("max", "min"):
            raise ValueError(f"column '{c}': direction must be 'max', 'min' or None, got {d!r}")
        vals = np.array([round(_value(v), digits) for v in df[c]])
        finite = np.unique(vals[np.isfinite(vals)])
        if finite.size < 2:
            continue
        order = finite[::-1] if d == "max" else finite
        marks.loc[vals == order[0], c] = "best"
        marks.loc[vals == order[1], c] = "second"
    return marks


def _shown_columns(df: pd.DataFrame) -> list:
    cols = list(df.columns)
    return [c for c in cols if not any(c.endswith(s) and c[: -len(s)] in cols for s in _COMPANIONS)]


def _cell_text(df: pd.DataFrame, i, c, digits: int, na: str) -> str:
    v = df.at[i, c]
    cols = df.columns
    if f"{c}_lo" in cols and f"{c}_hi" in cols:
        return na if _isnan(v) else format_with_ci(v, df.at[i, f"{c}_lo"], df.at[i, f"{c}_hi"], digits)
    if f"{c}_std" in cols:
        return na if _isnan(v) else format_with_std(v, df.at[i, f"{c}_std"], digits)
    if _isnan(v):
        return na
    if isinstance(v, (float, np.floating)):
        return f"{float(v):.{digits}f}"
    return str(v)


# ----------------------------------------------------------------------------------------------- LaTeX

_TEX_ESCAPE = {"&": r"\&", "%": r"\%", "$": r"\$", "#": r"\#", "_": r"\_", "{": r"\{", "}": r"\}",
               "~": r"\textasciitilde{}", "^": r"\textasciicircum{}", "\\": r"\textbackslash{}"}


def latex_escape(text: str) -> str:
    return "".join(_TEX_ESCAPE.get(ch, ch) for ch in str(text)).replace("±", r"$\pm$")


def _groups_for(shown: Sequence[str], groups) -> list:
    """[(label or None, [cols])] covering ``shown`` in order; a group is used when its columns are adjacent."""
    spans, i = [], 0
    groups = list(groups or ())
    while i < len(shown):
        for label, cols in groups:
            cols = list(cols)
            if shown[i:i + len(cols)] == cols:
                spans.append((label, cols))
                i += len(cols)
                break
        else:
            spans.append((None, [shown[i]]))
            i += 1
    return spans


def render_latex(df: pd.DataFrame, best="max", caption: str | None = None, label: str | None = None,
                 digits: int = 4, column_labels: Mapping | None = None, groups=DEFAULT_GROUPS,
                 midrule_before: Iterable = (), float_env: bool = True) -> str:
    """A booktabs table: bold best, underlined second; needs ``booktabs`` and (with groups) ``multirow``.

    ``column_labels`` are LaTeX (not escaped); other headers and text cells are escaped. ``groups`` puts a
    ``\\multicolumn`` header with a ``\\cmidrule`` over adjacent columns (Table 2's "Binary Contact").
    ``midrule_before`` holds row positions or first-column values to put a ``\\midrule`` above.
    """
    df = df.reset_index(drop=True)
    shown = _shown_columns(df)
    labels = {**LATEX_LABELS, **(column_labels or {})}
    marks = rank_marks(df, best, digits)
    spans = _groups_for(shown, groups)
    two_rows = any(lab is not None for lab, _ in spans)
    numeric = {c: any(not math.isnan(_value(v)) for v in df[c]) for c in shown}
    spec = "".join("c" if (numeric[c] and j > 0) else "l" for j, c in enumerate(shown))

    def head(c):
        return labels[c] if c in labels else latex_escape(c)

    lines = []
    if float_env:
        lines += [r"\begin{table}[t]", r"\centering"]
        if caption:
            lines.append(rf"\caption{{{latex_escape(caption)}}}")
        if label:
            lines.append(rf"\label{{{label}}}")
        lines.append(r"\small")
    lines += [rf"\begin{{tabular}}{{{spec}}}", r"\toprule"]
    if two_rows:
        top, mid, sub, col = [], [], [], 1
        for lab, cols in spans:
            if lab is None:
                top.append(rf"\multirow{{2}}{{*}}{{{head(cols[0])}}}")
                sub.append("")
            else:
                top.append(rf"\multicolumn{{{len(cols)}}}{{c}}{{{latex_escape(lab)}}}")
                mid.append(rf"\cmidrule(lr){{{col}-{col + len(cols) - 1}}}")
                sub.extend(head(c) for c in cols)
            col += len(cols)
        lines.append(" & ".join(top) + r" \\")
        lines.extend(mid)
        lines.append(" & ".join(sub) + r" \\")
    else:
        lines.append(" & ".join(head(c) for c in shown) + r" \\")
    lines.append(r"\midrule")
    before = set()
    for key in midrule_before:
        if isinstance(key, (int, np.integer)) and not isinstance(key, bool):
            before.add(int(key))
        else:
            before.update(int(i) for i in np.flatnonzero(df[shown[0]].astype(str).to_numpy() == str(key)))
    for i in range(len(df)):
        if i in before and i > 0:
            lines.append(r"\midrule")
        cells = []
        for c in shown:
            t = latex_escape(_cell_text(df, i, c, digits, "--"))
            if marks.at[i, c] == "best":
                t = rf"\textbf{{{t}}}"
            elif marks.at[i, c] == "second":
                t = rf"\underline{{{t}}}"
            cells.append(t)
        lines.append(" & ".join(cells) + r" \\")
    lines += [r"\bottomrule", r"\end{tabular}"]
    if float_env:
        lines.append(r"\end{table}")
    return "\n".join(lines) + "\n"


# -------------------------------------------------------------------------------------------- Markdown

def _md_escape(text: str) -> str:
    return str(text).replace("|", r"\|")


def render_markdown(df: pd.DataFrame, best="max", digits: int = 4, column_labels: Mapping | None = None,
                    caption: str | None = None) -> str:
    """A pipe table: best in ``**bold**``, second ``<u>underlined</u>``; numbers right-aligned."""
    df = df.reset_index(drop=True)
    shown = _shown_columns(df)
    labels = {**MD_LABELS, **(column_labels or {})}
    marks = rank_marks(df, best, digits)
    numeric = {c: any(not math.isnan(_value(v)) for v in df[c]) for c in shown}
    lines = []
    if caption:
        lines += [f"*{_md_escape(caption)}*", ""]
    lines.append("| " + " | ".join(_md_escape(labels.get(c, c)) for c in shown) + " |")
    lines.append("|" + "|".join("---:" if (numeric[c] and j > 0) else ":---" for j, c in enumerate(shown)) + "|")
    for i in range(len(df)):
        cells = []
        for c in shown:
            t = _md_escape(_cell_text(df, i, c, digits, "n/a"))
            if marks.at[i, c] == "best":
                t = f"**{t}**"
            elif marks.at[i, c] == "second":
                t = f"<u>{t}</u>"
            cells.append(t)
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


# ------------------------------------------------------------------------------------------------ write

def write_table(df: pd.DataFrame, name: str, best="max", caption: str | None = None, label: str | None = None,
                digits: int = 4, column_labels: Mapping | None = None, md_labels: Mapping | None = None,
                groups=DEFAULT_GROUPS, midrule_before: Iterable = (), out_dir: Path | str | None = None) -> TableFiles:
    """Write ``<name>.csv`` (canonical) to ``paths.figures_dir()`` and render ``.tex`` / ``.md`` from it."""
    if not re.fullmatch(r"[A-Za-z0-9_.-]+", name):
        raise ValueError(f"table name {name!r}: use letters, digits, '_', '-', '.'")
    out = Path(out_dir) if out_dir is not None else paths.figures_dir()
    out.mkdir(parents=True, exist_ok=True)
    files = TableFiles(csv=out / f"{name}.csv", tex=out / f"{name}.tex", md=out / f"{name}.md")
    paths.write_csv(files["csv"], df)
    canon = pd.read_csv(files["csv"], keep_default_na=True)
    tex = (f"% generated from {name}.csv by pharl_lib.evaluation.tables (needs booktabs, multirow)\n"
           + render_latex(canon, best, caption, label or f"tab:{name}", digits, column_labels, groups,
                          midrule_before))
    md = render_markdown(canon, best, digits, md_labels, caption)
    for key, text in (("tex", tex), ("md", md)):
        with paths.atomic_path(files[key]) as tmp:
            tmp.write_text(text)
    return files


def results_table(results: Mapping[str, dict], with_ci: bool = False,
                  metrics: Sequence[str] = METRICS) -> pd.DataFrame:
    """A ``method`` x metric frame from ``{method: evaluate(...) result}`` (``_lo``/``_hi`` with ``with_ci``)."""
    rows = []
    for method, res in results.items():
        row = {"method": method}
        for m in metrics:
            row[m] = res["metrics"][m] if m in res["metrics"] else res.get(m, float("nan"))
            if with_ci and m in res.get("ci", {}):
                row[f"{m}_lo"], row[f"{m}_hi"] = res["ci"][m]["lo"], res["ci"][m]["hi"]
        rows.append(row)
    return pd.DataFrame(rows)
