"""The sim-to-real scorecard: how a run's embedding orders *real* windows by the real clips' own physics labels.

A run trained on SimFall carries its own severity axis (paper Eq. 8: the Supported-to-Head direction of
its SimFall train split). On real video the question is whether that geometry survives the change of
domain. Everything here works on plain arrays, so it serves any run and any real dataset:

- ``emb`` (N, D): the run's embeddings of N real windows;
- ``windows``: N rows with ``traj_id`` (the clip), ``subject``, ``fall`` (the clip is a fall) and the
  target label column (``union``: 0 Supported, 1 Trunk, 2 Head, from the pipeline's own physics labels);
- ``axis`` (D,): the run's own axis.

:func:`scorecard` gives, per run:

- ``rho_own``: Spearman rho of the own-axis score ``s = z . v`` with the labels, and ``contact_auc_own``
  (Trunk or Head against Supported);
- ``rho_loso`` / ``contact_auc_loso``: the same with an axis refitted on the real labels, leaving one
  subject out (each subject's windows are scored by the axis of the other subjects' windows: Head minus
  Supported centroid, or Trunk-or-Head minus Supported where the other subjects have no Head window);
- ``clip_fall_auc_own`` / ``clip_fall_auc_loso``: over clips, the AUC of the clip's highest window score
  for fall against daily activity;
- percentile intervals from a bootstrap over clips: clips are drawn with replacement and each brings all
  of its windows.

:func:`paired_clip_bootstrap` compares two methods (each a list of seeds' scorecards on the same
windows) on shared clip resamples: the difference of seed means, with its interval.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

from ..outcomes import HEAD, SUPPORTED
from ..seeding import rng
from .metrics import MetricError, as_labels, severity_axis, severity_scores
from .resample import percentile_ci

METRICS = ("rho_own", "contact_auc_own", "clip_fall_auc_own", "rho_loso", "contact_auc_loso", "clip_fall_auc_loso")


@dataclass
class RealScores:
    """One run's per-window scores on one real benchmark (the input of the bootstrap)."""

    name: str                  # "<method>/<seed>"
    window_id: np.ndarray      # (N,) str
    clip: np.ndarray           # (N,) str, the window's clip (traj_id)
    y: np.ndarray              # (N,) int labels
    fall: np.ndarray           # (N,) bool: the window's clip is a fall
    s_own: np.ndarray          # (N,) own-axis score
    s_loso: np.ndarray         # (N,) leave-one-subject-out score (NaN where no axis could be fitted)


def loso_axis_scores(emb, y, subject) -> tuple[np.ndarray, list[str]]:
    """Scores of every window along an axis fitted on the *other* subjects' windows.

    Returns ``(s (N,), notes)``: ``s`` is NaN for a subject whose complement lacks Supported or any contact
    window; ``notes`` says, per subject, which axis it got.
    """
    z = np.asarray(emb, np.float64)                                     # (N, D)
    y = as_labels(y)
    subject = np.asarray(subject).astype(str)
    s = np.full(len(y), np.nan)
    notes = []
    for g in sorted(set(subject)):
        held, rest = subject == g, subject != g
        yr = y[rest]
        if (yr == HEAD).any() and (yr == SUPPORTED).any():
            axis, kind = severity_axis(z[rest], yr), "head"
        elif (yr > SUPPORTED).any() and (yr == SUPPORTED).any():
            axis, kind = severity_axis(z[rest], np.where(yr > SUPPORTED, HEAD, SUPPORTED)), "contact"
        else:
            notes.append(f"subject {g}: no axis (the other subjects lack Supported or contact windows)")
            continue
        s[held] = severity_scores(z[held], axis)
        notes.append(f"subject {g}: {kind} axis from {int(rest.sum())} windows")
    return s, notes


