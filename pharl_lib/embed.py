"""``python -m pharl_lib embed VIDEO... --run RUN_DIR``: a trained encoder on any video file.

For each video: windows on the video's own decoded clock with the run's ``windows`` settings, clips at
the run's ``clips`` size (the same sampling as :mod:`pharl_lib.data.clips`), the embedding of every
window from the run's ``best.pt``, and its severity score ``s = z . v`` along the run's axis ``v``
(``metrics.json`` -> ``best.test.axis``, fitted on the run's train split; paper Eq. 8).

Writes, into ``--out`` (default ``<RUN_DIR>/embed``):

- ``<stem>_windows.csv``: ``video, window, start_s, end_s, score, e0..e{D-1}``;
- ``<stem>_score.pdf`` / ``.png``: the score over time with frames of the video under it, and the run's
  test-split class means of the score for scale;
- ``embed_report.csv``: one row per video, ``ok`` or the reason it could not be read (the others are
  still processed).

A run folder without ``metrics.json``, without an axis or without ``best.pt`` is an :class:`EmbedError`
naming the file.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from . import paths


class EmbedError(ValueError):
    """A run folder or video that cannot be embedded; the message names the file and the reason."""


def load_run(run_dir) -> dict:
    """The run's encoder, axis, window/clip settings and test-split class means of the score."""
    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        raise EmbedError(f"{run_dir}: run folder does not exist")
    mpath, ckpt = run_dir / "metrics.json", run_dir / "best.pt"
    if not mpath.exists():
        raise EmbedError(f"{mpath}: missing (not a finished training run folder)")
    try:
        metrics = paths.read_json(mpath)
    except ValueError as exc:
        raise EmbedError(f"{mpath}: not valid JSON ({exc})") from exc
    axis = ((metrics.get("best") or {}).get("test") or {}).get("axis")
    if axis is None:
        raise EmbedError(f"{mpath}: no severity axis (best.test.axis); the run was not evaluated")
    axis = np.asarray(axis, dtype=np.float64)
    if axis.ndim != 1 or not np.isfinite(axis).all():
        raise EmbedError(f"{mpath}: best.test.axis is not a finite vector")
    if not ckpt.exists():
        raise EmbedError(f"{ckpt}: missing encoder checkpoint")
    cfg = ((metrics.get("provenance") or {}).get("config") or {})
    win, clips = cfg.get("windows") or {}, cfg.get("clips") or {}
    if not win or not clips:
        raise EmbedError(f"{mpath}: provenance.config lacks the windows/clips settings")
    from .learning.train import load_encoder

    try:
        model = load_encoder(ckpt)
    except Exception as exc:  # noqa: BLE001
        raise EmbedError(f"{ckpt}: cannot load the encoder ({type(exc).__name__}: {exc})") from exc
    if getattr(model, "embed_dim", len(axis)) != len(axis):
        raise EmbedError(f"{mpath}: axis has {len(axis)} dims, the encoder {model.embed_dim}")
    means = ((metrics["best"]["test"].get("category_means")) or {})
    return {"model": model, "axis": axis, "windows": win, "clips": clips, "category_means": means,
            "run_dir": run_dir, "method": metrics.get("method", ""), "seed": metrics.get("seed", "")}


class _W:
    def __init__(self, d):
        self.length_s, self.stride_s, self.fps = float(d["length_s"]), float(d["stride_s"]), float(d["fps"])


def video_windows(path, wcfg: dict) -> tuple[pd.DataFrame, np.ndarray]:
    """Windows of one video on its decoded clock (and the decoded timestamps)."""
    from .video import iter_frames
    from .data.windows import make_windows

    ts = np.asarray([t for t, _ in iter_frames(path, lazy=True)], np.float64)
    fps = (len(ts) - 1) / (ts[-1] - ts[0]) if len(ts) > 1 and ts[-1] > ts[0] else 30.0
    row = {"traj_id": Path(path).stem, "dataset": "video", "subject": "", "video": str(path), "fps": fps,
           "n_frames": len(ts), "fall": False, "fall_start": None, "fall_end": None, "split": "", "meta": "{}"}
    win = make_windows(pd.DataFrame([row]), _W(wcfg), {row["traj_id"]: ts})
    return win, ts


