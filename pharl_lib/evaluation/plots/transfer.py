"""Figures of the sim-to-real notebook (07): the clips each domain feeds the encoder, and a run's scores over
one real clip."""
from __future__ import annotations

import numpy as np

from ...outcomes import CLASS_NAMES
from .style import CLASS_COLORS, finish, new_axes, paper_style, plt


def _pick(lab, n: int, seed: int) -> dict:
    """Up to ``n`` window rows per class, spread over clips (seeded)."""
    gen = np.random.default_rng(seed)
    out = {}
    y = lab["union"].to_numpy()
    for c in range(3):
        idx = np.flatnonzero(y == c)
        out[c] = gen.choice(idx, min(n, len(idx)), replace=False) if len(idx) else np.zeros(0, int)
    return out


def plot_crop_grid(sim_clips, sim_lab, real_clips, real_lab, n: int = 5, seed: int = 0, name: str | None = None):
    """The first frame of ``n`` clips per class (rows: Supported, Trunk, Head), SimFall on the left, real on
    the right: what the encoder sees in each domain."""
    with paper_style():
        fig, axes = plt.subplots(3, 2 * n, figsize=(1.2 * 2 * n, 3.2))
    for half, (clips, lab, title) in enumerate(((sim_clips, sim_lab, "SimFall"), (real_clips, real_lab, "real"))):
        picks = _pick(lab.reset_index(drop=True), n, seed)
        for c in range(3):
            for k in range(n):
                ax = axes[c, half * n + k]
                ax.set_axis_off()
                if k < len(picks[c]):
                    ax.imshow(np.asarray(clips[int(picks[c][k])])[0])
                if k == 0:
                    ax.set_title(f"{title} · {CLASS_NAMES[c]}", fontsize=7, loc="left",
                                 color=CLASS_COLORS[CLASS_NAMES[c]])
    fig.tight_layout(pad=0.3)
    return finish(fig, name)


def plot_window_scores(windows, scores, title: str = "", ax=None, name: str | None = None):
    """Severity scores of one clip's windows over time (window centres), each point coloured by the window's
    physics label (``windows.union``)."""
    fig, ax = new_axes(ax, (6.0, 2.6))
    t = (windows["start_s"].to_numpy() + windows["end_s"].to_numpy()) / 2
    y = windows["union"].to_numpy().astype(int)
    s = np.asarray(scores, float)
    ax.plot(t, s, "-", color="0.6", lw=1)
    for c in range(3):
        m = y == c
        if m.any():
            ax.scatter(t[m], s[m], s=18, color=CLASS_COLORS[CLASS_NAMES[c]], label=CLASS_NAMES[c], zorder=3)
    ax.set_xlabel("time (s), window centre")
    ax.set_ylabel("severity score s = z·v")
    ax.set_title(title, fontsize=9)
    ax.legend(fontsize=7, loc="best")
    fig.tight_layout()
    return finish(fig, name)
