"""Post-hoc evaluation of an embedding against physics-derived outcomes (paper §4.2, §4.6).

Inputs are window embeddings ``emb`` (N, D) and a ``windows.csv`` frame with the columns ``split``,
``traj_id``, ``fall`` and a label column (one of the label modes) in {0 Supported, 1 Trunk, 2 Head}.

How each metric reads the paper (§4.2, Eq. 8):

* **Severity axis** ``v = (mu_Head - mu_Supported) / ||mu_Head - mu_Supported||`` with the class centroids
  taken over the *train-split* windows; the projection score is ``s_i = z_i . v`` (no re-centring, no
  re-normalisation of ``z``). The axis is fitted once and held fixed for the test split and the bootstrap.
* **Spearman rho**: Pearson correlation of the (average-tie) ranks of ``s`` and of the ordinal labels,
  test windows (``scipy.stats.spearmanr``).
* **Kendall tau**: tau-b between ``s`` and the labels (ties in both handled; ``scipy.stats.kendalltau``).
* **POA (macro)**: for each class pair a < b present in the split, the fraction of cross-class instance
  pairs (i in a, j in b) ordered correctly, ``s_i < s_j``, ties counted 0.5; macro = mean over those pairs
  of classes. ``poa_macro`` is the exact value over *all* cross-class pairs (a Mann-Whitney U from
  mid-ranks, O(n log n)); ``poa_macro_sampled`` is the paper's sampled estimate (``poa_pairs`` pairs in all,
  split evenly over the class pairs, i and j drawn uniformly with replacement from their classes).
* **Binary Contact AP / AUC**: a logistic-regression linear probe (:mod:`.probes`) on standardised train
  embeddings for contact (Trunk or Head) vs Supported, scored on test windows (decision function), AP and ROC-AUC.
* **Fall Detection AUC**: the same probe recipe on the window's trajectory-level ``fall`` flag.
* **PCR** (Physics Consistency Ratio), "ratio of inter-class to intra-class embedding distances defined by
  y_phys": ``PCR = mean_{i != j, y_i != y_j} ||z_i - z_j|| / mean_{i != j, y_i = y_j} ||z_i - z_j||`` over
  the test windows, Euclidean distance, all unordered pairs pooled (not averaged per class). PCR > 1 means
  windows of different outcome categories lie further apart than windows of the same category.
* **Bootstrap CIs**: test trajectories resampled with replacement (``bootstrap`` times), every metric
  recomputed on the resampled windows (a trajectory drawn twice contributes its windows twice; for PCR
  two copies of the same window are not counted as a zero-distance pair); the axis
  and both probes stay fixed; percentile 95% interval; resamples where a metric is undefined (e.g. a single
  class) are dropped for that metric and counted in ``n_valid`` (``protocol.evaluate``; the resampled
  metrics are computed by ``resample.py``).
* **Cross-video k-NN consistency** (§4.6): a class-balanced database (each class subsampled to the smallest
  class size), queries = all windows of the split, cosine similarity, neighbours from the query's own video
  (trajectory) excluded before taking up to the top k; neighbour-class counts summed per query class and
  row-normalised; the diagonal is the consistency.

Every random choice takes a generator from :func:`pharl_lib.seeding.rng`.
"""
from __future__ import annotations

import numpy as np
import pandas as pd

from ..errors import PharlError
from ..outcomes import CLASS_NAMES, HEAD, SUPPORTED, TRUNK  # noqa: F401  (TRUNK re-exported)
from ..seeding import rng

# The seven metrics in the paper's priority order (Table 2 column order).
METRICS = ("spearman_rho", "poa_macro", "contact_ap", "contact_auc", "fall_auc", "pcr", "kendall_tau")
METRIC_LABELS = {
    "spearman_rho": r"Spearman $\rho$",
    "poa_macro": "POA (Macro)",
    "poa_macro_sampled": "POA (Macro, sampled)",
    "contact_ap": "Binary Contact AP",
    "contact_auc": "Binary Contact AUC",
    "fall_auc": "Fall Detection AUC",
    "pcr": "PCR",
    "kendall_tau": r"Kendall $\tau$",
}


class MetricError(PharlError, ValueError):
    """A metric is undefined for this input (empty split, a single class, constant scores, ...)."""


# ----------------------------------------------------------------------------------------------- helpers

def as_labels(y) -> np.ndarray:
    y = np.asarray(y)
    if y.ndim != 1:
        raise MetricError(f"labels must be 1-D, got shape {y.shape}")
    if y.size and not np.all(np.isin(y, (0, 1, 2))):
        raise MetricError(f"labels must be in {{0, 1, 2}}, got {sorted(set(np.unique(y).tolist()))}")
    return y.astype(np.int64)


