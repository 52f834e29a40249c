"""The evaluation protocol (paper §4.2): how the metric functions of :mod:`.metrics` are applied to a run.

:func:`evaluate` fits the severity axis and the two probes on the train split, scores one test split with
all seven metrics, bootstraps its trajectories for intervals (:mod:`.resample`), and adds category means and k-NN
consistency; :func:`metrics_row` and :func:`knn_by_split` shape its results; :func:`probe_sensitivity`
shows how much the probe AUCs move with the probe's settings. The metric definitions are in
:mod:`.metrics`' docstring.
"""
from __future__ import annotations

from typing import Mapping

import numpy as np
import pandas as pd

from ..outcomes import CLASS_NAMES
from ..seeding import rng
from .metrics import (METRIC_LABELS, METRICS, MetricError, as_bool, as_labels, block_distance_sums, category_means,
                      knn_consistency, need_two_classes, pcr_from_blocks, poa_macro_sampled, poa_pairwise, roc_auc,
                      severity_axis, severity_scores, split_metrics)
from .probes import PROBE_CS, PROBE_FOLDS, PROBE_SETTINGS, fit_linear_probe, probe_subsample
from .resample import ResampleMetrics, percentile_ci


def _cfg(cfg_eval, name, default):
    if hasattr(cfg_eval, "evaluation"):  # a whole Config was passed
        cfg_eval = cfg_eval.evaluation
    if cfg_eval is None:
        return default
    if isinstance(cfg_eval, Mapping):
        return cfg_eval.get(name, default)
    return getattr(cfg_eval, name, default)


