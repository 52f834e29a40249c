"""Paired comparisons of two methods on the same windows (docs/design.md §10): the table helper of every
comparison the artifact reports (PHARL against a baseline, an ablation against full PHARL).

A method is a list of runs (its seeds). For each run, :func:`load_run_scores` reads what
``pipeline.evaluate_run`` stored: per window of one split, the severity score ``s``, the two probes'
scores, the target labels, the trajectory and the embedding (for PCR). :func:`paired_difference`
resamples the split's trajectories with replacement (one draw shared by every run of both methods) and
recomputes all seven metrics of every run on the resample; the difference of the two methods' seed
means, over the resamples, gives the interval of Δ. The axis and probes stay as fitted on the train
split. Beside it: each method's mean ± sd over seeds, and Δ per seed pairing.

Refused: runs scored on different windows, against different targets, or on different worlds.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from ..errors import PharlError
from ..keys import digest
from ..paths import read_json
from ..seeding import rng
from .metrics import METRICS, block_distance_sums
from .resample import ResampleMetrics, percentile_ci


class ComparisonError(PharlError, ValueError):
    """The two sets of runs cannot be compared (other windows, targets or worlds)."""


@dataclass
class RunScores:
    """One run's per-window scores on one split, against one target."""

    name: str                 # "<method>/<seed>"
    split: str
    target: str
    eval_world: str           # the evaluation-world key (scores on the world split depend on it)
    window_id: np.ndarray     # (n,) str
    traj: np.ndarray          # (n,) str
    y: np.ndarray             # (n,) int target labels
    s: np.ndarray             # (n,) severity score
    contact: np.ndarray | None
    fall: np.ndarray | None
    fall_t: np.ndarray        # (n,) int fall flag
    emb: np.ndarray           # (n, D)


def load_run_scores(run_dir: Path | str, split: str = "world", target: str = "union",
                    ckpt: str = "best") -> RunScores:
    """Read one run's stored scores (``scores_<ckpt>.npz``, embeddings) for ``split`` and ``target``."""
    run_dir = Path(run_dir)
    f = run_dir / f"scores_{ckpt}.npz"
    if not f.exists():
        raise FileNotFoundError(f"{f}: run not evaluated (run pipeline.train first)")
    sc = np.load(f)
    key = f"{target}/{split}"
    if f"{key}/s" not in sc:
        raise ComparisonError(f"{f}: no scores for target '{target}' on split '{split}'")
    emb = np.concatenate([np.load(run_dir / f"embeddings_{ckpt}.npy"),
                          np.load(run_dir / f"eval_world_embeddings_{ckpt}.npy")])
    meta = read_json(run_dir / "metrics.json")
    return RunScores(name=f"{meta['method']}/{meta['seed']}", split=split, target=target, eval_world=meta["eval_world"],
                     window_id=sc[f"{split}/window_id"].astype(str), traj=sc[f"{key}/traj_id"].astype(str),
                     y=sc[f"{key}/y"].astype(np.int64), s=sc[f"{key}/s"],
                     contact=sc[f"{key}/contact"] if f"{key}/contact" in sc else None,
                     fall=sc[f"{key}/fall"] if f"{key}/fall" in sc else None,
                     fall_t=sc[f"{key}/fall_t"].astype(np.int64), emb=emb[sc[f"{split}/row"]])


def _check_same(runs: list[RunScores]) -> None:
    ref = runs[0]
    for r in runs[1:]:
        if r.split != ref.split or r.target != ref.target:
            raise ComparisonError(f"{r.name} is scored on {r.split}/{r.target}, {ref.name} on {ref.split}/{ref.target}")
        if ref.split == "world" and r.eval_world != ref.eval_world:
            raise ComparisonError(f"{r.name} and {ref.name} were scored on different evaluation worlds "
                                  f"({r.eval_world} vs {ref.eval_world})")
        if r.window_id.shape != ref.window_id.shape or not np.array_equal(r.window_id, ref.window_id):
            raise ComparisonError(f"{r.name} and {ref.name} were scored on different windows; a paired "
                                  f"comparison needs the same windows")
        if not np.array_equal(r.y, ref.y):
            raise ComparisonError(f"{r.name} and {ref.name} have different '{ref.target}' labels on the same "
                                  f"windows (another label configuration)")


class _Scorer:
    """All seven metrics of one run, on the whole split or on a resample given as per-trajectory
    multiplicities (:class:`~pharl_lib.evaluation.resample.ResampleMetrics`; the whole split is all ones)."""

    def __init__(self, r: RunScores):
        blocks = block_distance_sums(r.emb, r.y, r.traj)
        codes, self.traj_of = np.unique(r.traj, return_inverse=True)
        self.bgroup = blocks[3]
        self.n_traj = codes.size
        self.fast = ResampleMetrics(r.s, r.y, r.contact, r.fall_t, r.fall, blocks)

    def __call__(self, mult=None) -> dict:
        mult = np.ones(self.n_traj) if mult is None else mult
        return self.fast(mult[self.traj_of], mult[self.bgroup])


