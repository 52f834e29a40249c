"""The data stages of docs/design.md §4 (paper §3.4-3.5), chained like make.

    benchmark ─► windows ─► clips
        └──────► motion ─► contacts ─► labels

Each stage writes under ``artifacts/<stage>/<key>/``, where ``key`` (:func:`pharl_lib.keys.stage_key`)
hashes the config sections it reads and the keys of its inputs. A stage computes its key first and
returns its cached output before it touches its inputs, so a fully cached call reads one file per stage.
Per-trajectory work is resumable (finished files are skipped); a stage that ran to the end writes
``stage.complete``, and bad items are recorded in its ``report.csv``. A stage may be handed the inputs
its caller already has (``index``, ``win``); one it is not handed it builds by calling the stage that
makes it (:func:`given`). :func:`world` is a benchmark with its labelled windows, as runs read it.
"""
from __future__ import annotations

import copy
import dataclasses
import json
import traceback
from pathlib import Path

import numpy as np
import pandas as pd
from tqdm.auto import tqdm

from .. import paths
from ..config import Config, hashed_fields
from ..data.benchmark import build_benchmark, video_path
from ..data.clips import CLIPS_FILE, build_clip_cache, load_clips
from ..data.windows import make_windows
from ..executors import run_jobs
from ..guards import check_main_guard, require
from ..keys import index_key, stage_key
from ..motion import MotionError, load_motion, noisy_motion_from_gt, save_motion
from ..physics.fidelity import gt_contacts
from ..physics.labels import window_labels
from ..physics.labeller import label_trajectory_contacts
from ..pose import stage as pose_stage
from ..provenance import provenance
from ..simfall.generate import load_simfall_index, simfall_root

REPORT_COLUMNS = ["traj_id", "stage", "reason", "action"]
COMPLETE = "stage.complete"     # JSON, written last by a stage that ran over every trajectory


def _write_report(out_dir: Path, rows: list[dict]) -> None:
    paths.write_csv(out_dir / "report.csv", pd.DataFrame(rows, columns=REPORT_COLUMNS))


def _is_complete(out_dir: Path) -> bool:
    return (out_dir / COMPLETE).exists()


def _mark_complete(out_dir: Path, n: int, n_reported: int) -> None:
    paths.write_json(out_dir / COMPLETE, {"trajectories": int(n), "reported": int(n_reported)})


def given(value, stage, cfg: Config, *inputs, **options):
    """``value`` when the caller handed it over, else what ``stage(cfg, *inputs, **options)`` builds: how a
    stage takes an input it may be given (``index = given(index, benchmark, cfg)``)."""
    return stage(cfg, *inputs, **options) if value is None else value


# ---------------------------------------------------------------- benchmark and windows (paper §4.1)

def benchmark(cfg: Config, progress: bool = True) -> pd.DataFrame:
    """The unified trajectory index with splits (docs/design.md §5); generates SimFall when it is selected."""
    sim = load_simfall_index(cfg, progress=progress) if "simfall" in cfg.data.datasets else None
    index = build_benchmark(cfg, simfall_index=sim)
    require("benchmark", len(index), f"no trajectory in any of {cfg.data.datasets}",
            Path(index.attrs.get("benchmark_dir", paths.artifacts_root() / "benchmark")) / "report_<dataset>.csv")
    return index


def video_key(cfg: Config) -> dict:
    """What the video files depend on beyond the index: SimFall's generator settings (its render width
    changes every frame but no index column) and the real datasets' roots."""
    d = cfg.to_dict()
    sim = (hashed_fields(d["simfall"])
           if "simfall" in cfg.data.datasets else None)
    return {"simfall": sim, "roots": {k: v for k, v in sorted(cfg.data.roots.items()) if k in cfg.data.datasets}}


def _pose_crops(cfg: Config, index: pd.DataFrame) -> list[str]:
    """The datasets whose person crops come from the pose stage (``clips.person_source = "pose"``)."""
    if cfg.clips.crop == "full" or cfg.clips.person_source != "pose":
        return []
    return _pose_datasets(cfg, index)


def clips_key(cfg: Config, index: pd.DataFrame) -> str:
    parts = [index_key(index), video_key(cfg), cfg.section_hash("windows", "clips")]
    if _pose_crops(cfg, index):     # crops placed by BlazePose's landmarks depend on its settings
        parts.append(("pose", pose_stage.settings_key()))
    return stage_key(*parts)


