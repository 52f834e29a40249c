"""Figures of the evaluation results: severity-axis densities (paper Figure 2), category means (Figure 3),
cross-video k-NN consistency (Figure 4), paired differences with their intervals and the label-fidelity
confusion matrix."""
from __future__ import annotations

from typing import Mapping, Sequence

import numpy as np

from .style import CLASS_COLORS, CLASS_NAMES, finish, new_axes, paper_style

# ------------------------------------------------------------------------------------- severity axis

def plot_severity_kde(scores, labels, ax=None, name: str | None = None, title: str | None = None,
                      grid: int = 256, bw: str | float = "scott"):
    """Per-class density (Gaussian KDE) of projection scores ``s`` along the severity axis, with mean lines.

    Classes with fewer than two distinct scores are drawn as a vertical line at their mean.
    """
    from scipy.stats import gaussian_kde

    s = np.asarray(scores, dtype=float)
    y = np.asarray(labels)
    fig, ax = new_axes(ax, (3.4, 2.2))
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
    return finish(fig, name)


def interval_errors(centre, lo, hi) -> np.ndarray:
    """(2, n) lengths of the error bars from ``centre`` down to ``lo`` and up to ``hi`` (``yerr``/``xerr``).

    Clipped at 0: a percentile interval need not contain its point estimate. A degenerate one (every
    resample gives the same value, e.g. a class in one trajectory) lies an ulp beside the sample mean,
    which sums in another order, and matplotlib refuses a negative error bar; the bar then ends at the
    centre. NaN bounds stay NaN."""
    c, lo, hi = (np.asarray(v, dtype=float) for v in (centre, lo, hi))
    return np.vstack([c - lo, hi - c]).clip(min=0)


def _means_table(means: Mapping) -> dict:
    """Normalise {method: category_means} or a single category_means dict to {method: {class: dict}}."""
    if all(k in CLASS_NAMES for k in means):
        return {"": means}
    return dict(means)


def plot_category_means(means: Mapping, ax=None, name: str | None = None, title: str | None = None):
    """Mean projection score per class along the severity axis, with CI error bars, one line per method.

    ``means`` is one :func:`~pharl_lib.evaluation.protocol.evaluate` ``category_means`` dict
    (``{class: {mean, lo, hi}}``), or ``{method: category_means}``.
    """
    table = _means_table(means)
    fig, ax = new_axes(ax, (3.0, 2.2))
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
            err = interval_errors(ms, np.where(np.isfinite(lo), lo, ms), np.where(np.isfinite(hi), hi, ms))
            ax.errorbar(xs, ms, yerr=err, marker="o", markersize=3.5, capsize=2, label=method or None)
        ax.set_xticks(range(3), CLASS_NAMES)
        ax.set_ylabel("mean projection score $s$")
        ax.axhline(0, color="0.7", linewidth=0.6, zorder=0)
        if title:
            ax.set_title(title)
        if n > 1 or next(iter(table)):
            ax.legend()
    return finish(fig, name)


def plot_knn_consistency(knn: Mapping, ax=None, name: str | None = None, title: str | None = None):
    """Bars of the row-normalised diagonal (Supported@Supported, ...) per class; ``knn`` is one
    :func:`~pharl_lib.evaluation.metrics.knn_consistency` result or ``{method: result}``."""
    table = {"": knn} if "diagonal" in knn else dict(knn)
    fig, ax = new_axes(ax, (3.4, 2.2))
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
    return finish(fig, name)


# ------------------------------------------------------------------------------------- paired differences

def plot_paired_deltas(table, metrics: Sequence[str] = ("spearman_rho", "poa_macro"), target: str = "union",
                       name: str | None = None, title: str | None = None):
    """Δ = method − other with its 95 % paired-bootstrap interval, one row per compared method, one panel
    per metric, one marker per split; ``table`` is :func:`pharl_lib.pipeline.paired_table`'s frame."""
    from .style import plt

    t = table[table.target == target]
    others = list(dict.fromkeys(t.other))
    splits = list(dict.fromkeys(t.split))
    with paper_style():
        fig, axes = plt.subplots(1, len(metrics), figsize=(2.6 * len(metrics), 0.35 * len(others) + 1.0),
                                 sharey=True, squeeze=False)
        for ax, metric in zip(axes[0], metrics):
            for j, split in enumerate(splits):
                d = t[(t.metric == metric) & (t.split == split)].set_index("other").reindex(others)
                yy = np.arange(len(others)) + (j - (len(splits) - 1) / 2) * 0.22
                err = interval_errors(d.delta, d.lo, d.hi)
                ax.errorbar(d.delta, yy, xerr=err, fmt="o", markersize=3.5, capsize=2, label=split)
            ax.axvline(0, color="0.5", linewidth=0.8)
            ax.set_yticks(range(len(others)), others)
            ax.set_xlabel(f"Δ {metric}")
        axes[0][0].invert_yaxis()
        axes[0][-1].legend(title="test set", loc="best")
        if title:
            fig.suptitle(title)
        fig.tight_layout()
    return finish(fig, name)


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
    fig, ax = new_axes(ax, (2.6, 2.3))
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
    return finish(fig, name)
