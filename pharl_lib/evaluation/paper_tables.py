"""The paper's own Tables 2 and 3, for display beside this artifact's tables, always labelled as the
paper's (they are its published numbers on the four real datasets, not results of this code)."""
from __future__ import annotations

import numpy as np
import pandas as pd

from .metrics import METRICS

# Table 2 (performance comparison), in METRICS order:
# spearman_rho, poa_macro, contact_ap, contact_auc, fall_auc, pcr, kendall_tau
_TABLE2 = {
    "vanilla": (0.2232, 0.6221, 0.4992, 0.7056, 0.7736, 1.0082, 0.1768),
    "hnm": (0.2454, 0.6234, 0.5979, 0.7762, 0.8081, 1.0032, 0.1951),
    "bt": (0.2405, 0.6190, 0.5979, 0.7688, 0.8289, 1.0055, 0.1911),
    "simsiam": (0.0396, 0.5199, 0.3792, 0.5819, 0.5667, 1.0390, 0.0315),
    "cd": (0.2189, 0.6255, 0.5429, 0.7476, 0.8302, 1.0076, 0.1736),
    "mgc": (0.2754, 0.6382, 0.6452, 0.7987, 0.8405, 1.0046, 0.2189),
    "pharl": (0.4800, 0.7983, 0.6484, 0.8223, 0.8996, 1.0126, 0.3850),
}

# Table 3 (ablations), one row per variant (the paper marks denoising, multi-class, window, continuation)
_TABLE3 = {
    "no denoising": (0.3716, 0.7199, 0.5516, 0.7747, 0.8701, 0.9873, 0.2974),
    "binary grouping": (0.4282, 0.7685, 0.6523, 0.8249, 0.8745, 1.0070, 0.3413),
    "continuation only": (0.4708, 0.7850, 0.6085, 0.8146, 0.9088, 1.0180, 0.3774),
    "window only": (0.3756, 0.7272, 0.7051, 0.8339, 0.8960, 1.0179, 0.2990),
    "full PHARL": (0.4800, 0.7983, 0.6484, 0.8223, 0.8996, 1.0126, 0.3850),
}


def _frame(table: dict, key: str = "method") -> pd.DataFrame:
    return pd.DataFrame([{key: m, **dict(zip(METRICS, v))} for m, v in table.items()])


def paper_table2() -> pd.DataFrame:
    """The paper's Table 2: seven methods x seven metrics (four real datasets, no intervals published)."""
    return _frame(_TABLE2)


def paper_table3() -> pd.DataFrame:
    """The paper's Table 3: the four ablations and full PHARL."""
    return _frame(_TABLE3, "variant")


# the method each Table 3 row trains (pharl_lib/learning/train.py registers them)
TABLE3_METHODS = {"no denoising": "pharl-trajectory", "binary grouping": "pharl-binary",
                  "continuation only": "pharl-continuation", "window only": "pharl-window", "full PHARL": "pharl"}


def paper_deltas(table: pd.DataFrame, key: str, reference: str) -> pd.DataFrame:
    """The paper's row − ``reference`` row per metric, long: (``key``, metric, paper_delta)."""
    t = table.set_index(key)
    d = t.drop(index=reference) - t.loc[reference]
    return d.reset_index().melt(id_vars=key, var_name="metric", value_name="paper_delta")


def direction_check(ours: pd.DataFrame, paper: pd.DataFrame, key: str) -> pd.DataFrame:
    """Does the paper's direction hold here? ``ours`` has (``key``, metric, delta, lo, hi) with a 95 %
    interval, ``paper`` is :func:`paper_deltas`. ``verdict``: "holds" (our interval excludes 0 on the
    paper's side), "reversed" (it excludes 0 on the other side), or "undecided" (it covers 0)."""
    m = ours.merge(paper, on=[key, "metric"], how="inner")
    sign = np.sign(m.paper_delta)
    m["verdict"] = np.select([(sign * m.lo > 0) & (sign * m.hi > 0), (sign * m.lo < 0) & (sign * m.hi < 0)],
                             ["holds", "reversed"], "undecided")
    return m
