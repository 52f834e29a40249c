"""The stages of DESIGN §4, chained like make: each builds what it needs that is missing.

    benchmark ─► windows ─► clips ───────────────────────────► train (+ embed, evaluate)
        └──────► motion ─► contacts ─► labels ─────────────────┘

Each stage writes under ``artifacts/<stage>/<key>/``, where ``key`` hashes the config sections it
reads and the keys of its inputs, so a change re-runs exactly what it invalidates. Per-trajectory work
is resumable (finished files are skipped) and bad items are recorded in the stage's ``report.csv``.
"""
from __future__ import annotations

import copy
import dataclasses
import hashlib
import json
import os
import time
import traceback
from pathlib import Path

import numpy as np
import pandas as pd

from . import paths
from .config import Config
from .provenance import provenance

REPORT_COLUMNS = ["traj_id", "stage", "reason", "action"]


def _key(*parts) -> str:
    return hashlib.sha256(json.dumps(parts, sort_keys=True, default=str).encode()).hexdigest()[:12]


def _write_report(out_dir: Path, rows: list[dict]) -> None:
    paths.write_csv(out_dir / "report.csv", pd.DataFrame(rows, columns=REPORT_COLUMNS))


# ---------------------------------------------------------------- benchmark and windows (paper §4.1)

def benchmark(cfg: Config, progress: bool = True) -> pd.DataFrame:
    """The unified trajectory index with splits (DESIGN §5); generates SimFall when it is selected."""
    from .data.benchmark import build_benchmark

    sim = None
    if "simfall" in cfg.data.datasets:
        from .data.simfall.generate import load_simfall_index

        sim = load_simfall_index(cfg, progress=progress)
    return build_benchmark(cfg, simfall_index=sim)


def benchmark_key(cfg: Config, index: pd.DataFrame) -> str:
    return _key("benchmark", pd.util.hash_pandas_object(index[["traj_id", "split", "n_frames"]],
                                                        index=False).sum().item())


def windows(cfg: Config, index: pd.DataFrame | None = None) -> pd.DataFrame:
    """Fixed-length overlapping windows of every trajectory (DESIGN §8 base columns)."""
    from .data.windows import make_windows

    index = benchmark(cfg) if index is None else index
    return make_windows(index, cfg.windows)


def video_path_fn(cfg: Config):
    from .data.benchmark import video_path

    return lambda row: video_path(row, cfg)


# ---------------------------------------------------------------- motion, contacts, labels (paper §3.4)

def motion_dir(cfg: Config, index: pd.DataFrame) -> Path:
    return paths.stage_dir("motion", _key(benchmark_key(cfg, index), cfg.section_hash("motion")))


def motion(cfg: Config, index: pd.DataFrame | None = None) -> Path:
    """Per trajectory ``motion/<id>.npz`` (DESIGN §6).

    SimFall: ground-truth joints through the estimator-noise model, so the labeller never sees the true
    motion. Real datasets: external motion files in the DESIGN §6 format, looked up as
    ``$PHARL_MOTION_<DATASET>/<traj_id>.npz``; a trajectory without one is reported (its windows
    are labelled Supported and flagged ``no_contacts``).
    """
    from .data.simfall.generate import simfall_root
    from .motion import MotionError, load_motion, noisy_motion_from_gt, save_motion

    index = benchmark(cfg) if index is None else index
    out = motion_dir(cfg, index)
    report = []
    for row in index.itertuples(index=False):
        dst = out / f"{row.traj_id}.npz"
        if dst.exists():
            continue
        try:
            if row.dataset == "simfall":
                gt = np.load(simfall_root(cfg) / "joints" / f"{row.traj_id}.npz")
                meta = json.loads(row.meta) if isinstance(row.meta, str) else {}
                cam = np.asarray(meta.get("camera", {}).get("pos", [3.0, 0.0, 1.5]), dtype=float)
                m = noisy_motion_from_gt(gt["joints"], float(gt["fps"]), cam, cfg.motion, row.traj_id)
            else:
                ext = os.environ.get(f"PHARL_MOTION_{row.dataset.upper()}")
                src = Path(ext) / f"{row.traj_id}.npz" if ext else None
                if src is None or not src.exists():
                    report.append({"traj_id": row.traj_id, "stage": "motion",
                                   "reason": f"no external motion file for {row.dataset} "
                                             f"(set PHARL_MOTION_{row.dataset.upper()})", "action": "skipped"})
                    continue
                m = load_motion(src)
            save_motion(dst, m.joints, m.conf, m.fps, m.source)
        except (OSError, KeyError, ValueError, MotionError) as exc:
            report.append({"traj_id": row.traj_id, "stage": "motion", "reason": f"{type(exc).__name__}: {exc}",
                           "action": "skipped"})
    _write_report(out, report)
    return out


def contacts_dir(cfg: Config, index: pd.DataFrame) -> Path:
    return paths.stage_dir("contacts", _key(motion_dir(cfg, index).name, cfg.section_hash("physics", "windows")))


def _contacts_job(args):
    tid, motion_path, bounds, cfg, dst = args
    from .motion import load_motion
    from .physics.simulate import label_trajectory_contacts

    try:
        res = label_trajectory_contacts(load_motion(motion_path), bounds, cfg, traj_id=tid)
        paths.write_json(dst, res)
        return tid, None
    except Exception as exc:  # one bad trajectory never stops the batch
        return tid, f"{type(exc).__name__}: {exc} | {traceback.format_exc(limit=2).splitlines()[-1]}"


