"""The learning gate: does training beat the encoder's own initial weights? (notebook 03, issue 22)

Read from the rows of :func:`pharl_lib.pipeline.paired_table` (columns ``split, target, method, other,
metric, a_mean, a_sd, b_mean, b_sd, delta, lo, hi, p_le_0``) on the evaluation world. The comparisons are
every trained method against ``random`` (``supervised`` and ``pharl`` first), then ``pharl`` against
``vanilla`` and ``vanilla-var``. ``supervised`` − ``random`` is the gate itself: if cross-entropy on the
physics labels does not move the encoder's severity axis above where its initial weights put it, nothing
downstream is worth reading.

``pairs(methods)``   the (method list, others list) to pass to ``paired_table``
``gate_table(rows)`` one row per (target, method, other): Δ and 95 % interval per metric, and whether it excludes 0
``decisive(rows)``   the rows whose interval excludes 0
``verdict(rows)``    (passed, message) for ``supervised`` − ``random`` Δρ against ``union``: passed when lo > 0
"""
from __future__ import annotations

from typing import Iterable, Sequence

import numpy as np
import pandas as pd

REFERENCE = "random"
HEAD = ("supervised", "pharl")                              # their rows come first
VERSUS = (("pharl", "vanilla"), ("pharl", "vanilla-var"))    # what PHARL adds over motion-only, and over its control
METRICS = ("spearman_rho", "poa_macro")
SPLIT = "world"
SYMBOL = {"spearman_rho": "Δρ", "poa_macro": "ΔPOA"}
MD_LABELS = {**SYMBOL, **{f"{m}_excludes_0": f"{s} excludes 0" for m, s in SYMBOL.items()}}
TEX_LABELS = {"spearman_rho": r"\(\Delta\rho\)", "poa_macro": r"\(\Delta\)POA",
              "spearman_rho_excludes_0": r"\(\Delta\rho\) excludes 0", "poa_macro_excludes_0": r"\(\Delta\)POA excludes 0"}
COLUMNS = ("split", "target", "method", "other", "metric", "a_mean", "a_sd", "b_mean", "b_sd", "delta", "lo", "hi",
           "p_le_0")


def pairs(methods: Iterable[str], reference: str = REFERENCE, head: Sequence[str] = HEAD,
          versus: Sequence[tuple[str, str]] = VERSUS) -> tuple[list[str], list[str]]:
    """``(method list, others list)`` for ``paired_table``: each of ``methods`` but ``reference`` against
    ``reference`` (``head`` first, the rest in the given order), then the ``versus`` pairs whose two methods
    are both present. Empty lists without ``reference``."""
    methods = list(dict.fromkeys(methods))
    if reference not in methods:
        return [], []
    trained = [m for m in head if m in methods] + [m for m in methods if m not in head and m != reference]
    vs = [(a, b) for a, b in versus if a in methods and b in methods]
    return trained + [a for a, _ in vs], [reference] * len(trained) + [b for _, b in vs]


def excludes_zero(lo, hi) -> str:
    """``"above 0"`` (lo > 0), ``"below 0"`` (hi < 0) or ``"no"`` (the interval holds 0, or is undefined)."""
    if np.isfinite(lo) and lo > 0:
        return "above 0"
    if np.isfinite(hi) and hi < 0:
        return "below 0"
    return "no"


def _on(rows: pd.DataFrame, split: str, metrics: Sequence[str]) -> pd.DataFrame:
    missing = [c for c in COLUMNS if c not in rows.columns]
    if missing:
        raise ValueError(f"learning gate: paired rows lack the columns {missing}")
    return rows[(rows.split == split) & rows.metric.isin(list(metrics))]


def gate_table(rows: pd.DataFrame, metrics: Sequence[str] = METRICS, split: str = SPLIT) -> pd.DataFrame:
    """One row per (target, method, other) in the order of ``rows``: per metric, ``<metric>`` (Δ),
    ``<metric>_lo`` and ``<metric>_hi`` (the 95 % interval; ``tables.write_table`` renders them as
    ``Δ [lo, hi]``) and ``<metric>_excludes_0`` (:func:`excludes_zero`)."""
    r = _on(rows, split, metrics)
    keys = ["target", "method", "other"]
    out = r[keys].drop_duplicates().reset_index(drop=True)
    for m in metrics:
        d = r[r.metric == m].set_index(keys)
        idx = pd.MultiIndex.from_frame(out[keys])
        out[m] = d.delta.reindex(idx).to_numpy()
        out[f"{m}_lo"] = d.lo.reindex(idx).to_numpy()
        out[f"{m}_hi"] = d.hi.reindex(idx).to_numpy()
        out[f"{m}_excludes_0"] = [excludes_zero(lo, hi) for lo, hi in zip(out[f"{m}_lo"], out[f"{m}_hi"])]
    return out


def decisive(rows: pd.DataFrame, metrics: Sequence[str] = METRICS, split: str = SPLIT) -> pd.DataFrame:
    """The rows of ``rows`` on ``split`` whose interval excludes 0, with the column ``excludes_0``."""
    r = _on(rows, split, metrics)
    r = r.assign(excludes_0=[excludes_zero(lo, hi) for lo, hi in zip(r.lo, r.hi)])
    return r[r.excludes_0 != "no"].reset_index(drop=True)


def verdict(rows: pd.DataFrame, method: str = "supervised", other: str = REFERENCE, target: str = "union",
            metric: str = "spearman_rho", split: str = SPLIT) -> tuple[bool, str]:
    """``(passed, message)``: passed when ``method`` − ``other`` on ``split`` against ``target`` has an
    interval above 0 (lo > 0). The message states Δ and the interval either way."""
    sym = SYMBOL.get(metric, f"Δ {metric}")
    what = f"{method} − {other} {sym} on split {split!r} against {target!r}"
    r = _on(rows, split, [metric])
    r = r[(r.target == target) & (r.method == method) & (r.other == other)]
    if len(r) != 1:
        return False, (f"learning gate: {len(r)} rows for {what} (expected 1); without it nothing downstream "
                       "is worth reading")
    d, lo, hi = (float(r[c].iloc[0]) for c in ("delta", "lo", "hi"))
    stated = f"{what} is {d:+.3f}, 95 % interval [{lo:+.3f}, {hi:+.3f}]"
    if np.isfinite(lo) and lo > 0:
        return True, f"learning gate passed: {stated}, above 0."
    return False, (f"learning gate failed: {stated}, which does not lie above 0: training does not beat the "
                   "encoder's initial weights, so nothing downstream is worth reading.")
