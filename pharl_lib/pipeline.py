"""The stages of docs/design.md §4, chained like make: each builds what it needs that is missing.

    benchmark ─► windows ─► clips ───────────────────────────► train (+ embed, evaluate)
        └──────► motion ─► contacts ─► labels ─────────────────┘

Each stage writes under ``artifacts/<stage>/<key>/``, where ``key`` hashes the config sections it
reads and the keys of its inputs, so a change re-runs exactly what it invalidates. Per-trajectory work
is resumable (finished files are skipped) and bad items are recorded in the stage's ``report.csv``.
"""
from __future__ import annotations

import copy
import dataclasses
import json
import os
import time
import traceback
from pathlib import Path

import numpy as np
import pandas as pd

from . import paths
from .config import Config
from .keys import index_key, stage_key
from .guards import check_main_guard, require
from .provenance import provenance

REPORT_COLUMNS = ["traj_id", "stage", "reason", "action"]


_key = stage_key   # the one stage-key helper (keys.py)


def _write_report(out_dir: Path, rows: list[dict]) -> None:
    paths.write_csv(out_dir / "report.csv", pd.DataFrame(rows, columns=REPORT_COLUMNS))


# ---------------------------------------------------------------- benchmark and windows (paper §4.1)

def benchmark(cfg: Config, progress: bool = True) -> pd.DataFrame:
    """The unified trajectory index with splits (docs/design.md §5); generates SimFall when it is selected."""
    from .data.benchmark import build_benchmark

    sim = None
    if "simfall" in cfg.data.datasets:
        from .simfall.generate import load_simfall_index

        sim = load_simfall_index(cfg, progress=progress)
    index = build_benchmark(cfg, simfall_index=sim)
    require("benchmark", len(index), f"no trajectory in any of {cfg.data.datasets}",
            Path(index.attrs.get("benchmark_dir", paths.artifacts_root() / "benchmark")) / "report_<dataset>.csv")
    return index


def benchmark_key(cfg: Config, index: pd.DataFrame) -> str:
    return index_key(index)


def video_key(cfg: Config) -> dict:
    """What the video files depend on beyond the index: SimFall's generator settings (its render width
    changes every frame but no index column) and the real datasets' roots."""
    from .config import _NOT_HASHED

    d = cfg.to_dict()
    sim = ({k: v for k, v in d["simfall"].items() if k not in _NOT_HASHED}
           if "simfall" in cfg.data.datasets else None)
    return {"simfall": sim, "roots": {k: v for k, v in sorted(cfg.data.roots.items()) if k in cfg.data.datasets}}


def clips_key(cfg: Config, index: pd.DataFrame) -> str:
    return _key(benchmark_key(cfg, index), video_key(cfg), cfg.section_hash("windows", "clips"))


def windows(cfg: Config, index: pd.DataFrame | None = None) -> pd.DataFrame:
    """Fixed-length overlapping windows of every trajectory (docs/design.md §8 base columns)."""
    from .data.windows import make_windows

    index = benchmark(cfg) if index is None else index
    bdir = index.attrs.get("benchmark_dir")
    require("windows", len(index), "the trajectory index has no trajectories",
            Path(bdir) / "index.csv" if bdir else None)
    return make_windows(index, cfg.windows)


def video_path_fn(cfg: Config):
    from .data.benchmark import video_path

    return lambda row: video_path(row, cfg)


# ---------------------------------------------------------------- motion, contacts, labels (paper §3.4)

def _uses_pose(index: pd.DataFrame) -> bool:
    """True when some real trajectory's motion comes from the ``pose`` stage (no ``PHARL_MOTION_<DATASET>``)."""
    real = set(index.dataset[index.dataset != "simfall"])
    return any(not os.environ.get(f"PHARL_MOTION_{ds.upper()}") for ds in real)


def motion_dir(cfg: Config, index: pd.DataFrame) -> Path:
    parts = [benchmark_key(cfg, index), cfg.section_hash("motion")]
    if _uses_pose(index):   # SimFall-only keys stay as they were
        from .pose.stage import settings_key

        parts.append(("pose", settings_key()))
    return paths.stage_dir("motion", _key(*parts))


