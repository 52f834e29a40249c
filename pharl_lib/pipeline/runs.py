"""Training runs and their evaluation (paper §3.3, §4.2): train, embed, score, compare.

A run lives in ``artifacts/runs/<key>/<method>/<seed>``, keyed by what training reads; each evaluation
of it lives in ``eval/<evaluation key>/``, keyed by the evaluation settings, the development world and the
labelled windows, so re-scoring never retrains and never overwrites another evaluation. Its scoring on
the sealed report world lives beside them, in ``report/<key>/`` (:mod:`.report`).
"""
from __future__ import annotations

import dataclasses
import time
from pathlib import Path

import numpy as np
import pandas as pd

from .. import paths
from ..config import Config, ConfigError
from ..evaluation.compare import ComparisonError, bootstrap_runs, load_run_scores, paired_difference
from ..evaluation.metrics import MetricError, same_trajectory_nn_rate
from ..evaluation.protocol import evaluate
from ..keys import frame_key, index_key, stage_key
from ..learning.distributed import is_main_process
from ..learning.inference import embed_clips, load_encoder
from ..learning.methods import get_method
from ..learning.train import method_view, train_run
from ..learning.views import VIEW_PRESETS
from ..provenance import provenance
from .evaluation_world import check_eval_world, eval_world, eval_world_key
from .stages import benchmark, clips, clips_key, contacts_dir, given, labels, labels_key, motion_dir, world

EVAL_TARGETS = ("union", "gt_union")   # every run is scored against these, never its own training labels
EVAL_SPLITS = ("test", "val", "world")


def run_dir(cfg: Config, method: str, seed: int, label_mode: str | None = None) -> Path:
    """``artifacts/runs/<key>/<method>/<seed>``; the key hashes what training reads (not evaluation)."""
    spec = get_method(method)
    mode = label_mode or spec.label_column(cfg.train)
    cfg = method_view(cfg, spec)
    key = stage_key(cfg.section_hash("simfall", "data", "motion", "physics", "windows", "clips", "train"), mode)
    return paths.artifacts_root() / "runs" / key / method / str(seed)


def eval_settings_key(cfg: Config) -> str:
    """The evaluation settings, targets, splits and development world a run's metrics depend on."""
    return stage_key("eval", cfg.section_hash("evaluation"), EVAL_TARGETS, EVAL_SPLITS, eval_world_key(cfg))


def eval_key(cfg: Config, lab: pd.DataFrame) -> str:
    """What a run's metrics depend on besides its weights: :func:`eval_settings_key` and the labelled
    windows. A change re-evaluates; it never retrains."""
    return stage_key(eval_settings_key(cfg),
                     frame_key(lab[["window_id", "split"] + [c for c in EVAL_TARGETS if c in lab]]))


def eval_dir(cfg: Config, method: str, seed: int, lab: pd.DataFrame | None = None) -> Path:
    """The folder of a run's evaluation under ``cfg``'s evaluation settings and world (``lab``: the
    training world's labels, read here when not given)."""
    lab = given(lab, labels, cfg, progress=False)
    return run_dir(cfg, method, seed) / "eval" / eval_key(cfg, lab)


def is_evaluated(cfg: Config, method: str, seed: int) -> bool:
    """Whether the run exists and was scored under ``cfg``'s evaluation settings and world."""
    return (eval_dir(cfg, method, seed) / "metrics.json").exists()


def stage_keys(cfg: Config, index: pd.DataFrame) -> dict:
    """Every stage's cache key for ``cfg`` on the trajectory ``index``, computed without building anything.

    The reproducibility contract: a stage's key changes exactly when a setting it reads changes
    (``tests/test_pipeline.py``); worker counts change none.
    """
    cdir = contacts_dir(cfg, index)
    return {"simfall": cfg.section_hash("simfall"), "benchmark": index_key(index),
            "motion": motion_dir(cfg, index).name, "contacts": cdir.name, "labels": labels_key(cdir),
            "clips": clips_key(cfg, index), "train": run_dir(cfg, "pharl", 0).parent.parent.name,
            "evaluation": eval_settings_key(cfg)}


def train_seconds(metrics: dict) -> float:
    """A run's training seconds from its ``metrics.json``: the sum of its epochs' times, so a run resumed
    after a kill counts each epoch once."""
    return float(sum(h.get("time_s", 0.0) for h in metrics["train"].get("history", [])))