def evaluate(emb, windows_df: pd.DataFrame, label_col: str = "union", cfg_eval=None, seed: int | None = None,
             *, train_split: str = "train", test_split: str = "test", group_col: str = "traj_id",
             fall_col: str = "fall", strict: bool = True, knn: bool = True, probes: dict | None = None,
             probe_C: float | None = None) -> dict:
    """All seven §4.2 metrics on ``test_split`` (+ bootstrap CIs), category means, k-NN consistency, counts.

    ``emb`` row i is ``windows_df`` row i. The axis is fitted on the whole ``train_split``; the probes on at
    most ``probe_max_windows`` of its windows (:func:`~.probes.probe_subsample`, strata ``label_col`` class x
    ``fall_col``, seeded by ``seed``; the whole split when it is smaller or the cap is 0; probes already in
    ``probes`` are reused as they are). ``cfg_eval`` is an :class:`~pharl_lib.config.EvalConfig`, a whole
    ``Config`` or a mapping, giving ``bootstrap``, ``poa_pairs``, ``knn_k``, ``probe_max_windows`` and ``seed``
    (used when ``seed`` is None). With ``strict`` (default) an empty
    or single-class split, or any undefined metric, raises :class:`MetricError`; with ``strict=False`` the
    undefined metrics are NaN and their reasons are listed under ``"undefined"``.

    Returns a JSON-serialisable dict: ``metrics`` (the seven, Table 2 order), ``poa_macro_sampled``,
    ``poa_pairs`` (exact, per class pair), ``ci`` ({metric: {lo, hi, n_valid}}; the sampled POA is not
    bootstrapped), ``category_means`` ({class: {mean, lo, hi, n}}), ``knn``, ``counts``, ``scores``
    (test ``s``, labels, traj ids, for plots), ``axis``, ``settings``.
    """
    z = np.asarray(emb, dtype=np.float64)
    if z.ndim != 2 or z.shape[0] != len(windows_df):
        raise MetricError(f"embeddings {z.shape} do not match {len(windows_df)} windows")
    for col in ("split", group_col, label_col, fall_col):
        if col not in windows_df.columns:
            raise MetricError(f"windows table has no column '{col}'")
    if not np.all(np.isfinite(z)):
        raise MetricError("embeddings contain NaN or inf")
    seed = int(_cfg(cfg_eval, "seed", 0) if seed is None else seed)
    n_boot = int(_cfg(cfg_eval, "bootstrap", 1000))
    n_pairs = int(_cfg(cfg_eval, "poa_pairs", 100000))
    knn_k = int(_cfg(cfg_eval, "knn_k", 10))
    probe_max = int(_cfg(cfg_eval, "probe_max_windows", 1500))

    split = windows_df["split"].astype(str).to_numpy()
    try:
        y_all = as_labels(windows_df[label_col].to_numpy())
    except MetricError as e:
        raise MetricError(f"column '{label_col}': {e}") from None
    fall_all = as_bool(windows_df[fall_col], fall_col)
    tr, te = split == train_split, split == test_split
    for name, m in ((train_split, tr), (test_split, te)):
        if not m.any():
            raise MetricError(f"split '{name}' is empty (no windows)")
    if np.unique(y_all[te]).size < 2:
        raise MetricError(f"split '{test_split}' has a single class "
                          f"({CLASS_NAMES[int(y_all[te][0])]}) in '{label_col}'; the metrics are undefined")
    if strict:
        need_two_classes(y_all[tr], f"split '{train_split}' ({label_col})")

    undefined: dict[str, str] = {}
    axis = severity_axis(z[tr], y_all[tr])  # needs Supported and Head in train: always strict
    s = severity_scores(z[te], axis)
    y = y_all[te]
    groups = windows_df[group_col].astype(str).to_numpy()[te]

    probes = {} if probes is None else probes          # fitted probes are reused by later calls
    tr_rows = np.flatnonzero(tr)
    fit_rows = tr_rows[probe_subsample(y_all[tr] * 2 + fall_all[tr], probe_max, seed)]
    fit_groups = windows_df[group_col].astype(str).to_numpy()[fit_rows]

    def probe_scores(target, what, key):
        try:
            if key not in probes:
                probes[key] = fit_linear_probe(z[fit_rows], target[fit_rows], what, groups=fit_groups, C=probe_C)
            return probes[key].scores(z[te])
        except MetricError as e:
            if strict:
                raise
            undefined[what] = str(e)
            return None

    contact_scores = probe_scores((y_all > 0).astype(np.int64), "Binary Contact probe", ("contact", label_col))
    fall_scores = probe_scores(fall_all, "Fall Detection probe", ("fall", fall_col))
    fall_t = fall_all[te]

    S, count, bclass, bgroup = block_distance_sums(z[te], y, groups)

    def metrics_on(s_, y_, cs_, ft_, fs_, w_blocks):
        def pcr_fn():
            return pcr_from_blocks(S, count, bclass, w_blocks)
        out = split_metrics(s_, y_, cs_, ft_, fs_, pcr_fn)
        for key, val in (("contact_ap", cs_), ("contact_auc", cs_), ("fall_auc", fs_)):
            if val is None:
                out[key] = MetricError("probe could not be fitted")
        return out

    point = metrics_on(s, y, contact_scores, fall_t, fall_scores, None)
    metrics = {}
    for name in METRICS:
        v = point[name]
        if isinstance(v, MetricError):
            if strict:
                raise MetricError(f"{METRIC_LABELS[name]}: {v}")
            undefined.setdefault(name, str(v))
            v = float("nan")
        metrics[name] = float(v)

    poa_pairs_exact = {f"{CLASS_NAMES[a]}<{CLASS_NAMES[b]}": v for (a, b), v in poa_pairwise(s, y).items()}
    poa_sampled = poa_macro_sampled(s, y, n_pairs, rng(seed, "poa"))

    # Bootstrap over test trajectories: indices of each trajectory's windows; the axis/probes stay fixed.
    traj_codes, traj_of = np.unique(groups, return_inverse=True)
    block_traj = bgroup  # both index np.unique(groups)
    gen = rng(seed, "bootstrap")
    boot = {name: np.full(n_boot, np.nan) for name in METRICS}
    boot_means = np.full((n_boot, 3), np.nan)
    # resamples as window multiplicities (ResampleMetrics: the same values as on the copied windows)
    fastw = ResampleMetrics(s, y, contact_scores, fall_t, fall_scores, (S, count, bclass, bgroup))
    for r in range(n_boot):
        pick = gen.integers(0, traj_codes.size, traj_codes.size)
        mult = np.bincount(pick, minlength=traj_codes.size).astype(np.float64)
        vals = fastw(mult[traj_of], mult[block_traj])
        for name in METRICS:
            boot[name][r] = vals[name]                       # NaN where undefined on this resample
        boot_means[r] = fastw.class_means(mult[traj_of])
    ci = {name: percentile_ci(boot[name]) for name in METRICS}

    cm = category_means(s, y)
    for c in range(3):
        if CLASS_NAMES[c] in cm:
            cm[CLASS_NAMES[c]].update({k: v for k, v in percentile_ci(boot_means[:, c]).items() if k != "n_valid"})

    def class_counts(mask):
        return {CLASS_NAMES[c]: int((y_all[mask] == c).sum()) for c in range(3)}

    counts = {
        split_name: {"windows": int(m.sum()), "trajectories": int(np.unique(windows_df[group_col][m]).size),
                     "classes": class_counts(m), "fall_windows": int(fall_all[m].sum())}
        for split_name, m in ((name, split == name)
                              for name in dict.fromkeys([train_split, test_split, *sorted(set(split))]))
    }
    result = {
        "label_col": label_col, "test_split": test_split, "seed": seed,
        "metrics": metrics,
        "poa_macro_sampled": poa_sampled,
        "poa_pairs": poa_pairs_exact,
        "ci": ci,
        "category_means": cm,
        "counts": counts,
        "axis": axis.tolist(),
        "scores": {"s": s.tolist(), "y": y.tolist(), "traj_id": groups.tolist(),
                   "contact": None if contact_scores is None else contact_scores.tolist(),
                   "fall": None if fall_scores is None else fall_scores.tolist(),
                   "fall_t": fall_t.astype(int).tolist()},
        "settings": {"bootstrap": n_boot, "poa_pairs": n_pairs, "knn_k": knn_k, "ci_level": 0.95,
                     "probe": {**PROBE_SETTINGS, "C": None, "Cs": list(PROBE_CS), "folds": PROBE_FOLDS,
                               "fixed_C": probe_C, "max_windows": probe_max, "fit_windows": int(fit_rows.size),
                               **{f"{k[0]}_C": p.C for k, p in probes.items()},
                               **{f"{k[0]}_cv_auc": p.cv_auc for k, p in probes.items()}}},
        "undefined": undefined,
    }
    if knn:
        result["knn"] = knn_consistency(z[te], y, groups, k=knn_k, seed=seed)
    return result