def motion(cfg: Config, index: pd.DataFrame | None = None) -> Path:
    """Per trajectory ``motion/<id>.npz`` (docs/design.md §6).

    SimFall: ground-truth joints through the estimator-noise model, so the labeller never sees the true
    motion. Real datasets: external motion files in the docs/design.md §6 format, looked up as
    ``$PHARL_MOTION_<DATASET>/<traj_id>.npz`` when that variable is set; otherwise BlazePose through
    the ``pose`` stage, grounded by :mod:`pharl_lib.pose.grounding`. A trajectory without motion (no
    file, unreadable video, no person found) is reported; its windows get no contacts and are flagged
    ``no_contacts`` (and ``no_pose`` by :func:`labels`).
    """
    from .simfall.generate import simfall_root
    from .motion import MotionError, load_motion, noisy_motion_from_gt, save_motion

    index = benchmark(cfg) if index is None else index
    out = motion_dir(cfg, index)
    report = []
    pdir = None
    if _uses_pose(index):
        from .pose.stage import motion_from_pose, pose

        pdir = pose(cfg, index, datasets=[d for d in set(index.dataset) if d != "simfall"
                                          and not os.environ.get(f"PHARL_MOTION_{d.upper()}")])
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
            elif not os.environ.get(f"PHARL_MOTION_{row.dataset.upper()}"):
                src = pdir / f"{row.traj_id}.npz"
                if not src.exists():
                    report.append({"traj_id": row.traj_id, "stage": "motion",
                                   "reason": "no pose file (see the pose stage's report.csv)", "action": "skipped"})
                    continue
                m, _ = motion_from_pose(src, row.traj_id)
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
        except (OSError, KeyError, ValueError, MotionError) as exc:   # PoseError is a ValueError
            report.append({"traj_id": row.traj_id, "stage": "motion", "reason": f"{type(exc).__name__}: {exc}",
                           "action": "skipped"})
    _write_report(out, report)
    return out


def window_bounds(cfg: Config) -> dict:
    """The window settings that place window boundaries (not ``fps``, which only samples clip frames)."""
    return {k: v for k, v in dataclasses.asdict(cfg.windows).items() if k != "fps"}


def contacts_dir(cfg: Config, index: pd.DataFrame) -> Path:
    return paths.stage_dir("contacts", _key(motion_dir(cfg, index).name, cfg.section_hash("physics"),
                                            window_bounds(cfg)))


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
    if executor == "local" and workers > 1 and len(jobs) > 1:   # spawned processes re-import the script
        check_main_guard("the contacts stage", "physics.workers")
    # local processes or a Dask cluster (pharl_lib.executors); a lost worker's job is redone
    for i, res, exc in run_jobs(_contacts_job, jobs, executor, workers):
        tid, err = res if exc is None else (jobs[i][0], f"worker: {type(exc).__name__}: {exc}")
        bar.update()
        if err:
            report.append({"traj_id": tid, "stage": "contacts", "reason": err, "action": "flagged"})
    bar.close()
    if jobs or not (out / "report.csv").exists():   # nothing re-run: keep the report of the run that did
        _write_report(out, report)
    require("contacts", len(jobs) - len(report) if jobs else 1,
            f"all {len(jobs)} trajectories failed to simulate", out / "report.csv")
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
    from .simfall.generate import simfall_root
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
    "camera_pos", "records", "fall"}}`` (docs/design.md §6-7 files written by the generator)."""
    from .simfall.generate import simfall_root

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
    return _key(Path(contacts_folder).name)


def labels(cfg: Config, index: pd.DataFrame | None = None, progress: bool = True) -> pd.DataFrame:
    """``windows.csv`` with every label mode (docs/design.md §8), and ``gt_<mode>`` for SimFall windows."""
    from .physics.labels import window_labels

    index = benchmark(cfg, progress) if index is None else index
    win = windows(cfg, index)
    cdir = contacts(cfg, index, win, progress)
    out_dir = paths.stage_dir("labels", labels_key(cdir))
    dst = out_dir / "windows.csv"
    if dst.exists():
        return read_windows(dst)
    fall = dict(zip(index.traj_id, index.fall.astype(bool)))
    lab = window_labels(win, read_contacts(cdir, win.traj_id.unique()), fall,
                        threshold=cfg.physics.impulse_threshold)
    if (index.dataset == "simfall").any():
        lab = lab.join(gt_labels(cfg, index, win))
    if _uses_pose(index):   # real windows with too few frames with a pose: flagged no_pose, never silent
        from .pose.stage import flag_no_pose, pose_dir, window_pose_share

        real = lab.dataset.map(lambda d: d != "simfall" and not os.environ.get(f"PHARL_MOTION_{d.upper()}"))
        lab = flag_no_pose(lab, window_pose_share(lab, pose_dir(cfg, index)), real.to_numpy())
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
    out_dir = paths.stage_dir("clips", clips_key(cfg, index))
    path = build_clip_cache(win, index, cfg, out_dir, video_path_fn(cfg))
    return load_clips(path)


# ---------------------------------------------------------------- the evaluation world (docs/design.md §10)

class WorldMismatch(ValueError):
    """A run and an evaluation world (or two label tables) were built with different settings."""


# settings a run and its evaluation world must share (the world differs only in its seed and counts)
WORLD_SHARED = ("motion", "physics", "windows", "clips")
_WORLD_SIMFALL_OWN = ("seed", "counts", "workers")


def world_config(cfg: Config) -> Config:
    """The evaluation world's config: ``cfg`` with SimFall's generator seed and counts from ``cfg.world``."""
    w = copy.deepcopy(cfg)
    w.simfall.seed = int(cfg.world.seed)
    w.simfall.counts = copy.deepcopy(cfg.world.counts)
    w.data.datasets = ["simfall"]
    return w


def world_settings(cfg: Config | dict) -> dict:
    """What an evaluation world's windows and labels depend on besides its own seed and counts."""
    from .config import _NOT_HASHED

    d = cfg if isinstance(cfg, dict) else cfg.to_dict()
    out = {k: {f: v for f, v in d[k].items() if f not in _NOT_HASHED} for k in WORLD_SHARED}
    out["simfall"] = {k: v for k, v in d["simfall"].items() if k not in _WORLD_SIMFALL_OWN + tuple(_NOT_HASHED)}
    return out


