"""``python -m pharl_lib embed VIDEO... --run RUN_DIR``: a trained encoder on any video file.

``RUN_DIR`` is a run folder as ``python -m pharl_lib train`` writes it (:data:`RUN_LAYOUT`). Its
evaluation is the one under the settings its ``run.json`` records, keyed as the current code keys it
(:func:`pharl_lib.pipeline.eval_key`; ``--eval KEY`` picks another ``eval/<KEY>``). For each video:
windows on the video's own decoded clock with the run's ``windows`` settings, clips at the run's ``clips``
size and crop (the sampling of :mod:`pharl_lib.data.clips`), the embedding of every window from the run's
``best.pt``, and its severity score ``s = z . v`` along the evaluation's axis ``v`` (``metrics.json`` ->
``best.<target>.train.axis``, fitted on the training world's train split; paper Eq. 8).

Writes, into ``--out`` (default ``<RUN_DIR>/eval/<key>/embed``):

- ``<name>_windows.csv``: ``video, window, start_s, end_s, score, person, e0..e{D-1}`` (``person``: the
  share of the window's frames where the person was found, for person crops; NaN for full frames);
- ``<name>_score.pdf`` / ``.png``: the score over time with frames of the video under it, and the
  evaluation's test-split class means of the score for scale;
- ``embed_report.csv``: one row per video: ``ok``, ``no_person`` (person crops, and no window shows a
  person: its windows are whole frames) or ``unreadable``, with the reason; the others are still
  processed. A video shorter than one window gets one window, as in the pipeline's windows;
- ``embed.json``: the run, evaluation key, target and checkpoint the scores come from.

A run folder that is not one (missing, older layout, not evaluated under its settings) is an
:class:`EmbedError` that says what to run.
"""
from __future__ import annotations

import json
import shlex
from pathlib import Path

import numpy as np
import pandas as pd

from . import paths
from .errors import PharlError

RUN_LAYOUT = ("<run>/run.json, <run>/best.pt and <run>/eval/<evaluation key>/metrics.json "
              "(the folder `python -m pharl_lib train` writes under artifacts/runs/<key>/<method>/<seed>)")
AXIS_SPLITS = ("train", "test", "world", "val")   # every entry of one target holds the same train-split axis
SHIPPED = "shipped.json"     # a shipped run folder (tools/ship_checkpoint.py): which evaluation it carries


class EmbedError(PharlError, ValueError):
    """A run folder or video that cannot be embedded; the message names the file and what to do."""