def windows(cfg: Config, index: pd.DataFrame | None = None) -> pd.DataFrame:
    """Fixed-length overlapping windows of every trajectory (docs/design.md §8 base columns)."""
    index = given(index, benchmark, cfg)
    bdir = index.attrs.get("benchmark_dir")
    require("windows", len(index), "the trajectory index has no trajectories",
            Path(bdir) / "index.csv" if bdir else None)
    return make_windows(index, cfg.windows)


def video_path_fn(cfg: Config):
    return lambda row: video_path(row, cfg)


# ---------------------------------------------------------------- motion, contacts, labels (paper §3.4)

def motion_source(cfg: Config, dataset: str) -> str:
    """Where a dataset's motion comes from: ``gt_noise`` (SimFall), ``external`` (``data.motion_roots``,
    from ``PHARL_MOTION_<DATASET>``) or ``pose`` (BlazePose on the video)."""
    if dataset == "simfall":
        return "gt_noise"
    return "external" if cfg.data.motion_roots.get(dataset) else "pose"


def _pose_datasets(cfg: Config, index: pd.DataFrame) -> list[str]:
    return sorted(d for d in set(index.dataset) if motion_source(cfg, d) == "pose")


def motion_dir(cfg: Config, index: pd.DataFrame) -> Path:
    parts = [index_key(index), cfg.section_hash("motion")]
    real = sorted(set(index.dataset) - {"simfall"})
    if real:      # SimFall-only keys carry no real-data source
        parts.append({d: cfg.data.motion_roots.get(d) for d in real})
    if _pose_datasets(cfg, index):
        parts.append(("pose", pose_stage.settings_key()))
    return paths.stage_dir("motion", stage_key(*parts))


def motion(cfg: Config, index: pd.DataFrame | None = None) -> Path:
    """Per trajectory ``motion/<id>.npz`` (docs/design.md §6).

    SimFall: ground-truth joints through the estimator-noise model, so the labeller never sees the true
    motion. Real datasets: external motion files in the docs/design.md §6 format from
    ``data.motion_roots[<dataset>]/<traj_id>.npz`` (``PHARL_MOTION_<DATASET>``); otherwise BlazePose through
    the ``pose`` stage, grounded by :mod:`pharl_lib.pose.grounding`. A trajectory without motion (no
    file, unreadable video, no person found) is reported; its windows get no contacts and are flagged
    ``no_contacts`` (and ``no_pose`` by :func:`labels`).
    """
    index = given(index, benchmark, cfg)
    out = motion_dir(cfg, index)
    if _is_complete(out):
        return out
    report = []
    pose_ds = _pose_datasets(cfg, index)
    pdir = pose_stage.pose(cfg, index, datasets=pose_ds) if pose_ds else None
    for row in index.itertuples(index=False):
        dst = out / f"{row.traj_id}.npz"
        if dst.exists():
            continue
        source = motion_source(cfg, row.dataset)
        try:
            if source == "gt_noise":
                gt = np.load(simfall_root(cfg) / "joints" / f"{row.traj_id}.npz")
                meta = json.loads(row.meta) if isinstance(row.meta, str) else {}
                cam = np.asarray(meta.get("camera", {}).get("pos", [3.0, 0.0, 1.5]), dtype=float)
                m = noisy_motion_from_gt(gt["joints"], float(gt["fps"]), cam, cfg.motion, row.traj_id)
            elif source == "pose":
                src = pdir / f"{row.traj_id}.npz"
                if not src.exists():
                    report.append({"traj_id": row.traj_id, "stage": "motion",
                                   "reason": "no pose file (see the pose stage's report.csv)", "action": "skipped"})
                    continue
                m, _ = pose_stage.motion_from_pose(src, row.traj_id)
            else:
                src = Path(cfg.data.motion_roots[row.dataset]) / f"{row.traj_id}.npz"
                if not src.exists():
                    report.append({"traj_id": row.traj_id, "stage": "motion",
                                   "reason": f"no external motion file {src.name} in "
                                             f"PHARL_MOTION_{row.dataset.upper()}={src.parent}", "action": "skipped"})
                    continue
                m = load_motion(src)
            save_motion(dst, m.joints, m.conf, m.fps, m.source)
        except (OSError, KeyError, ValueError, MotionError) as exc:   # PoseError is a ValueError
            report.append({"traj_id": row.traj_id, "stage": "motion", "reason": f"{type(exc).__name__}: {exc}",
                           "action": "skipped"})
    _write_report(out, report)
    _mark_complete(out, len(index), len(report))
    return out


