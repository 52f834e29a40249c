"""Ground-truth outcome statistics of SimFall (notebook 01): per-trajectory outcomes and Table 1 rows.

A trajectory's outcome follows the paper's hierarchy over its ground-truth contact records (Eq. 2):
Head if any head contact carries impulse, else Trunk if any trunk contact does, else Supported.
Impact speeds are the records' approach speeds at contact onset.
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd

from .. import paths
from ..outcomes import CLASS_NAMES
from ..physics.contacts import outcome_class


def outcome_of(records: list[dict], threshold: float = 0.0) -> int:
    """0 Supported / 1 Trunk / 2 Head from contact records (whole-interval impulse above ``threshold``)."""
    return outcome_class(records, threshold, key="impulse")


def _max(records, group, key, body=None):
    vals = [float(r[key]) for r in records if r["group"] == group and (body is None or r["body"] == body)]
    return max(vals) if vals else np.nan


def record_outcome(records: list[dict]) -> dict:
    """One trajectory's outcome class index and impact figures from its ground-truth records (the
    in-window ones; continuation records, if any, are ignored)."""
    recs = [r for r in records if r.get("source", "window") == "window"]
    return {"class": outcome_of(recs),
            "head_speed": _max(recs, "head", "approach_speed"),
            "pelvis_speed": _max(recs, "trunk", "approach_speed", body="pelvis"),
            "trunk_speed": _max(recs, "trunk", "approach_speed"),
            "head_impact_impulse": _max(recs, "head", "impact_impulse"),
            "trunk_impact_impulse": _max(recs, "trunk", "impact_impulse")}


def trajectory_outcomes(index: pd.DataFrame, contacts_dir: Path | str) -> pd.DataFrame:
    """One row per SimFall trajectory: scenario fields, outcome class, head / pelvis impact speed and
    impulses, from ``contacts/<traj_id>.json``."""
    rows = []
    for row in index[index.dataset == "simfall"].itertuples(index=False):
        path = Path(contacts_dir) / f"{row.traj_id}.json"
        if not path.exists():
            continue
        out = record_outcome(paths.read_json(path)["records"])
        meta = json.loads(row.meta) if isinstance(row.meta, str) else {}
        rows.append({
            "traj_id": row.traj_id, "domain": meta.get("domain"), "kind": meta.get("kind"),
            "activity": meta.get("activity"), "direction": meta.get("direction"),
            "initiation": meta.get("initiation"), "response": meta.get("response"), "fall": bool(row.fall),
            "outcome": CLASS_NAMES[out.pop("class")], **out,
        })
    return pd.DataFrame(rows)


def table1_by_domain(index: pd.DataFrame) -> pd.DataFrame:
    """The paper's Table 1 format (Total / Fall / No-fall): SimFall per domain, each real dataset, total."""
    def domain(row):
        if row.dataset != "simfall":
            return row.dataset
        meta = json.loads(row.meta) if isinstance(row.meta, str) else {}
        return f"SimFall {meta.get('domain', '?')}-like"

    names = [domain(r) for r in index.itertuples(index=False)]
    g = index.assign(name=names).groupby("name", sort=True)["fall"]
    t = pd.DataFrame({"Total": g.size(), "Fall": g.sum().astype(int)})
    t["No-fall"] = t["Total"] - t["Fall"]
    t = t.reset_index().rename(columns={"name": "Dataset"})
    t.loc[len(t)] = ["Total", int(t["Total"].sum()), int(t["Fall"].sum()), int(t["No-fall"].sum())]
    return t


def outcome_summary(outcomes: pd.DataFrame) -> pd.DataFrame:
    """Share of outcome classes over the falls, per domain and overall (rows), in percent."""
    falls = outcomes[outcomes.fall]
    parts = [falls.assign(domain="all")] + [falls]
    t = pd.concat(parts).groupby("domain")["outcome"].value_counts(normalize=True).unstack(fill_value=0.0)
    t = (100 * t.reindex(columns=list(CLASS_NAMES), fill_value=0.0)).round(1)
    t["n falls"] = pd.concat(parts).groupby("domain").size()
    return t


def speed_quantiles(outcomes: pd.DataFrame, q=(0.1, 0.25, 0.5, 0.75, 0.9)) -> pd.DataFrame:
    """Quantiles of head and pelvis impact speeds (m/s) over the falls that had such a contact."""
    falls = outcomes[outcomes.fall]
    out = {}
    for col in ("head_speed", "pelvis_speed"):
        v = falls[col].dropna()
        out[col] = {**{f"q{int(100 * p)}": float(np.quantile(v, p)) if len(v) else np.nan for p in q},
                    "n": int(len(v)), "share in 1-5 m/s": float(((v >= 1) & (v <= 5)).mean()) if len(v) else np.nan}
    return pd.DataFrame(out).T
