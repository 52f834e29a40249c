"""Trajectory-level train/val/test splits (docs/design.md §5; paper §4.1: 438 / 56 / 56 of 550).

- Trajectory-level: every trajectory (hence every window of it) is in exactly one split.
- Subject-disjoint where subjects are known: trajectories of one subject form one group that goes to
  one split; a trajectory with no subject (``""`` / NaN) is its own group.
- Stratified on ``fall`` and, when the column exists, ``head_contact`` (NaN = "unknown" stratum), so
  head-contact trajectories reach every split; the split can be recomputed once labels exist.
- Stable when a dataset is added: each dataset is split on its own with ``rng(seed, "split", dataset)``
  and its own targets, so adding URFD leaves Le2i's assignment unchanged.

Algorithm per dataset: per-split targets ``n * fraction`` overall and per stratum (a stratum with at
least as many trajectories as splits asks for at least one in each); groups are visited largest first
(ties in ``rng`` order) and each goes to the split whose squared, target-normalised deviation it
reduces most. When there are at least as many groups as splits, each split first gets one group (the
smallest ones, so the large ones can balance train). Deterministic given (index, fractions, seed).
"""
from __future__ import annotations

import numpy as np
import pandas as pd

from ..seeding import rng

SPLITS = ("train", "val", "test")


def _strata(df: pd.DataFrame) -> pd.Series:
    fall = df["fall"].astype(bool).map({True: "fall", False: "nofall"})
    if "head_contact" in df.columns:
        hc = df["head_contact"]
        hc_s = hc.map(lambda v: "hc?" if v is None or (isinstance(v, float) and np.isnan(v)) or pd.isna(v)
                      else ("hc1" if bool(v) else "hc0"))
        return fall + "|" + hc_s
    return fall


def _groups(df: pd.DataFrame, subject_disjoint: bool) -> pd.Series:
    if not subject_disjoint or "subject" not in df.columns:
        return df["traj_id"].astype(str)
    subj = df["subject"]
    known = subj.notna() & (subj.astype(str).str.strip() != "") & (subj.astype(str) != "nan")
    return pd.Series(np.where(known, "subject:" + subj.astype(str), "traj:" + df["traj_id"].astype(str)),
                     index=df.index)


def _split_one(df: pd.DataFrame, fractions, gen: np.random.Generator, subject_disjoint: bool) -> pd.Series:
    fr = np.asarray(fractions, dtype=float)
    fr = fr / fr.sum()
    strata = _strata(df)
    names = sorted(strata.unique())
    s_idx = strata.map({s: i for i, s in enumerate(names)}).to_numpy()
    groups = _groups(df, subject_disjoint)
    gnames = sorted(groups.unique())
    g_of = groups.map({g: i for i, g in enumerate(gnames)}).to_numpy()
    G, K, S = len(gnames), len(names), len(fr)
    counts = np.zeros((G, K))
    np.add.at(counts, (g_of, s_idx), 1.0)
    n_k = counts.sum(0)
    tgt_k = np.outer(fr, n_k)                                        # (S, K)
    tgt_k = np.where((n_k >= S)[None, :], np.maximum(tgt_k, 1.0), tgt_k)
    tgt = fr * len(df)                                               # (S,)
    cur_k = np.zeros((S, K))
    cur = np.zeros(S)
    assign = np.full(G, -1)
    sizes = counts.sum(1)
    order = gen.permutation(G)
    order = order[np.argsort(-sizes[order], kind="stable")]          # largest first, ties random

    def cost(ck, c):
        return (((ck - tgt_k) ** 2) / (tgt_k + 1.0)).sum() + (((c - tgt) ** 2) / (tgt + 1.0)).sum()

    queue = list(order)
    if G >= S and subject_disjoint and G < len(df):
        # subject groups: seed every split with one of the smallest groups (val/test first)
        smallest = list(order[::-1])
        for s in sorted(range(S), key=lambda s: fr[s]):
            if s == int(np.argmax(fr)):
                continue
            g = smallest.pop(0)
            assign[g] = s
            cur_k[s] += counts[g]
            cur[s] += sizes[g]
            queue.remove(g)
    for g in queue:
        best, best_c = 0, None
        for s in range(S):
            ck = cur_k.copy()
            ck[s] += counts[g]
            c = cur.copy()
            c[s] += sizes[g]
            v = cost(ck, c)
            if best_c is None or v < best_c - 1e-12:
                best, best_c = s, v
        assign[g] = best
        cur_k[best] += counts[g]
        cur[best] += sizes[g]
    return pd.Series(np.asarray(SPLITS)[assign[g_of]], index=df.index)


def assign_splits(index: pd.DataFrame, fractions=(438 / 550, 56 / 550, 56 / 550), seed: int = 0,
                  subject_disjoint: bool = True) -> pd.DataFrame:
    """A copy of ``index`` with its ``split`` column set to train / val / test (see the module docstring).

    ``fractions``: three positive numbers (train, val, test), normalised. ``index`` needs ``traj_id``,
    ``dataset``, ``fall``; uses ``subject`` and ``head_contact`` when present. ``subject_disjoint``:
    True (default: group by subject wherever subjects are known), False (trajectory-level only), or
    "auto" (group by subject only in datasets with at least 1 / min(fraction) subjects, e.g. 10 for
    56/550: with GMDCSA-24's 4 subjects a subject-disjoint split cannot come near 80/10/10).
    ``out.attrs["split_groups"]`` says which grouping each dataset got.
    """
    if len(fractions) != 3 or any(f <= 0 for f in fractions):
        raise ValueError(f"split fractions must be three positive numbers, got {fractions!r}")
    for col in ("traj_id", "dataset", "fall"):
        if col not in index.columns:
            raise ValueError(f"assign_splits: index has no {col!r} column")
    if index["traj_id"].duplicated().any():
        raise ValueError("assign_splits: duplicate traj_id in the index")
    if subject_disjoint not in (True, False, "auto"):
        raise ValueError(f"subject_disjoint must be True, False or 'auto', got {subject_disjoint!r}")
    out = index.copy()
    out["split"] = ""
    modes = {}
    for ds in sorted(out["dataset"].astype(str).unique()):
        part = out[out["dataset"].astype(str) == ds]
        part = part.sort_values("traj_id", kind="stable")           # order-independent result
        use_subj = bool(subject_disjoint)
        if subject_disjoint == "auto":
            g = _groups(part, True)
            n_subj = g[g.str.startswith("subject:")].nunique()
            use_subj = n_subj >= int(np.ceil(1.0 / (min(fractions) / sum(fractions)) - 1e-9))
        modes[ds] = "subject" if use_subj else "trajectory"
        out.loc[part.index, "split"] = _split_one(part, fractions, rng(seed, "split", ds), use_subj)
    out.attrs["split_groups"] = modes
    return out


def split_summary(index: pd.DataFrame) -> pd.DataFrame:
    """Counts per dataset × split (and fall), for reports and tests."""
    t = index.groupby(["dataset", "split"]).agg(n=("traj_id", "size"), fall=("fall", "sum")).reset_index()
    return t
