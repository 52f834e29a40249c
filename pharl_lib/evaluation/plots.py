"""Paper-style figures, saved as PDF and PNG under ``paths.figures_dir()``.

Every function draws on a new figure (or on ``ax`` when given) and returns the figure; with ``name`` it
also saves ``<name>.pdf`` and ``<name>.png`` via :func:`save_figure`. Matplotlib runs headless (Agg); the
style is one small consistent rc set (:data:`STYLE`, applied by :func:`paper_style`). PDFs carry no
creation date, so the same inputs give the same file.

* :func:`plot_severity_kde`: density of projection scores per class along the severity axis (Figure 4).
* :func:`plot_category_means`: mean projection score per class, with CIs, per method (Figure 5).
* :func:`plot_knn_consistency`: cross-video k-NN diagonal consistency per class, per method (Figure 6).
* :func:`plot_loss_curves`: loss terms and validation loss per epoch from a JSONL training log.
* :func:`plot_confusion`: confusion-matrix heatmap (label fidelity).
* :func:`plot_contact_timeline`: contact intervals per body group over time (docs/design.md §7) with a strip of
  window labels.
"""
from __future__ import annotations

import json
import math
from contextlib import contextmanager
from pathlib import Path
from typing import Iterable, Mapping, Sequence

import os
import sys

import matplotlib

# Headless by default; a notebook kernel keeps its own (inline) backend.
if not os.environ.get("MPLBACKEND") and "ipykernel" not in sys.modules:
    matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from .. import paths  # noqa: E402
from ..outcomes import CLASS_NAMES, GROUPS  # noqa: E402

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


def _new(ax, figsize):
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


def _finish(fig, name, close=False):
    if name:
        save_figure(fig, name, close=close)
    return fig


# ------------------------------------------------------------------------------------- severity axis

def plot_severity_kde(scores, labels, ax=None, name: str | None = None, title: str | None = None,
                      grid: int = 256, bw: str | float = "scott"):
    """Per-class density (Gaussian KDE) of projection scores ``s`` along the severity axis, with mean lines.

    Classes with fewer than two distinct scores are drawn as a vertical line at their mean.
    """
    from scipy.stats import gaussian_kde

    s = np.asarray(scores, dtype=float)
    y = np.asarray(labels)
    fig, ax = _new(ax, (3.4, 2.2))
    with paper_style():
        lo, hi = (s.min(), s.max()) if s.size else (0.0, 1.0)
        pad = 0.1 * (hi - lo if hi > lo else 1.0)
        xs = np.linspace(lo - pad, hi + pad, grid)
        for c in range(3):
            sc = s[y == c]
            if sc.size == 0:
                continue
            cname = CLASS_NAMES[c]
            col = CLASS_COLORS[cname]
            lab = f"{cname} (n={sc.size})"
            if np.unique(sc).size >= 2:
                dens = gaussian_kde(sc, bw_method=bw)(xs)
                ax.fill_between(xs, dens, alpha=0.25, color=col, linewidth=0)
                ax.plot(xs, dens, color=col, label=lab)
            else:
                ax.axvline(sc.mean(), color=col, label=lab)
            ax.axvline(sc.mean(), color=col, linestyle="--", linewidth=0.8)
        ax.set_xlabel("projection score $s$ on the severity axis")
        ax.set_ylabel("density")
        if title:
            ax.set_title(title)
        ax.legend(loc="upper left")
    return _finish(fig, name)


def _means_table(means: Mapping) -> dict:
    """Normalise {method: category_means} or a single category_means dict to {method: {class: dict}}."""
    if all(k in CLASS_NAMES for k in means):
        return {"": means}
    return dict(means)


def plot_category_means(means: Mapping, ax=None, name: str | None = None, title: str | None = None):
    """Mean projection score per class along the severity axis, with CI error bars, one line per method.

    ``means`` is one :func:`~pharl_lib.evaluation.metrics.evaluate` ``category_means`` dict
    (``{class: {mean, lo, hi}}``), or ``{method: category_means}``.
    """
    table = _means_table(means)
    fig, ax = _new(ax, (3.0, 2.2))
    with paper_style():
        n = len(table)
        offsets = np.linspace(-0.15, 0.15, n) if n > 1 else [0.0]
        for off, (method, cm) in zip(offsets, table.items()):
            xs, ms, lo, hi = [], [], [], []
            for c, cname in enumerate(CLASS_NAMES):
                if cname not in cm:
                    continue
                d = cm[cname]
                xs.append(c + off)
                ms.append(d["mean"])
                lo.append(d.get("lo", np.nan))
                hi.append(d.get("hi", np.nan))
            ms, lo, hi = map(np.asarray, (ms, lo, hi))
            err = np.vstack([np.where(np.isfinite(lo), ms - lo, 0), np.where(np.isfinite(hi), hi - ms, 0)])
            ax.errorbar(xs, ms, yerr=err, marker="o", markersize=3.5, capsize=2, label=method or None)
        ax.set_xticks(range(3), CLASS_NAMES)
        ax.set_ylabel("mean projection score $s$")
        ax.axhline(0, color="0.7", linewidth=0.6, zorder=0)
        if title:
            ax.set_title(title)
        if n > 1 or next(iter(table)):
            ax.legend()
    return _finish(fig, name)


