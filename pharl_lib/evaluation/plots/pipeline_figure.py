"""The paper's Figure 1 drawn from one trajectory's stored artifacts, stage by stage.

Rows, top to bottom: the video's frames; the humanoid retargeted to the motion the labeller saw (on
SimFall the noisy joints), rendered from the video's own camera; the labeller's simulated contacts with
the window labels under them; on SimFall the generating simulation's contacts (ground truth); and, when a
trained run's scores are given, each window's projection score on that run's severity axis.

Everything is read from the stage folders (``pipeline.benchmark``, ``motion``, ``contacts``, ``labels``),
so the figure shows what the pipeline actually produced; nothing is re-simulated.
"""
from __future__ import annotations

import json
from typing import Mapping

import numpy as np
import pandas as pd

from .style import CLASS_COLORS, CLASS_NAMES, finish, paper_style, plt
from .timelines import plot_contact_timeline, plot_frame_strip


def pick_trajectory(index: pd.DataFrame, lab: pd.DataFrame, split: str = "test") -> str:
    """A fall of ``split`` to show: the SimFall one with the most severe true outcome (then the most
    severe pipeline label), else any fall, else the first trajectory."""
    sim = set(index.traj_id[index.dataset == "simfall"])
    falls = lab[(lab.split == split) & lab.fall.astype(bool)]
    if len(falls):
        sort = [c for c in ("gt_union", "union") if c in falls]
        cand = falls[falls.traj_id.isin(sim)] if falls.traj_id.isin(sim).any() else falls
        return str(cand.sort_values(sort, ascending=False, kind="stable").traj_id.iloc[0])
    return str(lab.traj_id.iloc[0])


def _score_panel(ax, windows: pd.DataFrame, scores: Mapping, label_col: str, duration_s: float, title: str):
    """Each window's score as a horizontal bar over its [t0, t1], coloured by its label."""
    with paper_style():
        for w in windows.itertuples():
            s = scores.get(w.window_id)
            if s is None:
                continue
            c = CLASS_NAMES[int(getattr(w, label_col))]
            ax.plot([w.t0, w.t1], [s, s], color=CLASS_COLORS[c], linewidth=2.2, solid_capstyle="butt")
        ax.set_xlim(0, duration_s)
        ax.set_xlabel("time (s)")
        ax.set_ylabel("score $s$")
        ax.set_title(title, loc="left")
        handles = [plt.Line2D([], [], color=CLASS_COLORS[c], linewidth=2.2, label=c) for c in CLASS_NAMES]
        ax.legend(handles=handles, ncol=3, loc="upper left", fontsize="small")


def pipeline_figure(cfg, traj_id: str | None = None, scores: Mapping | None = None, score_title: str = "",
                    k: int = 6, name: str | None = None):
    """Figure 1 for ``traj_id`` (default :func:`pick_trajectory` on the test split): ``(figure, info)``.

    ``scores`` maps window_id -> projection score of a trained run (adds the last row); ``info`` holds the
    trajectory id and, for SimFall, the estimator noise and the retargeting fit (cm) and stature (m).
    """
    from ... import pipeline
    from ...motion import load_motion, mpjpe
    from ...physics.retarget import retarget
    from ...physics.view import render_retargeted
    from ...simfall.generate import simfall_root
    from ...video import sample_frames

    index = pipeline.benchmark(cfg, progress=False)
    lab = pipeline.labels(cfg, index, progress=False)
    traj_id = traj_id or pick_trajectory(index, lab)
    row = index.set_index("traj_id").loc[traj_id]
    mot = load_motion(pipeline.motion_dir(cfg, index) / f"{traj_id}.npz")
    rt = retarget(mot.joints, mot.conf, mot.fps, name=traj_id)
    info = {"traj_id": traj_id, "fit_cm": 100 * rt.mean_error, "stature_m": rt.stature}
    video, times = sample_frames(pipeline.video_path_fn(cfg)(index[index.traj_id == traj_id].iloc[0]), k=k)
    meta = json.loads(row.meta) if isinstance(row.meta, str) and row.meta else {}
    hum = None
    if "camera" in meta:   # real videos carry no calibrated camera in the index
        hum = render_retargeted(rt, meta["camera"], int(row.width), int(row.height))
        hum = hum[np.clip(np.round(times * mot.fps).astype(int), 0, len(hum) - 1)]
    pred = pipeline.paths.read_json(pipeline.contacts_dir(cfg, index) / f"{traj_id}.json")["records"]
    truth = None
    if row.dataset == "simfall":
        root = simfall_root(cfg)
        truth = pipeline.paths.read_json(root / "contacts" / f"{traj_id}.json")["records"]
        info["noise_mpjpe_cm"] = 100 * mpjpe(mot.joints, np.load(root / "joints" / f"{traj_id}.npz")["joints"])
    w = lab[lab.traj_id == traj_id]
    dur = float(row.n_frames / row.fps)

    panels = ["video"] + (["humanoid"] if hum is not None else []) + ["labels"] + \
        (["truth"] if truth is not None else []) + (["scores"] if scores is not None else [])
    heights = {"video": 1.0, "humanoid": 1.0, "labels": 1.1, "truth": 1.1, "scores": 0.9}
    with paper_style():
        fig, axes = plt.subplots(len(panels), 1, figsize=(7.0, 1.6 * len(panels)),
                                 gridspec_kw={"height_ratios": [heights[p] for p in panels]})
    ax = dict(zip(panels, np.atleast_1d(axes)))
    plot_frame_strip(video, times, ax=ax["video"], title=f"1 · video ({traj_id})")
    if hum is not None:
        plot_frame_strip(hum, times, ax=ax["humanoid"], title="2 · motion retargeted onto the humanoid, same camera")
    plot_contact_timeline(pred, w, label_col="union", duration_s=dur, ax=ax["labels"],
                          title="3 · simulated contacts and the window labels (union)")
    if truth is not None:
        plot_contact_timeline(truth, w, label_col="gt_union", duration_s=dur, ax=ax["truth"],
                              title="ground truth: the generating simulation's contacts")
    if scores is not None:
        _score_panel(ax["scores"], w, scores, "union", dur, score_title or "4 · encoder: score on the severity axis")
    fig.tight_layout()
    return finish(fig, name), info