def _set_text(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    return value if isinstance(value, str) else json.dumps(value)


def run_config(stored: dict):
    """The config recorded in a ``run.json``, rebuilt by the current code: ``(cfg, sets, unknown)``.

    ``sets``: the ``--set section.field=value`` items that turn the recorded profile into the recorded
    config (fields that key nothing left out), so ``train --profile P`` with them reproduces the run's
    config; ``unknown``: recorded fields the current code does not have (ignored).
    """
    from .config import NOT_HASHED, load_config

    profile = stored.get("profile")
    base = load_config(profile).to_dict()
    sets, unknown = [], []
    for sec, fields in stored.items():
        if sec == "profile":
            continue
        if sec not in base or not isinstance(fields, dict):
            unknown.append(sec)
            continue
        for name, value in fields.items():
            if name not in base[sec]:
                unknown.append(f"{sec}.{name}")
            elif name not in NOT_HASHED and value != base[sec][name]:
                sets.append(f"{sec}.{name}={_set_text(value)}")
    return load_config(profile, sets=sets), sets, unknown


def train_command(profile: str, method: str, seed, sets) -> str:
    """The ``python -m pharl_lib train`` command line that trains (or finds) and evaluates one run."""
    parts = ["python", "-m", "pharl_lib", "train", "--profile", profile, "--method", method, "--seed", str(seed)]
    for s in sets:
        parts += ["--set", s]
    return " ".join(shlex.quote(p) for p in parts)


def _run_folder(run_dir: Path) -> tuple[Path, str | None]:
    """``(run folder, evaluation key or None)``; ``<run>/eval/<key>`` is taken as that evaluation."""
    if not run_dir.is_dir():
        raise EmbedError(f"{run_dir}: run folder does not exist")
    if run_dir.parent.name == "eval" and (run_dir.parent.parent / "run.json").exists():
        return run_dir.parent.parent, run_dir.name
    if (run_dir / SHIPPED).exists():             # a run shipped with the repository: its one evaluation
        return run_dir, paths.read_json(run_dir / SHIPPED)["eval_key"]
    if not (run_dir / "run.json").exists():
        if (run_dir / "metrics.json").exists():
            raise EmbedError(f"{run_dir}: a run folder of an older layout (metrics.json in the run folder, no "
                             f"run.json); embed reads {RUN_LAYOUT}: train the run again with the current code")
        raise EmbedError(f"{run_dir}: not a training run folder (no run.json); embed reads {RUN_LAYOUT}")
    return run_dir, None


def load_run(run_dir, eval_key: str | None = None, target: str = "union", device: str = "cpu") -> dict:
    """The run's encoder (``best.pt`` on ``device``), its evaluation's severity axis and test-split class
    means for ``target``, and the run's config (windows, clips) under the current code.

    Without ``eval_key`` the evaluation is the one the run's recorded settings key (which builds the
    training world's labels if they are not cached). Raises :class:`EmbedError`.
    """
    from . import pipeline
    from .config import ConfigError

    rdir, key = _run_folder(Path(run_dir))
    key = eval_key or key
    info_path, ckpt = rdir / "run.json", rdir / "best.pt"
    try:
        info = paths.read_json(info_path)
        method, seed = info["method"], info["seed"]
        cfg, sets, unknown = run_config(info["config"])
    except (ValueError, KeyError, TypeError) as exc:
        why = exc if isinstance(exc, ConfigError) else f"{type(exc).__name__}: {exc}"
        raise EmbedError(f"{info_path}: cannot rebuild the run's config under the current code ({why}); "
                         f"train the run again") from exc
    if not ckpt.exists():
        raise EmbedError(f"{ckpt}: missing encoder checkpoint (training has not finished: run "
                         f"{train_command(cfg.profile, method, seed, sets)})")
    if key is None:
        key = pipeline.eval_key(cfg, pipeline.labels(cfg, progress=False))
    edir = rdir / "eval" / key
    mpath = edir / "metrics.json"
    if not mpath.exists():
        cmd = train_command(cfg.profile, method, seed, sets)
        msg = f"{rdir}: no evaluation {key} (eval/{key}/metrics.json)"
        if eval_key is None:
            msg += f" under the settings of its run.json; evaluate it with: {cmd}"
            try:
                home = pipeline.run_dir(cfg, method, seed)
            except KeyError:                 # a method the current code does not have
                home = None
            if home is None or home.resolve() != rdir.resolve():
                msg += f" (which evaluates {home or 'no run: unknown method'}, not this folder)"
        others = sorted(p.parent.name for p in (rdir / "eval").glob("*/metrics.json"))
        if others:
            msg += f"; evaluations in this folder: {', '.join(others)} (--eval KEY embeds with one)"
        if (rdir / "metrics.json").exists():
            msg += "; metrics.json in the run folder itself is an evaluation of an older layout, not read"
        if unknown:
            msg += f"; run.json fields the current code does not have: {', '.join(unknown[:6])}"
        raise EmbedError(msg)
    try:
        metrics = paths.read_json(mpath)
    except ValueError as exc:
        raise EmbedError(f"{mpath}: not valid JSON ({exc})") from exc
    best = metrics.get("best") or {}
    if target not in best:
        raise EmbedError(f"{mpath}: no target {target!r}; targets: {', '.join(metrics.get('targets', []))}")
    res = best[target]
    axis = next((res[s]["axis"] for s in AXIS_SPLITS if isinstance(res.get(s), dict) and "axis" in res[s]), None)
    if axis is None:
        raise EmbedError(f"{mpath}: no severity axis (best.{target}.train.axis), an evaluation of an older "
                         f"version: delete {edir} and run {train_command(cfg.profile, method, seed, sets)}")
    axis = np.asarray(axis, dtype=np.float64)
    if axis.ndim != 1 or not np.isfinite(axis).all():
        raise EmbedError(f"{mpath}: best.{target}.train.axis is not a finite vector")
    from .learning.device import resolve_device
    from .learning.inference import load_encoder

    resolve_device(device)               # --device cuda without a GPU: DeviceUnavailable, not a load error
    try:
        model = load_encoder(ckpt, device)
    except Exception as exc:  # noqa: BLE001  (a corrupt or foreign checkpoint: say which file)
        raise EmbedError(f"{ckpt}: cannot load the encoder ({type(exc).__name__}: {exc})") from exc
    if model.embed_dim != len(axis):
        raise EmbedError(f"{mpath}: the axis has {len(axis)} dims, the encoder {model.embed_dim}")
    means = (res.get("test") or {}).get("category_means", {})
    return {"model": model, "axis": axis, "cfg": cfg, "category_means": means, "run_dir": rdir, "eval_key": key,
            "eval_dir": edir, "target": target, "method": method, "seed": seed,
            "domain": list(cfg.data.datasets), "axis_source": f"the run's own ({', '.join(cfg.data.datasets)} train split)"}


SIMFALL_ONLY_WARNING = ("{run} was trained on SimFall alone: its own severity axis comes from synthetic video and "
                        "need not order real falls the right way (notebook 07). Fit the axis on the physics labels "
                        "of your own videos with --axis-from DATASET.")


def domain_warning(run: dict) -> str:
    """A warning for a run trained on SimFall alone that scores video (empty for any other run)."""
    return SIMFALL_ONLY_WARNING.format(run=run["run_dir"]) if set(run["domain"]) == {"simfall"} else ""


def axis_from(run: dict, dataset: str) -> tuple[np.ndarray, dict]:
    """Eq. 8's axis refitted on the physics labels of ``dataset``'s videos (its root from
    ``PHARL_DATA_<DATASET>``), embedded by ``run``'s encoder: the Head centroid (else the Trunk-or-Head one)
    minus the Supported one, over every labelled window. Refused (:class:`EmbedError`, naming the dataset)
    when no window has a contact label."""
    from .evaluation.metrics import severity_axis
    from .learning.inference import embed_clips
    from .pipeline.sim_to_real import NoRealData, real_world

    cfg = run["cfg"]
    try:
        _, lab, arr = real_world(cfg, [dataset])
    except NoRealData as exc:
        raise EmbedError(f"--axis-from {dataset}: {exc}") from exc
    y = pd.to_numeric(lab[run["target"].removeprefix("gt_")]).to_numpy().astype(int)
    if not (y > 0).any():
        raise EmbedError(f"--axis-from {dataset}: none of its {len(y)} windows has a Trunk or Head label, so no "
                         f"severity axis can be fitted on it")
    if not (y == 0).any():
        raise EmbedError(f"--axis-from {dataset}: none of its {len(y)} windows is Supported, so no axis can be fitted")
    z = embed_clips(run["model"], arr, features=cfg.evaluation.features)              # (N, D)
    yy = y if (y == 2).any() else np.where(y > 0, 2, 0)
    axis = severity_axis(z, yy)
    return axis, {"dataset": dataset, "windows": int(len(y)), "contact_windows": int((y > 0).sum()),
                  "head_windows": int((y == 2).sum()), "clips": int(lab.traj_id.nunique())}


def video_windows(path, wcfg) -> pd.DataFrame:
    """The windows of one video on its decoded clock (``wcfg``: a :class:`~pharl_lib.config.WindowConfig`)."""
    from .data.windows import make_windows
    from .video import iter_frames

    ts = np.asarray([t for t, _ in iter_frames(path, lazy=True)], np.float64)
    fps = (len(ts) - 1) / (ts[-1] - ts[0]) if len(ts) > 1 and ts[-1] > ts[0] else 30.0
    row = {"traj_id": Path(path).stem, "dataset": "video", "subject": "", "video": str(path), "fps": fps,
           "n_frames": len(ts), "fall": False, "fall_start": None, "fall_end": None, "split": "", "meta": "{}"}
    return make_windows(pd.DataFrame([row]), wcfg, {row["traj_id"]: ts})


def video_pose(path, out_dir):
    """BlazePose on one video (:mod:`pharl_lib.pose.worker`, the pose environment), its track written to
    ``out_dir/<stem>.npz`` once; None when it cannot be read."""
    from .pose.blazepose import PoseError, load_pose
    from .pose.worker import run_jobs

    out = Path(out_dir) / f"{Path(path).stem}.npz"
    if not out.exists():
        out.parent.mkdir(parents=True, exist_ok=True)
        run_jobs([{"id": Path(path).stem, "video": str(path), "out": out}], progress=False)
    try:
        return load_pose(out) if out.exists() else None
    except PoseError:
        return None


def embed_video(path, run: dict, pose_dir=None) -> pd.DataFrame:
    """Embeddings and scores of one video's windows (the columns of ``<name>_windows.csv``). With
    ``clips.person_source = "pose"`` BlazePose places the crops (its track cached in ``pose_dir``)."""
    from .data.clips import fill_video_clips, fill_video_crops, window_person_share
    from .data.windows import n_clip_frames
    from .evaluation.metrics import severity_scores
    from .learning.inference import embed_clips

    cfg = run["cfg"]
    win = video_windows(path, cfg.windows)
    F, fps, size = n_clip_frames(cfg.windows), float(cfg.windows.fps), (int(cfg.clips.width), int(cfg.clips.height))
    arr = np.zeros((len(win), F, size[1], size[0], 3), np.uint8)
    rows, starts = np.arange(len(win)), win.start_s.to_numpy(float)
    person = np.full(len(win), np.nan)
    if len(win) and cfg.clips.crop == "full":
        fill_video_clips(arr, rows, starts, Path(path), F, fps, size)
    elif len(win):                       # the crops the run's clip cache was cut with
        track = (video_pose(path, pose_dir or Path(run["eval_dir"]) / "embed" / "pose")
                 if cfg.clips.person_source == "pose" else None)
        _, track = fill_video_crops(arr, rows, starts, Path(path), F, fps, size, float(cfg.clips.crop_margin),
                                    float(cfg.clips.crop_min_frac), pose=track, fit=cfg.clips.crop_fit)
        person = window_person_share(track, starts, F, fps)
    z = embed_clips(run["model"], arr)
    out = pd.DataFrame({"video": Path(path).name, "window": rows, "start_s": win.start_s.to_numpy(),
                        "end_s": win.end_s.to_numpy(), "score": severity_scores(z, run["axis"]), "person": person})
    return pd.concat([out, pd.DataFrame(z, columns=[f"e{i}" for i in range(z.shape[1])])], axis=1)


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
    ax.set_title(f"{Path(video).name}: {run.get('method', '')} seed {run.get('seed', '')}, "
                 f"evaluation {run.get('eval_key', '')}", fontsize=9)
    ax.legend(fontsize=7, loc="best")
    for k in range(n_frames):
        a = fig.add_subplot(gs[1, k])
        a.imshow(frames[k])
        a.set_axis_off()
        a.set_title(f"{times[k]:.1f} s", fontsize=7)
    fig.tight_layout()
    return fig


REPORT_COLUMNS = ["video", "status", "reason", "n_windows", "name"]


def _status(table: pd.DataFrame, cfg) -> tuple[str, str]:
    if cfg.clips.crop != "full" and not (table.person > 0).any():
        how = "BlazePose" if cfg.clips.person_source == "pose" else "background subtraction"
        return "no_person", f"no person found in any window ({how}): scores of whole frames"
    return "ok", ""


def embed_videos(videos, run_dir, out_dir=None, plot: bool = True, eval_key: str | None = None,
                 target: str = "union", device: str = "cpu", axis_dataset: str | None = None) -> pd.DataFrame:
    """Embed every video (see the module docstring); returns the per-video report (``attrs``: the run, the
    domain it was trained on, where its axis comes from, and a warning for a SimFall-only run).
    ``axis_dataset`` refits the axis on that dataset's physics labels (:func:`axis_from`)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from .video import VideoError

    run = load_run(run_dir, eval_key, target, device)
    warning = domain_warning(run)
    axis_info = None
    if axis_dataset:
        run["axis"], axis_info = axis_from(run, axis_dataset)
        run["axis_source"] = f"refitted on the physics labels of {axis_dataset} ({axis_info['windows']} windows)"
        run["category_means"] = {}
        warning = ""
    out_dir = Path(out_dir) if out_dir else run["eval_dir"] / "embed"
    out_dir.mkdir(parents=True, exist_ok=True)
    paths.write_json(out_dir / "embed.json", {"run": str(run["run_dir"]), "eval_key": run["eval_key"],
                                              "target": run["target"], "checkpoint": "best",
                                              "method": run["method"], "seed": run["seed"],
                                              "trained_on": run["domain"], "axis": run["axis_source"],
                                              "axis_from": axis_info, "warning": warning})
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
            table = embed_video(v, run, pose_dir=out_dir / "pose")
        except (VideoError, OSError) as exc:
            report.append({"video": str(v), "status": "unreadable", "reason": str(exc), "n_windows": 0, "name": name})
            continue
        status, reason = _status(table, run["cfg"])
        report.append({"video": str(v), "status": status, "reason": f"{v}: {reason}" if reason else "",
                       "n_windows": len(table), "name": name})
        paths.write_csv(out_dir / f"{name}_windows.csv", table)
        if plot:
            fig = plot_scores(table, v, run)
            for ext in ("pdf", "png"):
                fig.savefig(out_dir / f"{name}_score.{ext}", dpi=120)
            plt.close(fig)
    rep = pd.DataFrame(report, columns=REPORT_COLUMNS)
    paths.write_csv(out_dir / "embed_report.csv", rep)
    rep.attrs.update({"out_dir": str(out_dir), **{k: str(run[k]) for k in ("run_dir", "eval_key", "target")},
                      "trained_on": ",".join(run["domain"]), "axis": run["axis_source"], "warning": warning})
    return rep