def plot_knn_consistency(knn: Mapping, ax=None, name: str | None = None, title: str | None = None):
    """Bars of the row-normalised diagonal (Supported@Supported, ...) per class; ``knn`` is one
    :func:`~pharl_lib.evaluation.metrics.knn_consistency` result or ``{method: result}``."""
    table = {"": knn} if "diagonal" in knn else dict(knn)
    fig, ax = _new(ax, (3.4, 2.2))
    with paper_style():
        n = len(table)
        width = 0.8 / max(n, 1)
        for j, (method, res) in enumerate(table.items()):
            vals = [res["diagonal"].get(c, np.nan) for c in CLASS_NAMES]
            ax.bar(np.arange(3) - 0.4 + width * (j + 0.5), vals, width, label=method or None)
        ax.set_xticks(range(3), [f"{c}@{c}" for c in CLASS_NAMES])
        ax.set_ylabel(f"neighbour consistency (k={next(iter(table.values())).get('k', '')})")
        ax.set_ylim(0, 1)
        ax.axhline(1 / 3, color="0.6", linestyle=":", linewidth=0.8)  # chance with a balanced database
        if title:
            ax.set_title(title)
        if n > 1 or next(iter(table)):
            ax.legend()
    return _finish(fig, name)


# ------------------------------------------------------------------------------------------ training

_NOT_LOSS = {"epoch", "step", "iter", "lr", "time", "time_s", "seconds", "seed", "lambda_phys", "bank_fill",
             "windows_per_s"}


def read_jsonl(path) -> list:
    """Records of a JSONL file (blank lines skipped); a malformed line raises naming the file and line."""
    out = []
    p = Path(path)
    for n, line in enumerate(p.read_text().splitlines(), 1):
        if not line.strip():
            continue
        try:
            out.append(json.loads(line))
        except json.JSONDecodeError as e:
            raise ValueError(f"{p.name}:{n}: not a JSON line ({e.msg})") from None
    return out