def check_world(run_cfg: Config | dict, world_cfg: Config | dict, what: str = "evaluation world") -> None:
    """Refuse to score a run on windows (an evaluation world, or labels) built with other labelling,
    window or clip settings than the run's; the message names both configurations and the fields."""
    a, b = world_settings(run_cfg), world_settings(world_cfg)
    diff = sorted(f"{sec}.{k}" for sec in a for k in set(a[sec]) | set(b[sec]) if a[sec].get(k) != b[sec].get(k))
    if diff:
        raise WorldMismatch(
            f"{what} (settings {_key(b)}) was built with other settings than the run "
            f"(settings {_key(a)}): {', '.join(diff[:8])}{' ...' if len(diff) > 8 else ''}")


def world(cfg: Config, progress: bool = True) -> tuple[Config, pd.DataFrame, np.ndarray]:
    """The evaluation world of ``cfg``: ``(world config, labelled windows with split 'world', clips)``.

    Built by the same stages (benchmark, motion, contacts, labels, clips) as the training world, so its
    labels come from the same pipeline; it carries SimFall's ``gt_<mode>`` ground truth too.
    """
    wcfg = world_config(cfg)
    check_world(cfg, wcfg)
    index = benchmark(wcfg, progress)
    lab = labels(wcfg, index, progress)
    arr = clips(wcfg, index, lab)
    return wcfg, lab.assign(split="world"), arr


def world_key(cfg: Config) -> str:
    """Identifies an evaluation world: its seed, counts and every shared setting."""
    return _key("world", cfg.to_dict()["world"], world_settings(cfg))


# ---------------------------------------------------------------- train, embed, evaluate (§3.3, §4.2)

EVAL_TARGETS = ("union", "gt_union")   # every run is scored against these, never its own training labels
EVAL_SPLITS = ("test", "val", "world")


def run_dir(cfg: Config, method: str, seed: int, label_mode: str | None = None) -> Path:
    """``artifacts/runs/<key>/<method>/<seed>``; the key hashes what training reads (not evaluation)."""
    from .learning.train import get_method, method_view

    spec = get_method(method)
    mode = label_mode or spec.label_column(cfg.train)
    cfg = method_view(cfg, spec)
    key = _key(cfg.section_hash("simfall", "data", "motion", "physics", "windows", "clips", "train"), mode)
    return paths.artifacts_root() / "runs" / key / method / str(seed)