def real_scores(name: str, emb, windows: pd.DataFrame, axis, target: str = "union") -> tuple[RealScores, list[str]]:
    """Own-axis and leave-one-subject-out scores of one run's embedding of real ``windows``."""
    for col in ("traj_id", "subject", "fall", target):
        if col not in windows.columns:
            raise MetricError(f"real windows have no column '{col}'")
    z = np.asarray(emb, np.float64)
    if z.shape[0] != len(windows):
        raise MetricError(f"embeddings {z.shape} do not match {len(windows)} real windows")
    y = as_labels(pd.to_numeric(windows[target]).to_numpy())
    s_loso, notes = loso_axis_scores(z, y, windows["subject"].to_numpy())
    fall = windows["fall"].astype(str).str.lower().isin(["true", "1", "1.0"]).to_numpy()
    wid = (windows["window_id"] if "window_id" in windows else pd.Series(np.arange(len(windows)))).astype(str)
    return RealScores(name, wid.to_numpy(), windows["traj_id"].astype(str).to_numpy(), y, fall,
                      severity_scores(z, axis), s_loso), notes


# ------------------------------------------------------------------------------ metrics on (a resample of) clips

def _rank(x: np.ndarray) -> np.ndarray:
    from scipy.stats import rankdata

    return rankdata(x)


def _spearman(s: np.ndarray, y: np.ndarray) -> float:
    if len(s) < 3 or np.unique(y).size < 2 or np.ptp(s) == 0:
        return float("nan")
    a, b = _rank(s), _rank(y)
    a, b = a - a.mean(), b - b.mean()
    return float((a * b).sum() / np.sqrt((a * a).sum() * (b * b).sum()))


def _auc(t: np.ndarray, s: np.ndarray) -> float:
    """Mann-Whitney AUC of scores ``s`` for binary ``t`` (ties count one half); NaN with one class."""
    t = np.asarray(t, bool)
    n1, n0 = int(t.sum()), int((~t).sum())
    if n1 == 0 or n0 == 0:
        return float("nan")
    r = _rank(s)
    return float((r[t].sum() - n1 * (n1 + 1) / 2) / (n1 * n0))


def _clip_max(s: np.ndarray, clip_code: np.ndarray, n_clips: int) -> np.ndarray:
    out = np.full(n_clips, -np.inf)
    np.maximum.at(out, clip_code, s)
    return out