def run_bootstrap(r: RunScores, n_boot: int = 1000, seed: int = 0, metrics=METRICS) -> tuple[dict, np.ndarray]:
    """One run's metrics on the whole split and on each of ``n_boot`` trajectory resamples: ``(point,
    boot)`` with ``boot`` (n_boot, n_metrics). The resamples depend only on ``seed`` and the number of
    trajectories, so every run on the same windows sees the same draws: two methods' matrices can be
    computed apart (and once per run, however many comparisons it is in) and still be paired."""
    scorer = _Scorer(r)
    cols = list(metrics)
    n_traj = np.unique(r.traj).size
    gen = rng(seed, "paired-bootstrap")
    boot = np.full((n_boot, len(cols)), np.nan)
    for b in range(n_boot):
        pick = gen.integers(0, n_traj, n_traj)
        mult = np.bincount(pick, minlength=n_traj).astype(np.float64)       # draws per trajectory
        d = scorer(mult)
        boot[b] = [d[m] for m in cols]
    return scorer(), boot


def _bootstrap_job(job) -> tuple[dict, np.ndarray]:
    r, n_boot, seed, metrics = job
    return run_bootstrap(r, n_boot, seed, metrics)


def _boot_key(r: RunScores, n_boot: int, seed: int, metrics) -> tuple:
    """What a run's resampled metrics depend on: its scores (hashed) and the bootstrap's settings."""
    h = digest(*(b"-" if a is None else np.ascontiguousarray(a).tobytes()
                 for a in (r.window_id, r.traj, r.y, r.s, r.contact, r.fall, r.fall_t, r.emb)), n=40)
    return (r.name, r.split, r.target, r.eval_world, h, int(n_boot), int(seed), tuple(metrics))


def bootstrap_runs(runs: list[RunScores], n_boot: int = 1000, seed: int = 0, metrics=METRICS,
                   workers: int = 1, cache: dict | None = None) -> list[tuple[dict, np.ndarray]]:
    """:func:`run_bootstrap` of each run, in order. Runs not yet in ``cache`` (keyed by the run's name,
    split, target, evaluation world and scores, and the bootstrap's settings) are computed in ``workers`` local
    processes and added to it."""
    from ..executors import run_jobs

    cache = {} if cache is None else cache
    keys = [_boot_key(r, n_boot, seed, metrics) for r in runs]
    todo = {k: r for k, r in zip(keys, runs) if k not in cache}          # one job per distinct run
    todo_keys = list(todo)
    jobs = [(todo[k], n_boot, seed, tuple(metrics)) for k in todo_keys]
    for i, res, err in run_jobs(_bootstrap_job, jobs, workers=min(int(workers), max(1, len(jobs)))):
        if err is not None:
            raise err
        cache[todo_keys[i]] = res
    return [cache[k] for k in keys]


def paired_difference(runs_a: list[RunScores], runs_b: list[RunScores], n_boot: int = 1000, seed: int = 0,
                      level: float = 0.95, metrics=METRICS, workers: int = 1,
                      cache: dict | None = None) -> pd.DataFrame:
    """Δ = mean over A's seeds − mean over B's seeds of each metric, with its trajectory-bootstrap interval.

    Columns: ``metric``, ``a_mean``, ``a_sd``, ``b_mean``, ``b_sd`` (over seeds; sd with ddof=1, NaN for
    one seed), ``delta``, ``lo``, ``hi`` (percentile interval at ``level``), ``n_valid`` (resamples where
    the metric was defined for every run), ``p_le_0`` (share of resamples with Δ <= 0). Each run's
    resampled metrics come from :func:`bootstrap_runs` (``workers`` processes; ``cache`` shares them
    between comparisons).
    """
    if not runs_a or not runs_b:
        raise ComparisonError("each side needs at least one run")
    _check_same(list(runs_a) + list(runs_b))
    res = bootstrap_runs(list(runs_a) + list(runs_b), n_boot, seed, metrics, workers, cache)
    res_a, res_b = res[:len(runs_a)], res[len(runs_a):]
    pa = pd.DataFrame([p for p, _ in res_a])
    pb = pd.DataFrame([p for p, _ in res_b])
    boot = (np.stack([b for _, b in res_a]).mean(0)                                  # (n_boot, n_metrics)
            - np.stack([b for _, b in res_b]).mean(0))
    rows = []
    for j, m in enumerate(metrics):
        ci = percentile_ci(boot[:, j], level)
        v = boot[:, j][np.isfinite(boot[:, j])]
        rows.append({"metric": m, "a_mean": pa[m].mean(), "a_sd": pa[m].std(ddof=1) if len(pa) > 1 else np.nan,
                     "b_mean": pb[m].mean(), "b_sd": pb[m].std(ddof=1) if len(pb) > 1 else np.nan,
                     "delta": pa[m].mean() - pb[m].mean(), "lo": ci["lo"], "hi": ci["hi"],
                     "n_valid": ci["n_valid"], "p_le_0": float((v <= 0).mean()) if v.size else np.nan})
    return pd.DataFrame(rows)


def per_seed_metrics(runs: list[RunScores]) -> pd.DataFrame:
    """The seven metrics of each run (rows: run names)."""
    return pd.DataFrame([_Scorer(r)() for r in runs], index=[r.name for r in runs])
