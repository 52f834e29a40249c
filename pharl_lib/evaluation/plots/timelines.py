"""Contact timelines: contact intervals per body group over time (docs/design.md §7) with a strip of window
labels, a strip of video frames, and both together for one trajectory."""
from __future__ import annotations

from typing import Mapping, Sequence

import numpy as np

from .style import CLASS_COLORS, CLASS_NAMES, GROUP_COLORS, GROUP_ORDER, finish, new_axes, paper_style, plt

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
    fig, ax = new_axes(ax, (6.0, 2.4))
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
    return finish(fig, name)


# ------------------------------------------------------------------------------------- video frames

def plot_frame_strip(frames: np.ndarray, times: Sequence[float], ax=None, title: str | None = None):
    """A row of video frames (K, H, W, 3) uint8 with their times (s) under each, on one axes."""
    frames = np.asarray(frames)
    k, h, w, _ = frames.shape
    pad = max(1, w // 32)
    strip = np.full((h, k * w + (k - 1) * pad, 3), 255, dtype=np.uint8)
    for i, f in enumerate(frames):
        strip[:, i * (w + pad): i * (w + pad) + w] = f
    fig, ax = new_axes(ax, (1.2 * k, 1.2 * h / w + 0.3))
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
    return finish(fig, name)
