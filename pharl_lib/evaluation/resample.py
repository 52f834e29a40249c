"""The bootstrap's fast path (paper §4.2 intervals): the seven metrics of a resampled split, without copying it.

A trajectory bootstrap draws a split's trajectories with replacement. :func:`fast_metrics` computes the
seven metrics of one materialised resample with less overhead than :func:`.metrics.split_metrics`;
:class:`ResampleMetrics` computes them from per-window multiplicities instead (a window counts as often as
its trajectory was drawn), in O(n) per resample from tie groups sorted once. Both return NaN where a
metric is undefined and agree with the definitions of :mod:`.metrics` (``tests/test_compare.py``,
``tests/test_metrics.py``). :func:`percentile_ci` turns the resampled values into an interval. Used by
``protocol.evaluate`` and ``compare.py``.
"""
from __future__ import annotations

import numpy as np

from .metrics import METRICS, as_labels


def _auc(t: np.ndarray, s: np.ndarray) -> float:
    """ROC-AUC as the Mann-Whitney U of average ranks (= scikit-learn's, ties included); NaN if one class."""
    n1 = int(t.sum())
    n0 = t.size - n1
    if n1 == 0 or n0 == 0:
        return np.nan
    from scipy.stats import rankdata   # scipy.stats costs ~0.6 s to import: only scoring pays it

    return float((rankdata(s)[t].sum() - n1 * (n1 + 1) / 2) / (n1 * n0))


def _ap(t: np.ndarray, s: np.ndarray) -> float:
    """Average precision, sum over distinct thresholds of (R_n - R_{n-1}) P_n (scikit-learn's definition)."""
    if not t.any() or t.all():
        return np.nan
    order = np.argsort(-s, kind="mergesort")
    ss, ts = s[order], t[order]
    last = np.r_[np.flatnonzero(np.diff(ss) != 0), ss.size - 1]          # last row of each distinct score
    tp = np.cumsum(ts)[last]
    fp = np.cumsum(~ts)[last]
    rec = tp / tp[-1]
    return float(np.sum(np.diff(np.r_[0.0, rec]) * tp / (tp + fp)))


def _poa(s: np.ndarray, y: np.ndarray) -> float:
    """Macro POA: mean over present class pairs a < b of P(s_a < s_b) + 0.5 P(tie)."""
    vals = []
    present = np.unique(y)
    for i, a in enumerate(present):
        for b in present[i + 1:]:
            m = (y == a) | (y == b)
            vals.append(_auc(y[m] == b, s[m]))
    return float(np.mean(vals)) if vals else np.nan


def fast_metrics(s, y, contact, fall_t, fall, pcr_fn) -> dict:
    """The seven metrics of one (resampled) split, NaN where undefined: the same values as
    :func:`.metrics.split_metrics`, without its per-call overhead (``tests/test_compare.py`` checks the
    two agree); the materialised reference of :class:`ResampleMetrics`."""
    from scipy.stats import kendalltau, rankdata

    out = dict.fromkeys(METRICS, np.nan)
    if np.unique(y).size >= 2:
        ry = rankdata(y)
        rs = rankdata(s)
        out["spearman_rho"] = float(np.corrcoef(rs, ry)[0, 1])
        out["kendall_tau"] = float(kendalltau(s, y).statistic)
        out["poa_macro"] = _poa(s, y)
        out["pcr"] = float(pcr_fn())
    t = y > 0
    if contact is not None:
        out["contact_ap"], out["contact_auc"] = _ap(t, contact), _auc(t, contact)
    if fall is not None:
        out["fall_auc"] = _auc(fall_t.astype(bool), fall)
    return out


def _tie_groups(x: np.ndarray) -> tuple[np.ndarray, int]:
    """Each element's group of equal values, numbered in ascending order of value, and the group count."""
    _, gid = np.unique(x, return_inverse=True)
    return gid.ravel(), int(gid.max()) + 1 if gid.size else 0


def _wauc(gid, n_groups, w_pos, w_neg) -> float:
    """Weighted Mann-Whitney AUC, P(pos > neg) + 0.5 P(tie), over tie groups of the score."""
    p = np.bincount(gid, w_pos, n_groups)
    q = np.bincount(gid, w_neg, n_groups)
    n1, n0 = p.sum(), q.sum()
    if n1 <= 0 or n0 <= 0:
        return np.nan
    below = np.cumsum(q) - q
    return float(np.dot(p, below + 0.5 * q) / (n1 * n0))


