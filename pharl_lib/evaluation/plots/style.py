"""Figure infrastructure: headless backend, the paper style, class and body-group colours, atomic saving.

Every plotting function draws on a new figure (or on ``ax`` when given) and returns the figure; with
``name`` it also saves ``<name>.pdf`` and ``<name>.png`` under ``paths.figures_dir()`` via
:func:`save_figure`. Matplotlib runs headless (Agg) unless a notebook kernel chose a backend; the style is
one small consistent rc set (:data:`STYLE`, applied by :func:`paper_style`). PDFs carry no creation date,
so the same inputs give the same file.
"""
from __future__ import annotations

from contextlib import contextmanager
from pathlib import Path
from typing import Sequence

import os
import sys

import matplotlib

# Headless by default; a notebook kernel keeps its own (inline) backend.
if not os.environ.get("MPLBACKEND") and "ipykernel" not in sys.modules:
    matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from ... import paths  # noqa: E402
from ...outcomes import CLASS_NAMES, GROUPS  # noqa: E402,F401  (re-exported: class order of every figure)

# Class colours used by every figure (Supported, Trunk, Head).
CLASS_COLORS = {"Supported": "#4C72B0", "Trunk": "#DD8452", "Head": "#C44E52"}
GROUP_ORDER = GROUPS
GROUP_COLORS = {"head": "#C44E52", "trunk": "#DD8452", "arm": "#55A868", "leg": "#8172B3"}
STYLE = {
    "font.size": 8, "axes.titlesize": 9, "axes.labelsize": 8, "xtick.labelsize": 7, "ytick.labelsize": 7,
    "legend.fontsize": 7, "legend.frameon": False, "axes.spines.top": False, "axes.spines.right": False,
    "axes.grid": False, "lines.linewidth": 1.2, "figure.dpi": 100, "savefig.dpi": 200,
    "savefig.bbox": "tight", "pdf.fonttype": 42, "ps.fonttype": 42, "svg.hashsalt": "pharl",
}


class SavedFiles(tuple):
    """Paths of a saved figure; its repr shows repository-relative paths only."""

    def __repr__(self) -> str:
        return repr(tuple(paths.relpath(p) for p in self))


@contextmanager
def paper_style():
    """Apply :data:`STYLE` for the duration of a block."""
    with plt.rc_context(STYLE):
        yield


def new_axes(ax, figsize):
    """``(figure, ax)``: ``ax`` and its figure, or a new styled figure of ``figsize``."""
    if ax is not None:
        return ax.figure, ax
    with paper_style():
        fig, ax = plt.subplots(figsize=figsize)
    return fig, ax


def save_figure(fig, name: str, formats: Sequence[str] = ("pdf", "png"), out_dir: Path | str | None = None,
                close: bool = False) -> SavedFiles:
    """Save ``fig`` as ``<name>.pdf`` and ``<name>.png`` in ``paths.figures_dir()`` (atomic writes)."""
    if not name or "/" in name or "\\" in name:
        raise ValueError(f"figure name {name!r} must be a bare file stem")
    out = Path(out_dir) if out_dir is not None else paths.figures_dir()
    out.mkdir(parents=True, exist_ok=True)
    saved = []
    with paper_style():
        for ext in formats:
            target = out / f"{name}.{ext}"
            meta = {"CreationDate": None, "Creator": "pharl_lib"} if ext == "pdf" else (
                {"Software": None} if ext == "png" else None)
            with paths.atomic_path(target) as tmp:
                fig.savefig(tmp, format=ext, metadata=meta)
            saved.append(target)
    if close:
        plt.close(fig)
    return SavedFiles(saved)


def finish(fig, name, close=False):
    """Save ``fig`` as ``name`` when one is given; return it."""
    if name:
        save_figure(fig, name, close=close)
    return fig


def show(fig) -> None:
    """Display ``fig`` in a notebook once, then close it (so the inline backend does not draw it again):
    the one way notebooks put a figure in their output, wherever it sits in the cell."""
    from IPython.display import display

    display(fig)
    plt.close(fig)
