"""Readers of the four public fall datasets → trajectory-index rows (docs/design.md §5, docs/datasets.md).

``read_dataset(name, root, **options) -> (index, report)``; ``index`` has the columns
:data:`INDEX_COLUMNS`, ``report`` the columns ``dataset, file, reason, action``.
"""
from __future__ import annotations

import pandas as pd

from .common import INDEX_COLUMNS, REPORT_COLUMNS, LayoutError, Report, scan_video  # noqa: F401

READERS = ("le2i", "urfd", "caucafall", "gmdcsa24")


def read_dataset(name: str, root, timestamps: dict | None = None, **options) -> tuple[pd.DataFrame, pd.DataFrame]:
    """Read one public dataset from ``root``.

    ``timestamps``: a dict to fill with {traj_id: decoded timestamps (s)} of every video read (each
    reader decodes every video once, to count its frames and measure its clock).
    Options: ``counting`` ("annotations" default, or "paper") for Le2i (docs/datasets.md §0).
    Raises :class:`LayoutError` when ``root`` matches none of the reader's layouts (the message lists them).
    """
    if name == "le2i":
        from .le2i import read_le2i as fn
    elif name == "urfd":
        from .urfd import read_urfd as fn
    elif name == "caucafall":
        from .caucafall import read_caucafall as fn
    elif name == "gmdcsa24":
        from .gmdcsa24 import read_gmdcsa24 as fn
    else:
        raise ValueError(f"unknown dataset {name!r}; readers exist for {READERS}")
    return fn(root, timestamps=timestamps, **options)


def table1(index: pd.DataFrame, counting: str = "annotations") -> pd.DataFrame:
    """Counts per dataset like the paper's Table 1: dataset, total, fall, no_fall (+ a total row)."""
    g = index.groupby("dataset")["fall"]
    t = pd.DataFrame({"total": g.size(), "fall": g.sum().astype(int)})
    t["no_fall"] = t["total"] - t["fall"]
    t = t.reset_index()
    if len(t) > 1:
        t.loc[len(t)] = ["total", t["total"].sum(), t["fall"].sum(), t["no_fall"].sum()]
    t["counting"] = counting
    return t