class ResampleMetrics:
    """The seven metrics of one split under per-window multiplicities, in O(n) per resample.

    A trajectory bootstrap draws trajectories with replacement; it is the same as giving every window its
    trajectory's draw count ``w``. ``self(w)`` returns what :func:`fast_metrics` returns on the
    materialised resample (``s[idx]``, ...), from tie groups sorted once: ranks, AUCs, POA, Kendall tau-b
    (with three classes its concordance is a sum of pairwise counts) and AP become weighted sums.
    ``tests/test_metrics.py`` checks both paths agree. ``pcr_blocks`` is
    :func:`.metrics.block_distance_sums`'s ``(S, count, bclass, bgroup)`` and ``groups`` the windows'
    trajectory codes (indices of ``np.unique``), so block multiplicities are ``w_traj[bgroup]``.
    """

    def __init__(self, s, y, contact, fall_t, fall, pcr_blocks):
        self.y = as_labels(y)
        self.gs, self.ns = _tie_groups(np.asarray(s, dtype=np.float64))
        self.s = np.asarray(s, dtype=np.float64)
        self.onehot = np.stack([self.y == c for c in range(3)]).astype(np.float64)        # (3, n)
        self.contact = None if contact is None else _tie_groups(np.asarray(contact, dtype=np.float64))
        self.fall = None if fall is None else _tie_groups(np.asarray(fall, dtype=np.float64))
        self.t_contact = (self.y > 0).astype(np.float64)
        self.t_fall = np.asarray(fall_t).astype(bool).astype(np.float64)
        S, count, bclass, self.bgroup = pcr_blocks
        self.count = np.asarray(count, dtype=np.float64)
        self.S = S
        self.class_blocks = [np.flatnonzero(bclass == c) for c in range(3)]
        self.S_cc = [S[np.ix_(b, b)] for b in self.class_blocks]

    def pcr(self, w_blocks) -> float:
        """PCR with block multiplicities, as :func:`.metrics.pcr_from_blocks` (class sub-blocks, no masks)."""
        w = np.asarray(w_blocks, dtype=np.float64)
        wc = w * self.count
        total_sum, total_n = float(w @ self.S @ w), float(wc.sum()) ** 2
        intra_sum = sum(float(w[b] @ Sc @ w[b]) for b, Sc in zip(self.class_blocks, self.S_cc))
        intra_n_all = sum(float(wc[b].sum()) ** 2 for b in self.class_blocks)
        inter_sum, inter_n = total_sum - intra_sum, total_n - intra_n_all
        intra_n = intra_n_all - float((w * w * self.count).sum())
        if inter_n <= 0 or intra_n <= 0 or intra_sum <= 0:
            return np.nan
        return (inter_sum / inter_n) / (intra_sum / intra_n)

    def _ranks(self, gid, n_groups, w):
        """Average rank of each element among the resample's copies (ties share their mean rank)."""
        W = np.bincount(gid, w, n_groups)
        return ((np.cumsum(W) - W) + (W + 1.0) / 2.0)[gid]

    def __call__(self, w, w_blocks) -> dict:
        w = np.asarray(w, dtype=np.float64)
        out = dict.fromkeys(METRICS, np.nan)
        wy = self.onehot * w                                                     # (3, n) class weights
        present = [c for c in range(3) if wy[c].sum() > 0]
        if len(present) >= 2:
            n = w.sum()
            rs = self._ranks(self.gs, self.ns, w)
            Wc = wy.sum(1)
            ry_c = np.cumsum(Wc) - Wc + (Wc + 1.0) / 2.0
            ry = ry_c[self.y]
            ms, my = (w @ rs) / n, (w @ ry) / n
            cov = w @ ((rs - ms) * (ry - my))
            vs, vy = w @ (rs - ms) ** 2, w @ (ry - my) ** 2
            out["spearman_rho"] = float(cov / np.sqrt(vs * vy)) if vs > 0 and vy > 0 else np.nan
            # per class: weight in each tie group of s, and the weight below it
            G = np.stack([np.bincount(self.gs, wy[c], self.ns) for c in range(3)])   # (3, n_groups)
            below = np.cumsum(G, axis=1) - G
            above = G.sum(1, keepdims=True) - below - G
            aucs, con_dis = [], 0.0
            for i, a in enumerate(present):
                for b in present[i + 1:]:
                    gt = float(G[b] @ below[a])          # pairs with s_b > s_a
                    lt = float(G[b] @ above[a])
                    eq = float(G[b] @ G[a])
                    aucs.append((gt + 0.5 * eq) / (Wc[a] * Wc[b]))
                    con_dis += gt - lt
            out["poa_macro"] = float(np.mean(aucs))
            tot = n * (n - 1) / 2
            Ws = G.sum(0)
            x_ties = float((Ws * (Ws - 1) / 2).sum())
            y_ties = float((Wc * (Wc - 1) / 2).sum())
            den = (tot - x_ties) * (tot - y_ties)
            out["kendall_tau"] = float(con_dis / np.sqrt(den)) if den > 0 else np.nan
            out["pcr"] = float(self.pcr(w_blocks))
        if self.contact is not None:
            gid, ng = self.contact
            pos, neg = w * self.t_contact, w * (1.0 - self.t_contact)
            out["contact_auc"] = _wauc(gid, ng, pos, neg)
            p = np.bincount(gid, pos, ng)[::-1]              # descending thresholds
            q = np.bincount(gid, neg, ng)[::-1]
            keep = (p + q) > 0
            tp, fp = np.cumsum(p[keep]), np.cumsum(q[keep])
            if tp.size and tp[-1] > 0 and fp[-1] > 0:
                rec = tp / tp[-1]
                out["contact_ap"] = float(np.sum(np.diff(np.r_[0.0, rec]) * tp / (tp + fp)))
        if self.fall is not None:
            gid, ng = self.fall
            out["fall_auc"] = _wauc(gid, ng, w * self.t_fall, w * (1.0 - self.t_fall))
        return out

    def class_means(self, w) -> np.ndarray:
        """Mean severity score per class on the resample (NaN for an absent class)."""
        wy = self.onehot * np.asarray(w, dtype=np.float64)
        n = wy.sum(1)
        with np.errstate(invalid="ignore", divide="ignore"):
            return np.where(n > 0, (wy @ self.s) / n, np.nan)


def percentile_ci(values, level: float = 0.95) -> dict:
    """Percentile interval of the finite ``values`` (NaN bounds when there are none)."""
    v = np.asarray(values, dtype=np.float64)
    v = v[np.isfinite(v)]
    if v.size == 0:
        return {"lo": float("nan"), "hi": float("nan"), "n_valid": 0}
    q = 100 * (1 - level) / 2
    lo, hi = np.percentile(v, [q, 100 - q])
    return {"lo": float(lo), "hi": float(hi), "n_valid": int(v.size)}