def eval_settings_key(cfg: Config) -> str:
    """The evaluation settings, targets, splits and evaluation world a run's metrics depend on."""
    return _key("eval", cfg.section_hash("evaluation"), EVAL_TARGETS, EVAL_SPLITS, world_key(cfg))


def eval_key(cfg: Config, lab: pd.DataFrame) -> str:
    """What a run's metrics depend on besides its weights: :func:`eval_settings_key` and the labelled
    windows. A change re-evaluates; it never retrains."""
    sig = pd.util.hash_pandas_object(lab[["window_id", "split"] + [c for c in EVAL_TARGETS if c in lab]],
                                     index=False).sum().item()
    return _key(eval_settings_key(cfg), sig)


def stage_keys(cfg: Config, index: pd.DataFrame) -> dict:
    """Every stage's cache key for ``cfg`` on the trajectory ``index``, computed without building anything.

    The reproducibility contract: a stage's key changes exactly when a setting it reads changes
    (``tests/test_pipeline.py``); worker counts change none.
    """
    cdir = contacts_dir(cfg, index)
    return {"simfall": cfg.section_hash("simfall"), "benchmark": benchmark_key(cfg, index),
            "motion": motion_dir(cfg, index).name, "contacts": cdir.name, "labels": labels_key(cdir),
            "clips": clips_key(cfg, index), "train": run_dir(cfg, "pharl", 0).parent.parent.name,
            "evaluation": eval_settings_key(cfg)}