def need_two_classes(y: np.ndarray, what: str) -> np.ndarray:
    if y.size == 0:
        raise MetricError(f"{what}: empty split (no windows)")
    present = np.unique(y)
    if present.size < 2:
        raise MetricError(f"{what}: single-class split (only class {int(present[0])}); the metric is undefined")
    return present


def _scores_1d(s, n: int | None = None) -> np.ndarray:
    s = np.asarray(s, dtype=np.float64)
    if s.ndim != 1:
        raise MetricError(f"scores must be 1-D, got shape {s.shape}")
    if n is not None and s.shape[0] != n:
        raise MetricError(f"scores ({s.shape[0]}) and labels ({n}) differ in length")
    if not np.all(np.isfinite(s)):
        raise MetricError("scores contain NaN or inf")
    return s


# ----------------------------------------------------------------------------------------- severity axis

def severity_axis(emb_train, y_train) -> np.ndarray:
    """Unit vector from the train-split Supported centroid to the Head centroid (Eq. 8)."""
    z = np.asarray(emb_train, dtype=np.float64)
    y = as_labels(y_train)
    if z.ndim != 2 or z.shape[0] != y.shape[0]:
        raise MetricError(f"embeddings {z.shape} and labels {y.shape} do not match")
    for c in (SUPPORTED, HEAD):
        if not np.any(y == c):
            raise MetricError(f"severity axis: no {CLASS_NAMES[c]} windows in the train split")
    d = z[y == HEAD].mean(0) - z[y == SUPPORTED].mean(0)
    norm = np.linalg.norm(d)
    if not norm > 1e-12:
        raise MetricError("severity axis: Head and Supported centroids coincide")
    return d / norm


def severity_scores(emb, axis) -> np.ndarray:
    """Projection score ``s_i = z_i . v`` for every row of ``emb``."""
    return np.asarray(emb, dtype=np.float64) @ np.asarray(axis, dtype=np.float64)


def category_means(s, y) -> dict:
    """Mean projection score per class present (keyed by class name) and the class counts."""
    s, y = np.asarray(s, dtype=np.float64), as_labels(y)
    return {CLASS_NAMES[c]: {"mean": float(s[y == c].mean()), "n": int((y == c).sum())}
            for c in range(3) if np.any(y == c)}


# -------------------------------------------------------------------------------------- ordinal metrics

def spearman_rho(s, y) -> float:
    """Spearman's rank correlation between projection scores and ordinal labels."""
    y = as_labels(y)
    s = _scores_1d(s, y.size)
    need_two_classes(y, "Spearman rho")
    if np.ptp(s) == 0:
        raise MetricError("Spearman rho: scores are constant")
    from scipy import stats   # scipy.stats costs ~0.6 s to import: only scoring pays it

    return float(stats.spearmanr(s, y).statistic)


def kendall_tau_b(s, y) -> float:
    """Kendall's tau-b between projection scores and ordinal labels."""
    y = as_labels(y)
    s = _scores_1d(s, y.size)
    need_two_classes(y, "Kendall tau")
    if np.ptp(s) == 0:
        raise MetricError("Kendall tau: scores are constant")
    from scipy import stats

    return float(stats.kendalltau(s, y, variant="b").statistic)


def poa_pairwise(s, y) -> dict:
    """Exact pairwise ordering accuracy per class pair ``(a, b)``, a < b, both present.

    ``P(s_i < s_j) + 0.5 P(s_i = s_j)`` over all i in a, j in b, from the mid-ranks of the pooled pair of
    classes (Mann-Whitney U / (n_a n_b)), O(n log n).
    """
    y = as_labels(y)
    s = _scores_1d(s, y.size)
    present = need_two_classes(y, "POA")
    from scipy import stats

    out = {}
    for ia, a in enumerate(present):
        for b in present[ia + 1:]:
            sa, sb = s[y == a], s[y == b]
            ranks = stats.rankdata(np.concatenate([sa, sb]))  # mid-ranks: ties count 0.5
            nb = sb.size
            u_b = ranks[sa.size:].sum() - nb * (nb + 1) / 2.0  # pairs with s_a < s_b (+0.5 ties)
            out[(int(a), int(b))] = float(u_b / (sa.size * nb))
    return out


def poa_macro(s, y) -> float:
    """POA (macro): mean of :func:`poa_pairwise` over the class pairs present (exact, all pairs)."""
    return float(np.mean(list(poa_pairwise(s, y).values())))


