"""The paper's Figure 1 drawn from one trajectory's stored artifacts, stage by stage.

Rows, top to bottom: the video's frames; the humanoid retargeted to the motion the labeller saw (on
SimFall the noisy joints), rendered from the video's own camera; the labeller's simulated contacts with
the window labels under them; on SimFall the generating simulation's contacts (ground truth); and, when a
trained run's scores are given, each window's projection score on that run's severity axis.

The panels come from :func:`pharl_lib.pipeline.trajectory_panels`, which reads the stage folders
(benchmark, motion, contacts, labels), so the figure shows what the pipeline produced; nothing is
re-simulated.
"""
from __future__ import annotations

from typing import Mapping

import numpy as np

from .style import CLASS_COLORS, CLASS_NAMES, finish, paper_style, plt
from .timelines import plot_contact_timeline, plot_frame_strip


def _score_panel(ax, windows: pd.DataFrame, scores: Mapping, label_col: str, duration_s: float, title: str):
    """Each window's score as a horizontal bar over its [start_s, end_s], coloured by its label."""
    with paper_style():
        for w in windows.itertuples():
            s = scores.get(w.window_id)
            if s is None:
                continue
            c = CLASS_NAMES[int(getattr(w, label_col))]
            ax.plot([w.start_s, w.end_s], [s, s], color=CLASS_COLORS[c], linewidth=2.2, solid_capstyle="butt")
        ax.set_xlim(0, duration_s)
        ax.set_xlabel("time (s)")
        ax.set_ylabel("score $s$")
        ax.set_title(title, loc="left")
        handles = [plt.Line2D([], [], color=CLASS_COLORS[c], linewidth=2.2, label=c) for c in CLASS_NAMES]
        ax.legend(handles=handles, ncol=3, loc="lower right", bbox_to_anchor=(1.0, 1.0), frameon=False, fontsize="small")


def pipeline_figure(panels: Mapping, scores: Mapping | None = None, score_title: str = "", name: str | None = None):
    """Figure 1 from :func:`pharl_lib.pipeline.trajectory_panels` output; ``scores`` maps window_id ->
    projection score of a trained run (adds the last row)."""
    hum, truth, w, dur = panels["humanoid"], panels["truth"], panels["windows"], panels["duration_s"]
    rows = ["video"] + (["humanoid"] if hum is not None else []) + ["labels"] + \
        (["truth"] if truth is not None else []) + (["scores"] if scores is not None else [])
    heights = {"video": 1.0, "humanoid": 1.0, "labels": 1.1, "truth": 1.1, "scores": 0.9}
    with paper_style():
        fig, axes = plt.subplots(len(rows), 1, figsize=(7.0, 1.6 * len(rows)),
                                 gridspec_kw={"height_ratios": [heights[p] for p in rows]})
    ax = dict(zip(rows, np.atleast_1d(axes)))
    plot_frame_strip(panels["video"], panels["times"], ax=ax["video"], title=f"1 · video ({panels['traj_id']})")
    if hum is not None:
        plot_frame_strip(hum, panels["times"], ax=ax["humanoid"],
                         title="2 · motion retargeted onto the humanoid, same camera")
    plot_contact_timeline(panels["records"], w, label_col="union", duration_s=dur, ax=ax["labels"],
                          title="3 · simulated contacts and the window labels (union)")
    if truth is not None:
        plot_contact_timeline(truth, w, label_col="gt_union", duration_s=dur, ax=ax["truth"],
                              title="ground truth: the generating simulation's contacts")
    if scores is not None:
        _score_panel(ax["scores"], w, scores, "union", dur, score_title or "4 · encoder: score on the severity axis")
    fig.tight_layout()
    return finish(fig, name)