def _is_num(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and v is not None


def loss_keys(records: Sequence[Mapping]) -> list:
    """Loss keys of a training log in first-seen order: ``loss``/``val_loss``, every key containing
    ``loss``, and every loss term ``k`` that also has a validation twin ``val_k`` (the trainer's
    ``motion``/``physics``/``var`` with ``val_motion``/...)."""
    seen = []
    for r in records:
        for k, v in r.items():
            if _is_num(v) and k not in seen:
                seen.append(k)
    keys = []
    for k in seen:
        if k in _NOT_LOSS:
            continue
        if "loss" in k.lower() or f"val_{k}" in seen or (k.startswith("val_") and k[4:] in keys):
            keys.append(k)
    return keys


def plot_loss_curves(log, keys: Iterable[str] | None = None, x: str = "epoch", axes=None,
                     name: str | None = None, title: str | None = None):
    """Training loss and its terms (left) and validation loss and terms (right) per epoch, from a JSONL
    training log (``pharl_lib.learning.train``'s ``log.jsonl``).

    ``log`` is a path or a list of records. Event lines (``{"event": ...}``) and records without ``x`` are
    skipped; several records per ``x`` are averaged. Keys: ``keys``, or :func:`loss_keys`; ``val*`` keys go
    to the right panel. Missing values are gaps.
    """
    recs = read_jsonl(log) if isinstance(log, (str, Path)) else list(log)
    recs = [r for r in recs if isinstance(r, Mapping) and x in r and "event" not in r]
    keys = loss_keys(recs) if keys is None else list(keys)
    val_keys = [k for k in keys if k.lower().startswith("val")]
    train_keys = [k for k in keys if k not in val_keys]
    xs = sorted({r[x] for r in recs})

    def series(k):
        out = []
        for xv in xs:
            vals = [float(r[k]) for r in recs if r[x] == xv and _is_num(r.get(k)) and math.isfinite(float(r[k]))]
            out.append(np.mean(vals) if vals else np.nan)
        return np.asarray(out)

    if axes is None:
        with paper_style():
            fig, axes = plt.subplots(1, 2, figsize=(6.2, 2.2))
    fig = axes[0].figure
    with paper_style():
        for k in train_keys:
            axes[0].plot(xs, series(k), marker="o", markersize=2.5, label=k,
                         linewidth=1.6 if k == "loss" else 1.0)
        for k in val_keys:
            axes[1].plot(xs, series(k), marker="o", markersize=2.5, label=k,
                         linewidth=1.6 if k == "val_loss" else 1.0)
        axes[0].set_title("training loss terms")
        axes[1].set_title("validation loss")
        for a in axes:
            a.set_xlabel(x)
            a.set_ylabel("loss")
            if a.get_legend_handles_labels()[0]:
                a.legend()
        if title:
            fig.suptitle(title)
    return _finish(fig, name)


# ------------------------------------------------------------------------------------- label fidelity

def plot_confusion(cm, class_names: Sequence[str] = CLASS_NAMES, normalize: str | None = "true", ax=None,
                   name: str | None = None, title: str | None = None, xlabel: str = "predicted",
                   ylabel: str = "reference"):
    """Heatmap of a confusion matrix (rows = reference). ``normalize``: ``"true"`` (rows), ``"pred"``
    (columns), ``"all"`` or None (counts). Cells show the value and, when normalised, the count."""
    counts = np.asarray(cm, dtype=float)
    if normalize == "true":
        den = counts.sum(1, keepdims=True)
    elif normalize == "pred":
        den = counts.sum(0, keepdims=True)
    elif normalize == "all":
        den = np.array([[counts.sum()]])
    elif normalize is None:
        den = None
    else:
        raise ValueError(f"normalize must be 'true', 'pred', 'all' or None, got {normalize!r}")
    vals = counts if den is None else np.divide(counts, den, out=np.zeros_like(counts), where=den > 0)
    fig, ax = _new(ax, (2.6, 2.3))
    with paper_style():
        im = ax.imshow(vals, cmap="Blues", vmin=0, vmax=1 if den is not None else max(vals.max(), 1))
        for i in range(vals.shape[0]):
            for j in range(vals.shape[1]):
                txt = f"{vals[i, j]:.2f}\n({int(counts[i, j])})" if den is not None else f"{int(counts[i, j])}"
                ax.text(j, i, txt, ha="center", va="center", fontsize=6.5,
                        color="white" if vals[i, j] > 0.6 * (im.norm.vmax or 1) else "black")
        ax.set_xticks(range(vals.shape[1]), class_names[: vals.shape[1]])
        ax.set_yticks(range(vals.shape[0]), class_names[: vals.shape[0]])
        ax.set_xlabel(xlabel)
        ax.set_ylabel(ylabel)
        ax.spines[:].set_visible(False)
        if title:
            ax.set_title(title)
        fig.colorbar(im, ax=ax, fraction=0.046, pad=0.04)
    return _finish(fig, name)


# ----------------------------------------------------------------------------------- contact timeline

def _window_lanes(starts, ends):
    """Greedy lane per interval so overlapping windows sit on different rows."""
    lane_end: list = []
    lanes = []
    for a, b in zip(starts, ends):
        for k, e in enumerate(lane_end):
            if a >= e - 1e-9:
                lane_end[k] = b
                lanes.append(k)
                break
        else:
            lane_end.append(b)
            lanes.append(len(lane_end) - 1)
    return np.asarray(lanes, dtype=int), max(len(lane_end), 1)


def plot_contact_timeline(records: Sequence[Mapping], windows=None, label_col: str = "union",
                          duration_s: float | None = None, fall_interval: tuple | None = None, ax=None,
                          name: str | None = None, title: str | None = None):
    """Contact intervals per body group (head, trunk, arm, leg) over time, one row per group, with a strip
    of window labels below.

    ``records`` are docs/design.md §7 contact records (``group``, ``t_start``, ``t_end``, ``source``, ...): window
    contacts are solid bars, continuation contacts hatched and thinner. ``windows`` is a frame with
    ``start_s``, ``end_s`` and ``label_col`` (overlapping windows go on separate lanes, coloured by label).
    ``fall_interval`` = (start_s, end_s) is shaded.
    """
    recs = [r for r in records if r.get("group") in GROUP_ORDER]
    if duration_s is None:
        ends = [float(r["t_end"]) for r in recs]
        if windows is not None and len(windows):
            ends.append(float(np.max(windows["end_s"])))
        duration_s = max(ends) if ends else 1.0
    fig, ax = _new(ax, (6.0, 2.4))
    with paper_style():
        n_groups = len(GROUP_ORDER)
        for gi, group in enumerate(GROUP_ORDER):
            yc = n_groups - gi  # head on top
            for src, h, kw in (("window", 0.6, {}), ("continuation", 0.3, {"hatch": "////"})):
                spans = [(float(r["t_start"]), max(float(r["t_end"]) - float(r["t_start"]), 1e-3))
                         for r in recs if r["group"] == group and r.get("source", "window") == src]
                if spans:
                    ax.broken_barh(spans, (yc - h / 2, h), facecolors=GROUP_COLORS[group],
                                   alpha=0.9 if src == "window" else 0.45, edgecolor="none", **kw)
        yticks = [n_groups - gi for gi in range(n_groups)]
        ylabels = list(GROUP_ORDER)
        if windows is not None and len(windows):
            w = windows.sort_values("start_s")
            lanes, n_lanes = _window_lanes(w["start_s"].to_numpy(float), w["end_s"].to_numpy(float))
            lane_h = 0.8 / n_lanes
            for (_, row), lane in zip(w.iterrows(), lanes):
                lab = row[label_col]
                cname = CLASS_NAMES[int(lab)] if lab == lab else None
                ax.broken_barh([(float(row["start_s"]), float(row["end_s"]) - float(row["start_s"]))],
                               (-0.4 + lane * lane_h, lane_h * 0.9),
                               facecolors=CLASS_COLORS.get(cname, "0.8"), edgecolor="white", linewidth=0.3)
            yticks.append(0)
            ylabels.append(f"windows ({label_col})")
        handles = [plt.Rectangle((0, 0), 1, 1, facecolor="0.45"),
                   plt.Rectangle((0, 0), 1, 1, facecolor="0.75", hatch="////", edgecolor="0.3", linewidth=0)]
        names = ["window contact", "continuation contact"]
        if windows is not None and len(windows):
            handles += [plt.Rectangle((0, 0), 1, 1, color=CLASS_COLORS[c]) for c in CLASS_NAMES]
            names += list(CLASS_NAMES)
        ax.legend(handles, names, loc="lower right", ncol=len(names), bbox_to_anchor=(1.0, 1.0),
                  handlelength=1.2, columnspacing=0.8)
        if fall_interval is not None and all(v is not None and v == v for v in fall_interval):
            ax.axvspan(float(fall_interval[0]), float(fall_interval[1]), color="0.85", zorder=0)
        ax.set_yticks(yticks, ylabels)
        ax.set_xlim(0, duration_s)
        ax.set_ylim(-0.6, n_groups + 0.6)
        ax.set_xlabel("time (s)")
        if title:
            ax.set_title(title, loc="left", pad=16)   # above the legend row
    return _finish(fig, name)


# ------------------------------------------------------------------------------------- video frames

def plot_frame_strip(frames: np.ndarray, times: Sequence[float], ax=None, title: str | None = None):
    """A row of video frames (K, H, W, 3) uint8 with their times (s) under each, on one axes."""
    frames = np.asarray(frames)
    k, h, w, _ = frames.shape
    pad = max(1, w // 32)
    strip = np.full((h, k * w + (k - 1) * pad, 3), 255, dtype=np.uint8)
    for i, f in enumerate(frames):
        strip[:, i * (w + pad): i * (w + pad) + w] = f
    fig, ax = _new(ax, (1.2 * k, 1.2 * h / w + 0.3))
    with paper_style():
        ax.imshow(strip)
        ax.set_xticks([i * (w + pad) + w / 2 for i in range(k)], [f"{t:.1f} s" for t in times])
        ax.set_yticks([])
        for side in ("left", "bottom"):
            ax.spines[side].set_visible(False)
        ax.tick_params(length=0)
        if title:
            ax.set_title(title, loc="left")
    return fig


def plot_trajectory(frames: np.ndarray, times: Sequence[float], records: Sequence[Mapping], windows=None,
                    label_col: str = "gt_union", duration_s: float | None = None, fall_interval=None,
                    title: str | None = None, name: str | None = None):
    """Frame strip above the contact timeline (and window-label strip) of one trajectory."""
    with paper_style():
        fig, (a0, a1) = plt.subplots(2, 1, figsize=(7.0, 3.2), gridspec_kw={"height_ratios": [1.1, 1.0]})
    plot_frame_strip(frames, times, ax=a0, title=title)
    plot_contact_timeline(records, windows, label_col=label_col, duration_s=duration_s,
                          fall_interval=fall_interval, ax=a1)
    fig.tight_layout()
    return _finish(fig, name)