def evaluate_run(cfg: Config, rdir: Path, lab: pd.DataFrame, clip_arr, wlab: pd.DataFrame, wclips,
                 seed: int, out_dir: Path | None = None, splits: tuple = EVAL_SPLITS) -> dict:
    """Embed the training world and the development world with the chosen checkpoints and score
    them against every target in :data:`EVAL_TARGETS` on the test, val and world splits (``splits``; the
    report world passes its windows as ``wlab`` and ``("report",)``, :mod:`.report`).

    The severity axis is fitted on the training world's whole train split, the probes on at most
    ``evaluation.probe_max_windows`` of its windows (a stratified, seeded subsample, once per checkpoint and
    target; protocol.evaluate), so the scoring's cost does not grow with the training world. The checkpoints
    are ``evaluation.checkpoints`` (default the best one). The best checkpoint gets bootstrap intervals
    on test and world; val and the final checkpoint are point values. Embeddings and per-window scores
    (``scores_<ckpt>.npz``, for paired comparisons) go to ``out_dir`` (default: the run folder).
    """
    out_dir = Path(rdir if out_dir is None else out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    if (rdir / "run.json").exists():
        check_eval_world(paths.read_json(rdir / "run.json")["config"], cfg, "the windows and labels to score")
    targets = [t for t in EVAL_TARGETS if t in lab.columns and t in wlab.columns]
    both = pd.concat([lab, wlab], ignore_index=True)
    out = {"targets": targets, "eval_world": eval_world_key(cfg), "eval_key": eval_key(cfg, lab)}
    point = dataclasses.replace(cfg.evaluation, bootstrap=0)
    for ckpt in cfg.evaluation.checkpoints:
        model = load_encoder(rdir / f"{ckpt}.pt", cfg.train.device)
        feats = cfg.evaluation.features
        emb = embed_clips(model, clip_arr, features=feats)                          # (N, D)
        wemb = embed_clips(model, wclips, features=feats)                           # (N_world, D)
        np.save(out_dir / f"embeddings_{ckpt}.npy", emb)
        np.save(out_dir / f"eval_world_embeddings_{ckpt}.npy", wemb)
        z = np.concatenate([emb, wemb])
        res, scores = {}, {}
        probes: dict = {}             # fitted once per checkpoint: contact per target, fall once
        for target in targets:
            res[target] = {}
            for split in splits:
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
        for sp in splits:
            rows = np.flatnonzero((both.split == sp).to_numpy())
            scores[f"{sp}/window_id"] = both.window_id.to_numpy()[rows].astype(str)
            scores[f"{sp}/row"] = rows                      # rows of [embeddings; eval_world embeddings]
        paths.write_npz(out_dir / f"scores_{ckpt}.npz", **scores)
        res["same_trajectory_nn"] = {"training_world": same_trajectory_nn_rate(emb, lab.traj_id.to_numpy()),
                                     "world": same_trajectory_nn_rate(wemb, wlab.traj_id.to_numpy())}
        res["embedding_std"] = {"training_world": float(np.std(emb[m[:len(emb)]], axis=0).mean()),
                                "world": float(np.std(wemb, axis=0).mean())}
        out[ckpt] = res
    return out


def train(cfg: Config, method: str = "pharl", seed: int = 0, progress: bool = True, evaluate: bool = True, *,
          index: pd.DataFrame | None = None, lab: pd.DataFrame | None = None) -> dict:
    """Train one method and seed (cached), then embed and evaluate it (cached by :func:`eval_key`).

    Writes ``eval/<key>/metrics.json`` under the run folder and returns it: per checkpoint, per target, per
    split. ``evaluate=False`` only trains and returns the trainer's result. ``index`` and ``lab`` (the
    training world's index and labels) are read here when not given.
    """
    spec = get_method(method)
    index = given(index, benchmark, cfg, progress)
    lab = given(lab, labels, cfg, index, progress)
    rdir = run_dir(cfg, method, seed)
    edir = rdir / "eval" / eval_key(cfg, lab)   # one folder per evaluation key: re-scoring never overwrites another
    dst = edir / "metrics.json"
    if dst.exists():
        return paths.read_json(dst)
    if spec.label_column(cfg.train) not in lab.columns and spec.uses_labels:
        raise ConfigError(f"method {method!r} trains on '{spec.label_column(cfg.train)}', which the labels "
                         f"of this benchmark do not have (ground truth exists only for SimFall)")
    clip_arr = clips(cfg, index, lab)
    t0 = time.time()
    result = train_run(cfg, clip_arr, lab, method, seed, rdir, progress=progress,
                       view_cfg=VIEW_PRESETS[cfg.train.augment])
    t_train = time.time() - t0
    if not is_main_process():   # torchrun: rank 0 embeds and evaluates
        return {"method": method, "seed": seed, "train": result}
    if not evaluate:
        return result
    _, wlab, wclips = eval_world(cfg, progress)
    metrics = {"method": method, "seed": seed, "label_mode": spec.label_column(cfg.train),
               "reference": spec.reference, "train": result, "provenance": provenance(cfg)}
    metrics.update(evaluate_run(cfg, rdir, lab, clip_arr, wlab, wclips, seed, out_dir=edir))
    metrics["seconds"] = {"train": t_train, "evaluate": time.time() - t0 - t_train}
    paths.write_json(dst, metrics)
    return metrics


def run_scores(cfg: Config, method: str, seeds=None, split: str = "world", target: str = "union",
               ckpt: str = "best", *, index: pd.DataFrame | None = None, lab: pd.DataFrame | None = None) -> list:
    """The stored per-window scores of a method's runs (one per seed), for
    :func:`pharl_lib.evaluation.compare.paired_difference`. Trains and evaluates what is missing."""
    seeds = list(cfg.train.seeds) if seeds is None else list(seeds)
    if lab is None:
        index, lab = world(cfg, progress=False)
    for s in seeds:
        train(cfg, method, s, progress=False, index=index, lab=lab)
    return [load_run_scores(eval_dir(cfg, method, s, lab), split, target, ckpt) for s in seeds]


def paired_table(cfg: Config, method, others, seeds=None, splits=("world", "test"), targets=EVAL_TARGETS,
                 n_boot: int | None = None, on=None, configs: dict | None = None) -> pd.DataFrame:
    """``method`` − each of ``others`` on every split and target: the paired trajectory bootstrap of
    :func:`pharl_lib.evaluation.compare.paired_difference` over ``seeds`` (default the profile's), one row
    per (split, target, other, metric). ``method`` may also be a list, one per entry of ``others`` (then
    row i compares ``method[i]`` with ``others[i]``; column ``method`` says which). Targets a benchmark
    lacks (``gt_union`` off SimFall) are skipped. The training world is read once; every run is resampled
    once, however many comparisons it is in, in ``evaluation.workers`` processes. ``on``: a report world
    (what :func:`.report.report_world` returns) to compare on instead, on its one split ``report``, or
    ``{method: report world}`` when the methods were opened under different configs. ``configs``:
    ``{method: config}`` for methods trained under another config than ``cfg`` (e.g. each at its chosen
    cell, :mod:`.schedules`); they must share ``cfg``'s training world."""
    seeds = list(cfg.train.seeds) if seeds is None else list(seeds)
    n_boot = cfg.evaluation.bootstrap if n_boot is None else n_boot
    others = list(others)
    pairs = list(zip(method, others)) if isinstance(method, (list, tuple)) else [(method, o) for o in others]
    if len(pairs) != len(others):
        raise ValueError(f"paired_table: {len(method)} methods for {len(others)} others")
    index, lab = world(cfg, progress=False)
    methods = list(dict.fromkeys(x for p in pairs for x in p))
    configs = configs or {}
    worlds = on if isinstance(on, dict) else {m: on for m in methods}
    if on is not None:
        missing = [m for m in methods if worlds.get(m) is None]
        if missing:
            raise ValueError(f"paired_table: no report world for {missing}")
        splits = (next(iter(worlds.values())).split,)

    def scores(m, split, target):
        mcfg, rw = configs.get(m, cfg), worlds.get(m)
        if rw is None:
            return run_scores(mcfg, m, seeds, split, target, index=index, lab=lab)
        return rw.run_scores(mcfg, m, seeds, split, target, index=index, lab=lab)

    plan = []                                   # (split, target, a, b, runs of a, runs of b)
    for split in splits:
        for target in targets:
            try:
                got = {m: scores(m, split, target) for m in methods}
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