def window_bounds(cfg: Config) -> dict:
    """The window settings that place window boundaries (not ``fps``, which only samples clip frames)."""
    return {k: v for k, v in dataclasses.asdict(cfg.windows).items() if k != "fps"}


def contacts_dir(cfg: Config, index: pd.DataFrame) -> Path:
    return paths.stage_dir("contacts", stage_key(motion_dir(cfg, index).name, cfg.section_hash("physics"),
                                                 window_bounds(cfg)))


def contacts_job(args):
    """One trajectory of the contacts stage (a picklable job for :func:`pharl_lib.executors.run_jobs`):
    ``(traj_id, error or None)``; one bad trajectory never stops the batch."""
    tid, motion_path, bounds, cfg, dst = args
    try:
        res = label_trajectory_contacts(load_motion(motion_path), bounds, cfg, traj_id=tid)
        paths.write_json(dst, res)
        return tid, None
    except Exception as exc:  # one bad trajectory never stops the batch
        return tid, f"{type(exc).__name__}: {exc} | {traceback.format_exc(limit=2).splitlines()[-1]}"


def contacts(cfg: Config, index: pd.DataFrame | None = None, win: pd.DataFrame | None = None,
             progress: bool = True) -> Path:
    """Per trajectory ``contacts/<id>.json``: tracking simulation + window-boundary continuations."""
    index = given(index, benchmark, cfg)
    out = contacts_dir(cfg, index)
    if _is_complete(out):
        return out
    win = given(win, windows, cfg, index)
    mdir = motion(cfg, index)
    workers = max(1, int(cfg.physics.workers))
    executor = getattr(cfg.physics, "executor", "local")
    # parallel over trajectories: each process simulates single-threaded (no oversubscription)
    job_cfg = copy.deepcopy(cfg)
    if workers > 1 or executor != "local":
        job_cfg.physics.workers = 1
    jobs = []
    for tid, w in win.groupby("traj_id", sort=False):
        src, dst = mdir / f"{tid}.npz", out / f"{tid}.json"
        if dst.exists() or not src.exists():
            continue
        bounds = [(int(a), int(b)) for a, b in zip(w.t0, w.t1)]
        jobs.append((tid, src, bounds, job_cfg, dst))
    report = []
    bar = tqdm(total=len(jobs), desc="contacts", disable=not progress or not jobs)
    if executor == "local" and workers > 1 and len(jobs) > 1:   # spawned processes re-import the script
        check_main_guard("the contacts stage", "physics.workers")
    # local processes or a Dask cluster (pharl_lib.executors); a lost worker's job is redone
    for i, res, exc in run_jobs(contacts_job, jobs, executor, workers):
        tid, err = res if exc is None else (jobs[i][0], f"worker: {type(exc).__name__}: {exc}")
        bar.update()
        if err:
            report.append({"traj_id": tid, "stage": "contacts", "reason": err, "action": "flagged"})
    bar.close()
    _write_report(out, report)
    require("contacts", len(jobs) - len(report) if jobs else 1,
            f"all {len(jobs)} trajectories failed to simulate", out / "report.csv")
    _mark_complete(out, win.traj_id.nunique(), len(report))
    return out


def read_contacts(folder: Path, traj_ids) -> dict:
    out = {}
    for tid in traj_ids:
        p = folder / f"{tid}.json"
        if p.exists():
            out[tid] = paths.read_json(p)
    return out


def gt_labels(cfg: Config, index: pd.DataFrame, win: pd.DataFrame) -> pd.DataFrame:
    """``gt_<mode>`` labels of the SimFall windows from the generating simulation's contacts.

    The ground-truth continuation of a window is what really happened within the horizon after its end.
    """
    sim = index.dataset == "simfall"
    raw = read_contacts(simfall_root(cfg) / "contacts", index.traj_id[sim])
    fall = dict(zip(index.traj_id, index.fall.astype(bool)))
    fps = dict(zip(index.traj_id, index.fps.astype(float)))
    gt = gt_contacts({t: c["records"] for t, c in raw.items()}, win, fps, cfg.physics.horizon_s)
    out = window_labels(win[win.traj_id.isin(gt)], gt, fall, threshold=0.0, prefix="gt_")
    return out[[c for c in out.columns if c.startswith("gt_")]]