def poa_macro_sampled(s, y, n_pairs: int, gen: np.random.Generator) -> float:
    """The paper's sampled POA: ``n_pairs`` random cross-class pairs, split evenly over the class pairs."""
    y = as_labels(y)
    s = _scores_1d(s, y.size)
    present = need_two_classes(y, "POA")
    class_pairs = [(a, b) for ia, a in enumerate(present) for b in present[ia + 1:]]
    per = max(1, int(n_pairs) // len(class_pairs))
    accs = []
    for a, b in class_pairs:
        sa, sb = s[y == a], s[y == b]
        i = gen.integers(0, sa.size, per)
        j = gen.integers(0, sb.size, per)
        accs.append(np.mean((sa[i] < sb[j]) + 0.5 * (sa[i] == sb[j])))
    return float(np.mean(accs))


# ------------------------------------------------------------------------------------- binary scores

def _binary_check(t, scores, what):
    t = np.asarray(t).astype(np.int64)
    scores = _scores_1d(scores, t.size)
    if t.size == 0:
        raise MetricError(f"{what}: empty split (no windows)")
    if np.unique(t).size < 2:
        raise MetricError(f"{what}: single-class split (only class {int(t[0])}); the metric is undefined")
    return t, scores


def roc_auc(t, scores, what: str = "AUC") -> float:
    from sklearn.metrics import roc_auc_score

    t, scores = _binary_check(t, scores, what)
    return float(roc_auc_score(t, scores))


def average_precision(t, scores, what: str = "AP") -> float:
    from sklearn.metrics import average_precision_score

    t, scores = _binary_check(t, scores, what)
    return float(average_precision_score(t, scores))


# ---------------------------------------------------------------------------------------------------- PCR

def block_distance_sums(emb, y, groups, chunk: int = 1024):
    """Sum of Euclidean distances between every pair of blocks (group, class), and block sizes.

    Returns ``S`` (B, B) with ``S[p, q] = sum_{i in p, j in q} ||z_i - z_j||``, ``count`` (B,), the block's
    class (B,) and group index (B,). Blocks with no windows are dropped.
    """
    z = np.asarray(emb, dtype=np.float64)
    y = as_labels(y)
    g_codes, g_idx = np.unique(np.asarray(groups), return_inverse=True)
    key = g_idx * 3 + y
    blocks, b_idx = np.unique(key, return_inverse=True)
    n, nb = z.shape[0], blocks.size
    onehot = np.zeros((n, nb))
    onehot[np.arange(n), b_idx] = 1.0
    sq = np.einsum("ij,ij->i", z, z)
    S = np.zeros((nb, nb))
    for a in range(0, n, chunk):  # distance chunk (c, n), reduced to (c, B) then (B, B)
        zc = z[a:a + chunk]
        d2 = sq[a:a + chunk, None] + sq[None, :] - 2.0 * zc @ z.T
        d = np.sqrt(np.maximum(d2, 0.0))
        d[np.arange(zc.shape[0]), np.arange(a, a + zc.shape[0])] = 0.0
        S += onehot[a:a + chunk].T @ (d @ onehot)
    return S, onehot.sum(0), blocks % 3, blocks // 3


def pcr_from_blocks(S, count, bclass, w=None) -> float:
    """PCR from block sums; ``w`` (B,) are per-block multiplicities (bootstrap), default 1."""
    w = np.ones_like(count) if w is None else np.asarray(w, dtype=np.float64)
    same = bclass[:, None] == bclass[None, :]
    ww = np.outer(w, w)
    wc = w * count
    n_pairs = np.outer(wc, wc)
    inter_sum, inter_n = (ww * S)[~same].sum(), n_pairs[~same].sum()
    intra_sum = (ww * S)[same].sum()
    # pairs of distinct original windows only, each weighted w_i w_j: copies of one window (a bootstrap
    # duplicate) are not paired with each other, which would add zero distances and bias PCR upwards
    intra_n = n_pairs[same].sum() - (w * w * count).sum()
    if inter_n <= 0:
        raise MetricError("PCR: single-class split; no inter-class pairs")
    if intra_n <= 0 or intra_sum <= 0:
        raise MetricError("PCR: no intra-class pairs with non-zero distance")
    return float((inter_sum / inter_n) / (intra_sum / intra_n))


def pcr(emb, y) -> float:
    """Physics Consistency Ratio: mean inter-class / mean intra-class Euclidean distance (all pairs)."""
    y = as_labels(y)
    need_two_classes(y, "PCR")
    S, count, bclass, _ = block_distance_sums(emb, y, np.zeros(y.size, dtype=np.int64))
    return pcr_from_blocks(S, count, bclass)


# ------------------------------------------------------------------------------------ k-NN neighbourhood

def knn_consistency(emb, y, groups, k: int = 10, seed: int = 0, chunk: int = 2048) -> dict:
    """Cross-video k-NN neighbourhood consistency (§4.6, paper Figure 4).

    Database: every class present subsampled (without replacement) to the smallest class size. Queries: all
    windows. Cosine similarity; database items from the query's own video (``groups``, e.g. ``traj_id``)
    are excluded, then up to the top ``k`` remaining are taken. ``matrix[a, b]`` = share of class-``b``
    neighbours among all neighbours retrieved for class-``a`` queries (row-normalised counts);
    ``diagonal`` = its diagonal per class name; ``mean_diagonal`` = their mean.
    """
    z = np.asarray(emb, dtype=np.float64)
    y = as_labels(y)
    groups = np.asarray(groups)
    present = need_two_classes(y, "k-NN consistency")
    gen = rng(seed, "knn")
    n_db = min(int((y == c).sum()) for c in present)
    db = np.sort(np.concatenate([gen.choice(np.flatnonzero(y == c), n_db, replace=False) for c in present]))
    zn = z / np.maximum(np.linalg.norm(z, axis=1, keepdims=True), 1e-12)
    counts = np.zeros((3, 3))
    n_short = 0
    kk = min(int(k), db.size)
    for a in range(0, z.shape[0], chunk):  # similarity chunk (c, n_db)
        sim = zn[a:a + chunk] @ zn[db].T
        sim[groups[a:a + chunk, None] == groups[db][None, :]] = -np.inf
        top = np.argsort(-sim, axis=1, kind="stable")[:, :kk]
        valid = np.isfinite(np.take_along_axis(sim, top, axis=1))
        n_short += int((valid.sum(1) < k).sum())
        qy = np.repeat(y[a:a + chunk], kk).reshape(-1, kk)
        np.add.at(counts, (qy[valid], y[db][top][valid]), 1.0)
    rows = counts.sum(1, keepdims=True)
    matrix = np.divide(counts, rows, out=np.full_like(counts, np.nan), where=rows > 0)
    diag = {CLASS_NAMES[c]: float(matrix[c, c]) for c in present}
    return {"matrix": matrix.tolist(), "diagonal": diag, "mean_diagonal": float(np.mean(list(diag.values()))),
            "k": int(k), "db_per_class": int(n_db), "n_queries": int(z.shape[0]),
            "queries_short_of_k": n_short, "classes": [CLASS_NAMES[c] for c in range(3)]}


# ------------------------------------------------------------------------------- one split, all metrics

def as_bool(values, col: str) -> np.ndarray:
    """0/1 from bools, numbers or the strings true/false/1/0 (a CSV round trip)."""
    v = pd.Series(values)
    if not (pd.api.types.is_bool_dtype(v) or pd.api.types.is_numeric_dtype(v)):  # object or string dtype
        m = v.astype(str).str.strip().str.lower().map({"true": 1, "false": 0, "1": 1, "0": 0, "1.0": 1, "0.0": 0})
        if m.isna().any():
            raise MetricError(f"column '{col}': not a boolean flag ({v[m.isna()].iloc[0]!r})")
        return m.to_numpy(dtype=np.int64)
    if v.isna().any():
        raise MetricError(f"column '{col}' has missing values")
    return v.astype(bool).to_numpy().astype(np.int64)


def split_metrics(s, y, contact_scores, fall_t, fall_scores, pcr_fn) -> dict:
    """The seven metrics on one (possibly resampled) test set; undefined ones raise MetricError."""
    out = {}
    calls = {
        "spearman_rho": lambda: spearman_rho(s, y),
        "poa_macro": lambda: poa_macro(s, y),
        "contact_ap": lambda: average_precision((y > 0).astype(int), contact_scores, "Binary Contact AP"),
        "contact_auc": lambda: roc_auc((y > 0).astype(int), contact_scores, "Binary Contact AUC"),
        "fall_auc": lambda: roc_auc(fall_t, fall_scores, "Fall Detection AUC"),
        "pcr": pcr_fn,
        "kendall_tau": lambda: kendall_tau_b(s, y),
    }
    for name in METRICS:
        try:
            out[name] = calls[name]()
        except MetricError as e:
            out[name] = e
    return out


def same_trajectory_nn_rate(emb, traj) -> float:
    """Share of windows whose nearest neighbour (cosine, itself excluded) comes from its own trajectory.

    A diagnostic of memorisation: near 1, the embedding mainly identifies trajectories (scene, actor),
    which the trajectory-contrastive loss rewards but the severity axis cannot use across videos.
    """
    z = np.asarray(emb, dtype=np.float64)
    z = z / np.maximum(np.linalg.norm(z, axis=1, keepdims=True), 1e-12)
    t = np.asarray(traj)
    if len(t) < 2:
        raise MetricError("need at least two windows")
    hits = 0
    for start in range(0, len(z), 1024):                     # (block, N) similarities, bounded memory
        s = z[start:start + 1024] @ z.T
        s[np.arange(len(s)), np.arange(start, start + len(s))] = -np.inf
        hits += int((t[s.argmax(axis=1)] == t[start:start + len(s)]).sum())
    return hits / len(z)