def metrics_row(result: dict, method: str | None = None, with_ci: bool = False) -> dict:
    """One flat table row from :func:`evaluate`'s result (the seven metrics, optionally ``_lo``/``_hi``)."""
    row = {"method": method} if method is not None else {}
    for name in METRICS:
        row[name] = result["metrics"][name]
        if with_ci:
            row[f"{name}_lo"] = result["ci"][name]["lo"]
            row[f"{name}_hi"] = result["ci"][name]["hi"]
    return row


def knn_by_split(emb, windows_df: pd.DataFrame, label_col: str = "union", k: int = 10, seed: int = 0,
                 splits=("train", "val", "test"), group_col: str = "traj_id") -> dict:
    """:func:`knn_consistency` within each split ("for each split", §4.6); splits that are empty or have a
    single class are left out."""
    z = np.asarray(emb, dtype=np.float64)
    y = as_labels(windows_df[label_col].to_numpy())
    split = windows_df["split"].astype(str).to_numpy()
    groups = windows_df[group_col].astype(str).to_numpy()
    out = {}
    for name in splits:
        m = split == name
        if np.unique(y[m]).size >= 2:
            out[name] = knn_consistency(z[m], y[m], groups[m], k=k, seed=seed)
    return out



def probe_sensitivity(emb, windows_df: pd.DataFrame, label_col: str = "union", test_split: str = "test",
                      train_split: str = "train", Cs=PROBE_CS, group_col: str = "traj_id",
                      fall_col: str = "fall") -> pd.DataFrame:
    """How much the contact and fall AUCs move with the probe's settings, on one set of embeddings.

    Rows: every fixed C on standardised features, the project's protocol (C by grouped CV), and a plain
    logistic regression on the raw embeddings (C = 1, no standardisation). Columns: ``setting``, ``C``,
    ``contact_auc``, ``fall_auc`` on ``test_split``.
    """
    from sklearn.linear_model import LogisticRegression

    z = np.asarray(emb, dtype=np.float64)
    split = windows_df["split"].astype(str).to_numpy()
    tr, te = split == train_split, split == test_split
    y = as_labels(windows_df[label_col].to_numpy())
    fall = as_bool(windows_df[fall_col], fall_col).astype(np.int64)
    groups = windows_df[group_col].astype(str).to_numpy()[tr]
    targets = {"contact_auc": (y > 0).astype(np.int64), "fall_auc": fall}
    rows = []
    for C in [*Cs, None]:
        row = {"setting": "standardised, C by grouped CV" if C is None else "standardised", "C": C}
        for name, t in targets.items():
            p = fit_linear_probe(z[tr], t[tr], name, groups=groups if C is None else None, C=C)
            row[name] = roc_auc(t[te], p.scores(z[te]))
            if C is None:
                row[f"{name.split('_')[0]}_C"] = p.C
        rows.append(row)
    raw = {"setting": "raw features, C = 1", "C": 1.0}
    for name, t in targets.items():
        m = LogisticRegression(**PROBE_SETTINGS).fit(z[tr], t[tr])
        raw[name] = roc_auc(t[te], m.decision_function(z[te]))
    rows.append(raw)
    return pd.DataFrame(rows)