def simfall_ground_truth(cfg: Config, index: pd.DataFrame, traj_ids=None) -> dict:
    """SimFall ground truth per trajectory for the fidelity tools: ``{traj_id: {"joints", "fps",
    "camera_pos", "records", "fall"}}`` (docs/design.md §6-7 files written by the generator)."""
    root = simfall_root(cfg)
    rows = index[index.dataset == "simfall"]
    if traj_ids is not None:
        rows = rows[rows.traj_id.isin(list(traj_ids))]
    out = {}
    for row in rows.itertuples(index=False):
        j = np.load(root / "joints" / f"{row.traj_id}.npz")
        meta = json.loads(row.meta) if isinstance(row.meta, str) else {}
        out[row.traj_id] = {"joints": j["joints"], "fps": float(j["fps"]),
                            "camera_pos": np.asarray(meta.get("camera", {}).get("pos", [3.0, 0.0, 1.5])),
                            "records": paths.read_json(root / "contacts" / f"{row.traj_id}.json")["records"],
                            "fall": bool(row.fall)}
    return out


def labels_key(contacts_folder: Path) -> str:
    return stage_key(Path(contacts_folder).name)


def labels(cfg: Config, index: pd.DataFrame | None = None, progress: bool = True) -> pd.DataFrame:
    """``windows.csv`` with every label mode (docs/design.md §8), and ``gt_<mode>`` for SimFall windows."""
    index = given(index, benchmark, cfg, progress)
    out_dir = paths.stage_dir("labels", labels_key(contacts_dir(cfg, index)))
    dst = out_dir / "windows.csv"
    if dst.exists():
        return read_windows(dst)
    win = windows(cfg, index)
    cdir = contacts(cfg, index, win, progress)
    fall = dict(zip(index.traj_id, index.fall.astype(bool)))
    lab = window_labels(win, read_contacts(cdir, win.traj_id.unique()), fall,
                        threshold=cfg.physics.impulse_threshold, head_clearance=cfg.physics.head_clearance_m or None)
    if (index.dataset == "simfall").any():
        lab = lab.join(gt_labels(cfg, index, win))
    pose_ds = _pose_datasets(cfg, index)
    if pose_ds:   # real windows with too few frames with a pose: flagged no_pose, never silent
        real = lab.dataset.isin(pose_ds).to_numpy()
        lab = pose_stage.flag_no_pose(lab, pose_stage.window_pose_share(lab, pose_stage.pose_dir(cfg, index)), real)
    paths.write_csv(dst, lab)
    paths.write_json(out_dir / "labels.json", provenance(cfg, ("physics", "motion", "windows")))
    return lab


def world(cfg: Config, progress: bool = True) -> tuple[pd.DataFrame, pd.DataFrame]:
    """A world of ``cfg``: its benchmark's trajectory index and labelled windows, ``(index, labels)``."""
    index = benchmark(cfg, progress)
    return index, labels(cfg, index, progress)


def read_windows(path: Path | str) -> pd.DataFrame:
    df = pd.read_csv(path, dtype={"traj_id": str, "split": str, "label_flag": str, "gt_label_flag": str})
    df["fall"] = df["fall"].astype(str).str.lower().isin(["true", "1", "1.0"])
    for c in ("label_flag", "gt_label_flag"):
        if c in df:
            df[c] = df[c].fillna("")
    return df


# ---------------------------------------------------------------- clips (paper §3.5 step 1)

def clips(cfg: Config, index: pd.DataFrame | None = None, win: pd.DataFrame | None = None):
    """The memory-mapped clip cache (N, F, H, W, 3) uint8, row i = window i."""
    index = given(index, benchmark, cfg)
    out_dir = paths.stage_dir("clips", clips_key(cfg, index))
    if (out_dir / CLIPS_FILE).exists() and (out_dir / "clips.json").exists():
        return load_clips(out_dir)
    win = given(win, windows, cfg, index)
    tracks = None
    pose_ds = _pose_crops(cfg, index)
    if pose_ds:                     # real videos: crops from BlazePose's 2D landmarks (the pose stage)
        pdir = pose_stage.pose(cfg, index, datasets=pose_ds)
        tracks = lambda tid: pose_stage.track_or_none(pdir, tid)   # noqa: E731
    return load_clips(build_clip_cache(win, index, cfg, out_dir, video_path_fn(cfg), pose_tracks=tracks))