def evaluate_run(cfg: Config, rdir: Path, lab: pd.DataFrame, clip_arr, wlab: pd.DataFrame, wclips,
                 seed: int, out_dir: Path | None = None) -> dict:
    """Embed the training world and the evaluation world with the chosen checkpoints and score
    them against every target in :data:`EVAL_TARGETS` on the test, val and world splits.

    The severity axis and the probes are fitted on the training world's train split. The checkpoints
    are ``evaluation.checkpoints`` (default the best one). The best checkpoint gets bootstrap intervals
    on test and world; val and the final checkpoint are point values. Embeddings and per-window scores
    (``scores_<ckpt>.npz``, for paired comparisons) go to
    ``out_dir`` (default: the run folder).
    """
    from .evaluation.metrics import MetricError, evaluate, same_trajectory_nn_rate
    from .learning.train import embed, load_encoder

    out_dir = Path(rdir if out_dir is None else out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    if (rdir / "run.json").exists():
        check_world(paths.read_json(rdir / "run.json")["config"], cfg, "the windows and labels to score")
    targets = [t for t in EVAL_TARGETS if t in lab.columns and t in wlab.columns]
    both = pd.concat([lab, wlab], ignore_index=True)
    out = {"targets": targets, "world": world_key(cfg), "eval_key": eval_key(cfg, lab)}
    point = dataclasses.replace(cfg.evaluation, bootstrap=0)
    for ckpt in cfg.evaluation.checkpoints:
        model = load_encoder(rdir / f"{ckpt}.pt", cfg.train.device)
        emb = embed(model, clip_arr)                                          # (N, D)
        wemb = embed(model, wclips)                                           # (N_world, D)
        np.save(out_dir / f"embeddings_{ckpt}.npy", emb)
        np.save(out_dir / f"world_embeddings_{ckpt}.npy", wemb)
        z = np.concatenate([emb, wemb])
        res, scores = {}, {}
        probes: dict = {}             # fitted once per checkpoint: contact per target, fall once
        for target in targets:
            res[target] = {}
            for split in EVAL_SPLITS:
                ecfg = cfg.evaluation if ckpt == "best" and split != "val" else point
                try:
                    r = evaluate(z, both, target, ecfg, seed, test_split=split, strict=False, probes=probes,
                                 knn=split != "val")
                except MetricError as exc:
                    res[target][split] = {"error": str(exc)}
                    continue
                sc = r.pop("scores")
                for k, v in sc.items():
                    if v is not None:
                        scores[f"{target}/{split}/{k}"] = np.asarray(v)
                res[target][split] = r
            fit = evaluate(z, both, target, point, seed, test_split="train", strict=False, knn=False,
                           probes=probes)
            fit.pop("scores")
            res[target]["train"] = fit
        m = both.split.isin(["test", "val", "world"]).to_numpy()
        for sp in EVAL_SPLITS:
            rows = np.flatnonzero((both.split == sp).to_numpy())
            scores[f"{sp}/window_id"] = both.window_id.to_numpy()[rows].astype(str)
            scores[f"{sp}/row"] = rows                      # rows of [embeddings; world embeddings]
        paths.write_npz(out_dir / f"scores_{ckpt}.npz", **scores)
        res["same_trajectory_nn"] = {"training_world": same_trajectory_nn_rate(emb, lab.traj_id.to_numpy()),
                                     "world": same_trajectory_nn_rate(wemb, wlab.traj_id.to_numpy())}
        res["embedding_std"] = {"training_world": float(np.std(emb[m[:len(emb)]], axis=0).mean()),
                                "world": float(np.std(wemb, axis=0).mean())}
        out[ckpt] = res
    return out


def _adopt_root_evaluation(rdir: Path, edir: Path, key: str) -> bool:
    """Move an evaluation written in the run folder itself (before per-key folders) into ``edir``."""
    legacy = rdir / "metrics.json"
    if not legacy.exists() or paths.read_json(legacy).get("eval_key") != key:
        return False
    edir.mkdir(parents=True, exist_ok=True)
    for f in [*rdir.glob("*embeddings_*.npy"), *rdir.glob("scores_*.npz"), legacy]:
        os.replace(f, edir / f.name)
    return True


def is_evaluated(cfg: Config, method: str, seed: int) -> bool:
    """Whether the run exists and was scored under ``cfg``'s evaluation settings and world."""
    edir = eval_dir(cfg, method, seed)
    return (edir / "metrics.json").exists() or _adopt_root_evaluation(edir.parent.parent, edir, edir.name)


def train_seconds(metrics: dict) -> float:
    """A run's training seconds from its ``metrics.json``: the sum of its epochs' times, so a run resumed
    after a kill counts each epoch once."""
    return float(sum(h.get("time_s", 0.0) for h in metrics["train"].get("history", [])))


def eval_dir(cfg: Config, method: str, seed: int, lab: pd.DataFrame | None = None) -> Path:
    """The folder of a run's evaluation under ``cfg``'s evaluation settings and world (``lab``: the
    training world's labels, read here when not given)."""
    lab = labels(cfg, progress=False) if lab is None else lab
    return run_dir(cfg, method, seed) / "eval" / eval_key(cfg, lab)


def train(cfg: Config, method: str = "pharl", seed: int = 0, progress: bool = True, evaluate: bool = True) -> dict:
    """Train one method and seed (cached), then embed and evaluate it (cached by :func:`eval_key`).

    Writes ``metrics.json`` into the run folder and returns it: per checkpoint, per target, per split.
    ``evaluate=False`` only trains and returns the trainer's result.
    """
    from .learning.distributed import is_main_process
    from .learning.train import get_method, train_run

    spec = get_method(method)
    index = benchmark(cfg, progress)
    lab = labels(cfg, index, progress)
    clip_arr = clips(cfg, index, lab)
    if spec.label_column(cfg.train) not in lab.columns and spec.uses_labels:
        raise ValueError(f"method {method!r} trains on '{spec.label_column(cfg.train)}', which the labels "
                         f"of this benchmark do not have (ground truth exists only for SimFall)")
    rdir = run_dir(cfg, method, seed)
    key = eval_key(cfg, lab)
    edir = rdir / "eval" / key          # one folder per evaluation key: re-scoring never overwrites another
    dst = edir / "metrics.json"
    if dst.exists():
        return paths.read_json(dst)
    if _adopt_root_evaluation(rdir, edir, key):
        return paths.read_json(dst)
    t0 = time.time()
    from .learning.views import VIEW_PRESETS

    result = train_run(cfg, clip_arr, lab, method, seed, rdir, progress=progress,
                       view_cfg=VIEW_PRESETS[cfg.train.augment])
    t_train = time.time() - t0
    if not is_main_process():   # torchrun: rank 0 embeds and evaluates
        return {"method": method, "seed": seed, "train": result}
    if not evaluate:
        return result
    _, wlab, wclips = world(cfg, progress)
    metrics = {"method": method, "seed": seed, "label_mode": spec.label_column(cfg.train),
               "reference": spec.reference, "train": result, "provenance": provenance(cfg)}
    metrics.update(evaluate_run(cfg, rdir, lab, clip_arr, wlab, wclips, seed, out_dir=edir))
    metrics["seconds"] = {"train": t_train, "evaluate": time.time() - t0 - t_train}
    paths.write_json(dst, metrics)
    return metrics


def run_scores(cfg: Config, method: str, seeds=None, split: str = "world", target: str = "union",
               ckpt: str = "best") -> list:
    """The stored per-window scores of a method's runs (one per seed), for
    :func:`pharl_lib.evaluation.compare.paired_difference`. Trains and evaluates what is missing."""
    from .evaluation.compare import load_run_scores

    seeds = list(cfg.train.seeds) if seeds is None else list(seeds)
    for s in seeds:
        train(cfg, method, s, progress=False)
    lab = labels(cfg, progress=False)
    return [load_run_scores(eval_dir(cfg, method, s, lab), split, target, ckpt) for s in seeds]


def paired_table(cfg: Config, method, others, seeds=None, splits=("world", "test"), targets=EVAL_TARGETS,
                 n_boot: int | None = None) -> pd.DataFrame:
    """``method`` − each of ``others`` on every split and target: the paired trajectory bootstrap of
    :func:`pharl_lib.evaluation.compare.paired_difference` over ``seeds`` (default the profile's), one row
    per (split, target, other, metric). ``method`` may also be a list, one per entry of ``others`` (then
    row i compares ``method[i]`` with ``others[i]``; column ``method`` says which). Targets a benchmark
    lacks (``gt_union`` off SimFall) are skipped. Every run is resampled once, however many comparisons
    it is in, in ``evaluation.workers`` processes."""
    from .evaluation.compare import ComparisonError, bootstrap_runs, paired_difference

    seeds = list(cfg.train.seeds) if seeds is None else list(seeds)
    n_boot = cfg.evaluation.bootstrap if n_boot is None else n_boot
    others = list(others)
    pairs = list(zip(method, others)) if isinstance(method, (list, tuple)) else [(method, o) for o in others]
    if len(pairs) != len(others):
        raise ValueError(f"paired_table: {len(method)} methods for {len(others)} others")
    plan = []                                   # (split, target, a, b, runs of a, runs of b)
    for split in splits:
        for target in targets:
            got = {}
            try:
                for m in dict.fromkeys([x for p in pairs for x in p]):
                    got[m] = run_scores(cfg, m, seeds, split, target)
            except ComparisonError:     # this benchmark has no such target
                continue
            plan += [(split, target, a, b, got[a], got[b]) for a, b in pairs]
    cache: dict = {}
    bootstrap_runs([r for *_, ra, rb in plan for r in ra + rb], n_boot, cfg.evaluation.seed,
                   workers=cfg.evaluation.workers, cache=cache)
    out = [paired_difference(ra, rb, n_boot=n_boot, seed=cfg.evaluation.seed, cache=cache)
           .assign(split=split, target=target, method=a, other=b) for split, target, a, b, ra, rb in plan]
    cols = ["split", "target", "method", "other", "metric", "a_mean", "a_sd", "b_mean", "b_sd", "delta", "lo",
            "hi", "p_le_0"]
    return pd.concat(out, ignore_index=True)[cols] if out else pd.DataFrame(columns=cols)


# ------------------------------------------------------------------ one trajectory, every stage (Figure 1)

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


def trajectory_panels(cfg: Config, traj_id: str | None = None, k: int = 6) -> dict:
    """One trajectory's stage outputs for the paper's Figure 1 (``evaluation.plots.pipeline_figure``):
    ``k`` video frames and their times, the humanoid retargeted to the motion the labeller saw and
    rendered from the video's camera at those times (None without a calibrated camera), the labeller's
    contact records, SimFall's ground-truth records (None off SimFall), the labelled windows, and
    ``info`` (fit error and stature; on SimFall the estimator noise, cm). Default: :func:`pick_trajectory`."""
    from .motion import load_motion, mpjpe
    from .physics.retarget import retarget
    from .physics.view import render_retargeted
    from .simfall.generate import simfall_root
    from .video import sample_frames

    index = benchmark(cfg, progress=False)
    lab = labels(cfg, index, progress=False)
    traj_id = traj_id or pick_trajectory(index, lab)
    row = index[index.traj_id == traj_id].iloc[0]
    mot = load_motion(motion_dir(cfg, index) / f"{traj_id}.npz")
    rt = retarget(mot.joints, mot.conf, mot.fps, name=traj_id)
    info = {"traj_id": traj_id, "fit_cm": 100 * rt.mean_error, "stature_m": rt.stature}
    video, times = sample_frames(video_path_fn(cfg)(row), k=k)
    meta = json.loads(row.meta) if isinstance(row.meta, str) and row.meta else {}
    hum = None
    if "camera" in meta:
        hum = render_retargeted(rt, meta["camera"], int(row.width), int(row.height))
        hum = hum[np.clip(np.round(times * mot.fps).astype(int), 0, len(hum) - 1)]
    truth = None
    if row.dataset == "simfall":
        root = simfall_root(cfg)
        truth = paths.read_json(root / "contacts" / f"{traj_id}.json")["records"]
        info["noise_mpjpe_cm"] = 100 * mpjpe(mot.joints, np.load(root / "joints" / f"{traj_id}.npz")["joints"])
    return {"traj_id": traj_id, "video": video, "times": times, "humanoid": hum,
            "records": paths.read_json(contacts_dir(cfg, index) / f"{traj_id}.json")["records"],
            "truth": truth, "windows": lab[lab.traj_id == traj_id], "duration_s": float(row.n_frames / row.fps),
            "info": info}


def box_features(cfg: Config, lab: pd.DataFrame, index: pd.DataFrame | None = None) -> np.ndarray:
    """The person track's geometry per window (:func:`pharl_lib.data.person_box.window_box_features`),
    read from the clip stage's ``boxes/``: a reference without any encoder. Needs ``clips.crop="person"``."""
    from .data.person_box import BOX_FEATURES, window_box_features

    index = benchmark(cfg, progress=False) if index is None else index
    folder = paths.stage_dir("clips", clips_key(cfg, index)) / "boxes"
    if not folder.is_dir():
        raise FileNotFoundError(f"{folder}: no person tracks (build clips with clips.crop='person')")
    heights = index.set_index("traj_id")["height"]
    out = np.full((len(lab), len(BOX_FEATURES)), np.nan)
    for tid, rows in lab.groupby("traj_id", sort=False).indices.items():
        f = folder / f"{tid}.npz"
        if f.exists():
            w = lab.iloc[rows]
            out[rows] = window_box_features(np.load(f)["boxes"], w.t0, w.t1, float(heights[tid]))
    return out


def box_reference(cfg: Config, targets=EVAL_TARGETS, splits=("world", "test")) -> dict:
    """The evaluation protocol on the person track's geometry alone (:func:`box_features`, standardised on
    the train split), no encoder: ``{target: {split: evaluate(...) result}}``. It measures how much of the
    ordinal signal the person crop's box already carries before any pixel is encoded."""
    from .evaluation.metrics import MetricError, evaluate

    index = benchmark(cfg, progress=False)
    lab = labels(cfg, index, progress=False)
    wcfg, wlab, _ = world(cfg, progress=False)
    both = pd.concat([lab, wlab], ignore_index=True)
    z = np.concatenate([box_features(cfg, lab, index), box_features(wcfg, wlab)])     # (N, F)
    tr = (both.split == "train").to_numpy()
    sd = z[tr].std(0)
    z = (z - z[tr].mean(0)) / np.where(sd > 0, sd, 1.0)
    out = {}
    for target in [t for t in targets if t in both.columns]:
        out[target] = {}
        for split in splits:
            try:
                r = evaluate(z, both, target, cfg.evaluation, cfg.evaluation.seed, test_split=split, strict=False)
            except MetricError as exc:
                out[target][split] = {"error": str(exc)}
                continue
            r.pop("scores", None)
            out[target][split] = r
    return out
