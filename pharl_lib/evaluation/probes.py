"""The linear probes of the Binary Contact and Fall Detection metrics (paper §4.2): a logistic regression on
standardised embeddings, its C chosen by trajectory-grouped cross-validation on the train split, fitted on
at most ``evaluation.probe_max_windows`` train windows (:func:`probe_subsample`). The metrics they feed
(AP, ROC-AUC) are in :mod:`.metrics`.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ..seeding import rng
from .metrics import MetricError

# Fixed linear-probe settings (deterministic: lbfgs on standardised features).
PROBE_SETTINGS = dict(C=1.0, solver="lbfgs", max_iter=2000, tol=1e-6)
# The probe protocol (the same for every method): standardised features, L2 logistic regression, C chosen
# from PROBE_CS by trajectory-grouped PROBE_FOLDS-fold cross-validation on the train split (ROC-AUC),
# then refitted on the whole train split. Grouping keeps a trajectory's windows in one fold, so the
# choice does not reward memorising trajectories.
PROBE_CS = (0.001, 0.01, 0.1, 1.0, 10.0)
PROBE_FOLDS = 5
PROBE_CV_FIT = dict(tol=1e-4, max_iter=500)   # the folds only rank C; the final refit uses PROBE_SETTINGS
# The probes' solver runs on one BLAS thread: lbfgs on (n, 128) features makes many small BLAS calls, which
# threads only slow down (up to 10x on a loaded two-core machine; benchmarks/README.md "Evaluation cost").
# Measured: the cpu profile's evaluation is unchanged bit for bit; on a 4,818-window train split the probe
# scores move by < 1e-8 (the summation order of threaded BLAS) and every metric and chosen C is unchanged.
PROBE_BLAS_THREADS = 1


def _probe_threads():
    from threadpoolctl import threadpool_limits

    return threadpool_limits(PROBE_BLAS_THREADS, user_api="blas")


@dataclass
class LinearProbe:
    """A fitted logistic-regression probe on standardised features."""

    mean: np.ndarray
    scale: np.ndarray
    model: Any
    C: float = 1.0
    cv_auc: dict | None = None     # {C: mean grouped-CV ROC-AUC} when C was chosen by cross-validation

    def scores(self, x) -> np.ndarray:
        """Decision-function score (log-odds of the positive class) per row."""
        x = (np.asarray(x, dtype=np.float64) - self.mean) / self.scale
        return self.model.decision_function(x)


def select_probe_C(x, t, groups, Cs=PROBE_CS, folds: int = PROBE_FOLDS) -> tuple[float, dict]:
    """C with the best mean ROC-AUC over trajectory-grouped folds of standardised ``x`` (ties: smaller C).

    Folds whose held-out part has a single class are skipped; with fewer than 2 usable folds the
    default C = 1 is returned with an empty score table.
    """
    import warnings

    from sklearn.exceptions import ConvergenceWarning
    from sklearn.linear_model import LogisticRegression
    from sklearn.metrics import roc_auc_score
    from sklearn.model_selection import GroupKFold

    groups = np.asarray(groups)
    n_groups = np.unique(groups).size
    if n_groups < 3:
        return float(PROBE_SETTINGS["C"]), {}
    splits = [(a, b) for a, b in GroupKFold(n_splits=min(folds, n_groups)).split(x, t, groups)
              if np.unique(t[b]).size == 2 and np.unique(t[a]).size == 2]
    if len(splits) < 2:
        return float(PROBE_SETTINGS["C"]), {}
    aucs: dict = {float(C): [] for C in Cs}
    for a, b in splits:
        mean, scale = x[a].mean(0), x[a].std(0)
        scale[scale < 1e-12] = 1.0
        xa, xb = (x[a] - mean) / scale, (x[b] - mean) / scale
        # one regularisation path per fold, C ascending, each fit warm-started from the previous solution
        m = LogisticRegression(**{**PROBE_SETTINGS, **PROBE_CV_FIT}, warm_start=True)
        for C in sorted(aucs):
            m.set_params(C=C)
            with warnings.catch_warnings(), _probe_threads():  # large C on separable folds stops at max_iter:
                warnings.simplefilter("ignore", ConvergenceWarning)  # enough to rank C
                m.fit(xa, t[a])
            aucs[C].append(roc_auc_score(t[b], m.decision_function(xb)))
    scores = {C: float(np.mean(v)) for C, v in aucs.items()}
    best = max(scores.values())
    return min(C for C, v in scores.items() if v >= best - 1e-12), scores


def fit_linear_probe(x_train, t_train, what: str = "probe", groups=None, C: float | None = None) -> LinearProbe:
    """Fit a binary logistic-regression probe on standardised features.

    ``C`` fixed, or (``C=None`` with ``groups``, the train windows' trajectories) chosen by
    :func:`select_probe_C`; ``C=None`` without groups uses :data:`PROBE_SETTINGS`.
    """
    from sklearn.linear_model import LogisticRegression

    x = np.asarray(x_train, dtype=np.float64)
    t = np.asarray(t_train).astype(np.int64)
    if x.shape[0] == 0:
        raise MetricError(f"{what}: empty train split")
    if np.unique(t).size < 2:
        raise MetricError(f"{what}: the train split has a single class ({int(t[0])}); cannot fit a probe")
    cv = None
    if C is None and groups is not None:
        C, cv = select_probe_C(x, t, groups)
    C = float(PROBE_SETTINGS["C"] if C is None else C)
    mean = x.mean(0)
    scale = x.std(0)
    scale[scale < 1e-12] = 1.0
    with _probe_threads():
        model = LogisticRegression(**{**PROBE_SETTINGS, "C": C}).fit((x - mean) / scale, t)
    return LinearProbe(mean, scale, model, C, cv)


def probe_subsample(strata, max_windows: int, seed: int) -> np.ndarray:
    """Sorted row indices of a stratified, seeded subsample of at most ``max_windows`` rows.

    ``strata`` (n,) holds each row's stratum code (the probes use class x fall). With ``max_windows`` 0 or
    ``n <= max_windows`` every row is kept (``arange(n)``: the fit is the full one). Otherwise each stratum
    keeps its share of ``max_windows`` (largest remainders, at least one row), drawn uniformly without
    replacement with ``rng(seed, "probe_subsample")``. Rows are subsampled, not trajectories: every
    trajectory keeps its windows' group id, so the probes' grouped CV still holds out whole trajectories.
    """
    strata = np.asarray(strata)
    n = strata.shape[0]
    if max_windows <= 0 or n <= max_windows:
        return np.arange(n)
    codes, inv = np.unique(strata, return_inverse=True)
    if codes.size > max_windows:
        raise MetricError(f"probe subsample: {codes.size} strata do not fit in {max_windows} windows")
    sizes = np.bincount(inv, minlength=codes.size)
    quota = sizes * (max_windows / n)
    take = np.maximum(np.floor(quota).astype(np.int64), 1)
    order = np.argsort(-(quota - np.floor(quota)), kind="stable")   # largest remainders first
    i = 0
    while take.sum() < max_windows:
        c = order[i % codes.size]
        if take[c] < sizes[c]:
            take[c] += 1
        i += 1
    while take.sum() > max_windows:                      # the at-least-one rule overshot: trim the largest
        take[np.argmax(take)] -= 1
    gen = rng(seed, "probe_subsample")
    picked = [gen.choice(np.flatnonzero(inv == c), int(take[c]), replace=False) for c in range(codes.size)]
    return np.sort(np.concatenate(picked))