def embed_video(path, run: dict) -> pd.DataFrame:
    """Embeddings and scores of one video's windows (columns of ``<stem>_windows.csv``)."""
    from .data.clips import fill_video_clips
    from .data.windows import n_clip_frames
    from .learning.train import embed

    w = _W(run["windows"])
    win, _ = video_windows(path, run["windows"])
    F, W, H = n_clip_frames(w), int(run["clips"]["width"]), int(run["clips"]["height"])
    arr = np.zeros((len(win), F, H, W, 3), np.uint8)
    fill_video_clips(arr, np.arange(len(win)), win.start_s.to_numpy(float), Path(path), F, w.fps, (W, H))
    z = embed(run["model"], arr)
    score = z.astype(np.float64) @ run["axis"]
    out = pd.DataFrame({"video": Path(path).name, "window": np.arange(len(win)), "start_s": win.start_s.to_numpy(),
                        "end_s": win.end_s.to_numpy(), "score": score})
    emb = pd.DataFrame(z, columns=[f"e{i}" for i in range(z.shape[1])])
    return pd.concat([out, emb], axis=1)


def plot_scores(table: pd.DataFrame, video, run: dict, n_frames: int = 6):
    """Score over time (window centres) with ``n_frames`` frames of the video under it."""
    import matplotlib.pyplot as plt

    from .video import sample_frames

    frames, times = sample_frames(video, n_frames)
    fig = plt.figure(figsize=(8, 4.2))
    gs = fig.add_gridspec(2, n_frames, height_ratios=[2.2, 1])
    ax = fig.add_subplot(gs[0, :])
    mid = (table.start_s + table.end_s) / 2
    ax.plot(mid, table.score, "-o", ms=3, color="C3", label="window score")
    colors = {"Supported": "C2", "Trunk": "C1", "Head": "C0"}
    for name, m in run.get("category_means", {}).items():
        if isinstance(m, dict) and m.get("mean") is not None and np.isfinite(m["mean"]):
            ax.axhline(m["mean"], ls="--", lw=0.8, color=colors.get(name, "0.5"), label=f"test mean {name}")
    ax.set_xlim(0, max(float(table.end_s.max()), float(times[-1])))
    ax.set_xlabel("time (s), window centre")
    ax.set_ylabel("severity score s = z·v")
    ax.set_title(f"{Path(video).name}: {run.get('method', '')} seed {run.get('seed', '')}", fontsize=9)
    ax.legend(fontsize=7, loc="best")
    for k in range(n_frames):
        a = fig.add_subplot(gs[1, k])
        a.imshow(frames[k])
        a.set_axis_off()
        a.set_title(f"{times[k]:.1f} s", fontsize=7)
    fig.tight_layout()
    return fig


def embed_videos(videos, run_dir, out_dir=None, plot: bool = True) -> pd.DataFrame:
    """Embed every video (see the module docstring); returns the per-video report."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from .video import VideoError

    run = load_run(run_dir)
    out_dir = Path(out_dir) if out_dir else Path(run_dir) / "embed"
    out_dir.mkdir(parents=True, exist_ok=True)
    report, used = [], set()
    for v in videos:
        v = Path(v)
        name = v.stem
        parts = [p for p in v.parent.parts[::-1] if p not in ("/", "")]
        while name in used and parts:          # Subject 4/Fall/01.mp4 vs Subject 4/ADL/01.mp4
            name = f"{parts.pop(0)}_{name}".replace(" ", "_")
        used.add(name)
        try:
            if not v.is_file():
                raise VideoError(f"{v}: no such file")
            table = embed_video(v, run)
        except (VideoError, OSError) as exc:
            report.append({"video": str(v), "status": "unreadable", "reason": str(exc), "n_windows": 0,
                           "name": name})
            continue
        paths.write_csv(out_dir / f"{name}_windows.csv", table)
        if plot:
            fig = plot_scores(table, v, run)
            for ext in ("pdf", "png"):
                fig.savefig(out_dir / f"{name}_score.{ext}", dpi=120)
            plt.close(fig)
        report.append({"video": str(v), "status": "ok", "reason": "", "n_windows": len(table), "name": name})
    rep = pd.DataFrame(report, columns=["video", "status", "reason", "n_windows", "name"])
    paths.write_csv(out_dir / "embed_report.csv", rep)
    return rep