class _ClipIndex:
    """Windows grouped by clip, so a clip resample is a concatenation of row blocks."""

    def __init__(self, clip: np.ndarray):
        self.clips, code = np.unique(clip, return_inverse=True)
        order = np.argsort(code, kind="stable")
        self.rows = np.split(order, np.cumsum(np.bincount(code, minlength=len(self.clips)))[:-1])

    def draw(self, picks: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Rows of the drawn clips and, per row, the index of its draw (a clip drawn twice is two clips)."""
        blocks = [self.rows[k] for k in picks]
        return np.concatenate(blocks), np.repeat(np.arange(len(picks)), [len(b) for b in blocks])


def _metrics_on(r: RealScores, rows: np.ndarray, draw: np.ndarray, n_draws: int) -> dict:
    """The six metrics of run ``r`` on window ``rows``; ``draw`` (per row) numbers the clip draw a row came
    with, so a clip drawn twice counts as two clips. Undefined metrics are NaN."""
    y = r.y[rows]
    out = {}
    for tag, s_all in (("own", r.s_own), ("loso", r.s_loso)):
        s = s_all[rows]
        ok = np.isfinite(s)
        out[f"rho_{tag}"] = _spearman(s[ok], y[ok])
        out[f"contact_auc_{tag}"] = _auc(y[ok] > SUPPORTED, s[ok])
        top = _clip_max(np.where(ok, s, -np.inf), draw, n_draws)
        fall = np.zeros(n_draws, bool)
        fall[draw] = r.fall[rows]
        has = np.isfinite(top)
        out[f"clip_fall_auc_{tag}"] = _auc(fall[has], top[has])
    return out


def scorecard(r: RealScores, n_boot: int = 1000, seed: int = 0, level: float = 0.95) -> dict:
    """Point values of the six metrics and their bootstrap-over-clips intervals:
    ``{metric: {"value", "lo", "hi"}, "n_windows", "n_clips", "counts"}``."""
    ci = _ClipIndex(r.clip)
    n = len(ci.clips)
    rows, draw = ci.draw(np.arange(n))
    point = _metrics_on(r, rows, draw, n)
    boots = {m: [] for m in METRICS}
    gen = rng(seed, "sim-to-real-bootstrap", n)
    for _ in range(int(n_boot)):
        picks = gen.integers(0, n, n)
        rr, dd = ci.draw(picks)
        for m, v in _metrics_on(r, rr, dd, n).items():
            boots[m].append(v)
    out = {m: {"value": point[m], **{k: v for k, v in percentile_ci(boots[m], level).items() if k != "n_valid"}}
           for m in METRICS}
    out["n_windows"], out["n_clips"] = int(len(r.y)), int(n)
    out["counts"] = {int(c): int((r.y == c).sum()) for c in range(3)}
    return out


def _resampled_seed_means(groups: list[list[RealScores]], n_boot: int, seed: int) -> tuple[list[dict], list[list[dict]]]:
    """Each group's seed means of every metric on all clips, and on ``n_boot`` clip resamples shared by
    every group (a clip drawn with all its windows). Refused when the runs were scored on different windows."""
    ref = groups[0][0]
    for r in (r for g in groups for r in g):
        if len(r.window_id) != len(ref.window_id) or not np.array_equal(r.window_id, ref.window_id):
            raise MetricError(f"{r.name} and {ref.name} were scored on different real windows")
    ci = _ClipIndex(ref.clip)
    n = len(ci.clips)

    def mean_of(runs, rows, draw):
        vals = [_metrics_on(r, rows, draw, n) for r in runs]
        return {m: float(np.nanmean([v[m] for v in vals])) if any(np.isfinite(v[m]) for v in vals) else np.nan
                for m in METRICS}

    rows, draw = ci.draw(np.arange(n))
    point = [mean_of(g, rows, draw) for g in groups]
    draws: list[list[dict]] = [[] for _ in groups]
    gen = rng(seed, "sim-to-real-paired", n)
    for _ in range(int(n_boot)):
        rr, dd = ci.draw(gen.integers(0, n, n))
        for k, g in enumerate(groups):
            draws[k].append(mean_of(g, rr, dd))
    return point, draws


def paired_clip_bootstrap(runs_a: list[RealScores], runs_b: list[RealScores], n_boot: int = 1000, seed: int = 0,
                          level: float = 0.95) -> pd.DataFrame:
    """Method A − method B on every scorecard metric: the difference of their seed means, with a
    percentile interval over shared clip resamples; one row per metric. Refused when the runs were
    scored on different windows."""
    (a0, b0), (da, db) = _resampled_seed_means([runs_a, runs_b], n_boot, seed)
    out = []
    for m in METRICS:
        c = percentile_ci([a[m] - b[m] for a, b in zip(da, db)], level)
        out.append({"metric": m, "a_mean": a0[m], "b_mean": b0[m], "delta": a0[m] - b0[m], "lo": c["lo"],
                    "hi": c["hi"]})
    return pd.DataFrame(out)


def seed_mean_bootstrap(runs: list[RealScores], n_boot: int = 1000, seed: int = 0, level: float = 0.95) -> dict:
    """One method's seed mean of every scorecard metric with a percentile interval over clip resamples
    (the draws :func:`paired_clip_bootstrap` uses): ``{metric: {"value", "lo", "hi"}}``."""
    (p,), (d,) = _resampled_seed_means([runs], n_boot, seed)
    return {m: {"value": p[m], **percentile_ci([x[m] for x in d], level)} for m in METRICS}