def contacts(cfg: Config, index: pd.DataFrame | None = None, win: pd.DataFrame | None = None,
             progress: bool = True) -> Path:
    """Per trajectory ``contacts/<id>.json``: tracking simulation + window-boundary continuations."""
    from tqdm.auto import tqdm

    from .executors import run_jobs

    index = benchmark(cfg) if index is None else index
    win = windows(cfg, index) if win is None else win
    mdir = motion(cfg, index)
    out = contacts_dir(cfg, index)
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
    # local processes or a Dask cluster (pharl_lib.executors); a lost worker's job is redone
    for i, res, exc in run_jobs(_contacts_job, jobs, executor, workers):
        tid, err = res if exc is None else (jobs[i][0], f"worker: {type(exc).__name__}: {exc}")
        bar.update()
        if err:
            report.append({"traj_id": tid, "stage": "contacts", "reason": err, "action": "flagged"})
    bar.close()
    if jobs or not (out / "report.csv").exists():   # nothing re-run: keep the report of the run that did
        _write_report(out, report)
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
    from .data.simfall.generate import simfall_root
    from .physics.fidelity import gt_contacts
    from .physics.labels import window_labels

    sim = index.dataset == "simfall"
    raw = read_contacts(simfall_root(cfg) / "contacts", index.traj_id[sim])
    fall = dict(zip(index.traj_id, index.fall.astype(bool)))
    fps = dict(zip(index.traj_id, index.fps.astype(float)))
    gt = gt_contacts({t: c["records"] for t, c in raw.items()}, win, fps, cfg.physics.horizon_s)
    out = window_labels(win[win.traj_id.isin(gt)], gt, fall, threshold=0.0, prefix="gt_")
    return out[[c for c in out.columns if c.startswith("gt_")]]


def simfall_ground_truth(cfg: Config, index: pd.DataFrame, traj_ids=None) -> dict:
    """SimFall ground truth per trajectory for the fidelity tools: ``{traj_id: {"joints", "fps",
    "camera_pos", "records", "fall"}}`` (DESIGN §6-7 files written by the generator)."""
    from .data.simfall.generate import simfall_root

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


def labels(cfg: Config, index: pd.DataFrame | None = None, progress: bool = True) -> pd.DataFrame:
    """``windows.csv`` with every label mode (DESIGN §8), and ``gt_<mode>`` for SimFall windows."""
    from .physics.labels import window_labels

    index = benchmark(cfg, progress) if index is None else index
    win = windows(cfg, index)
    cdir = contacts(cfg, index, win, progress)
    out_dir = paths.stage_dir("labels", _key(cdir.name))
    dst = out_dir / "windows.csv"
    if dst.exists():
        return read_windows(dst)
    fall = dict(zip(index.traj_id, index.fall.astype(bool)))
    lab = window_labels(win, read_contacts(cdir, win.traj_id.unique()), fall,
                        threshold=cfg.physics.impulse_threshold)
    if (index.dataset == "simfall").any():
        lab = lab.join(gt_labels(cfg, index, win))
    paths.write_csv(dst, lab)
    paths.write_json(out_dir / "labels.json", provenance(cfg, ("physics", "motion", "windows")))
    return lab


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
    from .data.clips import build_clip_cache, load_clips

    index = benchmark(cfg) if index is None else index
    win = windows(cfg, index) if win is None else win
    out_dir = paths.stage_dir("clips", _key(benchmark_key(cfg, index), cfg.section_hash("windows", "clips")))
    path = build_clip_cache(win, index, cfg, out_dir, video_path_fn(cfg))
    return load_clips(path)


# ---------------------------------------------------------------- train, embed, evaluate (§3.3, §4.2)

def run_dir(cfg: Config, method: str, seed: int, label_mode: str | None = None) -> Path:
    mode = label_mode or cfg.train.label_mode
    key = _key(cfg.section_hash("simfall", "data", "motion", "physics", "windows", "clips", "train"), mode)
    return paths.artifacts_root() / "runs" / key / method / str(seed)


def train(cfg: Config, method: str = "pharl", seed: int = 0, progress: bool = True) -> dict:
    """Train one method and seed, embed every window, evaluate best and final checkpoints.

    Writes ``metrics.json`` into the run folder and returns it.
    """
    from .evaluation.metrics import evaluate, same_trajectory_nn_rate
    from .learning.distributed import is_main_process
    from .learning.train import embed, load_encoder, train_run

    index = benchmark(cfg, progress)
    lab = labels(cfg, index, progress)
    clip_arr = clips(cfg, index, lab)
    rdir = run_dir(cfg, method, seed)
    dst = rdir / "metrics.json"
    if dst.exists():
        return paths.read_json(dst)
    t0 = time.time()
    result = train_run(cfg, clip_arr, lab, method, seed, rdir, progress=progress)
    if not is_main_process():   # torchrun: rank 0 embeds and evaluates
        return {"method": method, "seed": seed, "train": result}
    metrics = {"method": method, "seed": seed, "label_mode": cfg.train.label_mode, "train": result,
               "provenance": provenance(cfg)}
    for ckpt in ("best", "final"):
        model = load_encoder(rdir / f"{ckpt}.pt", cfg.train.device)
        emb = embed(model, clip_arr)
        np.save(rdir / f"embeddings_{ckpt}.npy", emb)
        metrics[ckpt] = {
            split: evaluate(emb, lab, cfg.train.label_mode, cfg.evaluation, seed, test_split=split, strict=False)
            for split in ("test", "val")}
        # how well the probes fit where they were trained, and whether windows cluster by trajectory
        fit = dataclasses.replace(cfg.evaluation, bootstrap=0)
        metrics[ckpt]["train"] = evaluate(emb, lab, cfg.train.label_mode, fit, seed, test_split="train",
                                          strict=False, knn=False)
        metrics[ckpt]["same_trajectory_nn"] = same_trajectory_nn_rate(emb, lab.traj_id.to_numpy())
    metrics["seconds"] = time.time() - t0
    paths.write_json(dst, metrics)
    return metrics
