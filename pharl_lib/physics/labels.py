"""Window labels from contact descriptors in the four label modes (paper §3.4, docs/design.md §8).

For every window ``W = [t0, t1)`` (frames on the video clock; seconds ``[start_s, end_s)``) the paper's three
steps are applied to the trajectory's contact descriptors (docs/design.md §7 records):

1. **Temporal alignment** - keep in-window records (``source == "window"``) whose interval ``[t_s, t_e)``
   overlaps the window: ``(t_s < t1) and (t_e > t0)`` in seconds.
2. **Boundary completion** - add the records of the continuation started at the window end: the
   continuation whose ``boundary_frame`` equals ``t1``, or the nearest simulated boundary (flagged).
3. **Reliability filtering** - keep records whose impulse is *strictly greater* than the threshold
   ``tau`` (the paper's 0.0 N·s keeps every positive impulse), then take the per-group maximum over the
   surviving records of both sources.

The label follows the hierarchy Head (2) > Trunk (1) > Supported (0); arm and leg contacts, no surviving
descriptor, and every window of a no-fall video give Supported.

Modes: ``union`` (steps 1-3, full PHARL), ``window`` (in-window only), ``continuation`` (continuation only),
``trajectory`` (every window inherits its trajectory's label: the filtered per-group maximum over all
in-window records of the whole trajectory).

**Head clearance** (optional, ``head_clearance``; off by default): a head record whose ``ref_head_z`` (the
input motion's lowest head height around the contact, set by ``simulate.annotate_head_clearance``) is above
the clearance is dropped before steps 1-3: the simulated head reached a floor the observed head stayed
above. Records without ``ref_head_z`` (or NaN: past the video's end) are kept.

Records carrying ``run`` (K perturbed simulations, ``simulate``) are labelled run by run and combined by
majority (ties: the nominal run's label when it is among the tied, else the more severe one).

Because "some record > tau" is the same as "the group's maximum > tau", labels are computed from a table of
per-window, per-mode, per-group maximum impulses (:func:`evidence_table`), which also makes threshold
calibration (:func:`calibrate_threshold`) a cheap vectorised search.
"""
from __future__ import annotations

from typing import Any, Iterable, Mapping

import numpy as np
import pandas as pd

from ..outcomes import CLASS_NAMES, CLASSES, GROUPS, HEAD, LABEL_GROUPS, SUPPORTED, TRUNK, outcome_of_groups
from ..outcomes import LABEL_MODES as MODES

LABEL_NAMES = dict(enumerate(CLASS_NAMES))
IMPULSE_KEYS = ("impulse", "impact_impulse")


# --------------------------------------------------------------------------------------------------------
# inputs
# --------------------------------------------------------------------------------------------------------
def _unpack(entry: Any) -> tuple[list[dict], dict, list]:
    """``contacts/<id>.json`` content (dict with records/meta/flags) or a bare list of records."""
    if entry is None:
        return [], {}, []
    if isinstance(entry, Mapping):
        return list(entry.get("records", [])), dict(entry.get("meta", {}) or {}), list(entry.get("flags", []) or [])
    return list(entry), {}, []


def _window_seconds(windows_df: pd.DataFrame, fps_by_traj: Mapping | None) -> tuple[np.ndarray, np.ndarray]:
    if "start_s" in windows_df and "end_s" in windows_df:
        return windows_df["start_s"].to_numpy(float), windows_df["end_s"].to_numpy(float)
    if "fps" in windows_df:
        fps = windows_df["fps"].to_numpy(float)
    elif fps_by_traj is not None:
        fps = windows_df["traj_id"].map(fps_by_traj).to_numpy(float)
    else:
        raise ValueError("windows need start_s/end_s columns, an fps column, or fps_by_traj")
    return windows_df["t0"].to_numpy(float) / fps, windows_df["t1"].to_numpy(float) / fps


def _fall_flags(windows_df: pd.DataFrame, fall_by_traj: Mapping | None) -> np.ndarray:
    if fall_by_traj is not None:
        col = windows_df["fall"] if "fall" in windows_df else pd.Series(False, index=windows_df.index)
        vals = [fall_by_traj.get(t, c) for t, c in zip(windows_df["traj_id"], col)]
    elif "fall" in windows_df:
        vals = windows_df["fall"]
    else:
        raise ValueError("fall status unknown: pass fall_by_traj or a 'fall' column")
    return np.array([_truthy(v) for v in vals], dtype=bool)


def _truthy(v) -> bool:
    if isinstance(v, str):
        return v.strip().lower() in ("1", "true", "yes")
    try:
        return bool(v) and v == v
    except Exception:  # pragma: no cover - exotic values
        return False


def _as_thresholds(threshold) -> dict[str, float]:
    """A global float or a per-group mapping -> thresholds for the label groups (missing group: 0.0)."""
    if isinstance(threshold, Mapping):
        out = {g: float(threshold.get(g, 0.0)) for g in LABEL_GROUPS}
    else:
        out = {g: float(threshold) for g in LABEL_GROUPS}
    for g, v in out.items():
        if not np.isfinite(v) or v < 0:
            raise ValueError(f"impulse threshold for {g!r} must be finite and >= 0, got {v!r}")
    return out


# --------------------------------------------------------------------------------------------------------
# evidence: per window, per mode, per group maximum impulse (-inf where there is none)
# --------------------------------------------------------------------------------------------------------
def _clear_of_floor(r: dict, head_clearance: float | None) -> bool:
    """True for a head record the input motion contradicts: its head stayed above ``head_clearance``."""
    if not head_clearance or r.get("group") != "head":
        return False
    z = r.get("ref_head_z")
    return z is not None and z == z and float(z) > float(head_clearance)


def _group_max(recs: Iterable[dict], impulse_key: str) -> dict[str, float]:
    out = {g: -np.inf for g in GROUPS}
    for r in recs:
        g = r.get("group")
        v = r.get(impulse_key)
        if g not in out or v is None:
            continue
        v = float(v)
        if v == v and v > out[g]:
            out[g] = v
    return out


def _overlaps(r: dict, s0: float, s1: float) -> bool:
    return float(r["t_start"]) < s1 and float(r["t_end"]) > s0


class _TrajContacts:
    """One trajectory's descriptors, indexed for window lookups."""

    def __init__(self, entry: Any, impulse_key: str, head_clearance: float | None = None):
        records, meta, flags = _unpack(entry)
        records = [r for r in records if not _clear_of_floor(r, head_clearance)]
        self.present = entry is not None
        self.window = [r for r in records if r.get("source") == "window"]
        self.cont: dict[int, list[dict]] = {}
        for r in records:
            if r.get("source") == "continuation" and r.get("boundary_frame") is not None:
                self.cont.setdefault(int(r["boundary_frame"]), []).append(r)
        # Simulated boundaries: from the run metadata when known (a continuation without contact leaves no
        # record), else only the boundaries that left records (then only exact matches are trusted).
        if meta.get("boundary_frames") is not None:
            self.boundaries = np.array(sorted({int(b) for b in meta["boundary_frames"]}), dtype=np.int64)
            self.boundaries_known = True
        else:
            self.boundaries = np.array(sorted(self.cont), dtype=np.int64)
            self.boundaries_known = False
        self.failed_boundaries = set()
        self.failed_traj = None
        for f in flags:
            if not isinstance(f, Mapping):
                continue
            if f.get("boundary_frame") is not None:
                self.failed_boundaries.add(int(f["boundary_frame"]))
            else:
                self.failed_traj = str(f.get("reason", "simulation failed"))
        # trajectory label evidence: all in-window records of the trajectory (fallback: every record)
        self.traj_max = _group_max(self.window if self.window else records, impulse_key)
        self.impulse_key = impulse_key

    def boundary_for(self, t1: int, max_gap: int | None) -> tuple[int | None, str]:
        if len(self.boundaries) == 0:
            return None, ("" if self.boundaries_known else "no_continuation")
        i = int(np.argmin(np.abs(self.boundaries - t1)))
        b = int(self.boundaries[i])
        gap = abs(b - t1)
        if gap == 0:
            return b, ""
        limit = max_gap if max_gap is not None else (None if self.boundaries_known else 0)
        if limit is not None and gap > limit:
            return None, "no_continuation"
        return b, f"boundary_nearest:{b}"


def evidence_table(windows_df: pd.DataFrame, contacts_by_traj: Mapping, fall_by_traj: Mapping | None = None,
                   impulse_key: str = "impulse", fps_by_traj: Mapping | None = None,
                   max_boundary_gap: int | None = None, head_clearance: float | None = None) -> pd.DataFrame:
    """Per window: ``<mode>_<group>`` = the maximum ``impulse_key`` over that mode's aligned records
    (``-inf`` where none), plus ``fall`` (bool) and ``label_flag`` (str, "" when clean).

    ``max_boundary_gap``: largest |boundary_frame - t1| (frames) accepted for boundary completion; by default
    any nearest simulated boundary when the run metadata lists them, else exact matches only.
    ``head_clearance``: drop the head records the input motion contradicts (module docstring; None = off).
    """
    if impulse_key not in IMPULSE_KEYS:
        raise ValueError(f"impulse_key must be one of {IMPULSE_KEYS}, got {impulse_key!r}")
    s0, s1 = _window_seconds(windows_df, fps_by_traj)
    fall = _fall_flags(windows_df, fall_by_traj)
    t1s = windows_df["t1"].to_numpy()
    trajs = windows_df["traj_id"].to_numpy()
    cache: dict[Any, _TrajContacts] = {}
    cols = {f"{m}_{g}": np.full(len(windows_df), -np.inf) for m in MODES for g in GROUPS}
    flags = [""] * len(windows_df)
    for i in range(len(windows_df)):
        tid = trajs[i]
        if tid not in cache:
            cache[tid] = _TrajContacts(contacts_by_traj.get(tid), impulse_key, head_clearance)
        tc = cache[tid]
        notes = []
        if not tc.present:
            notes.append("no_contacts")
        if tc.failed_traj is not None:
            notes.append(f"sim_failed:{tc.failed_traj}")
        win = _group_max((r for r in tc.window if _overlaps(r, s0[i], s1[i])), impulse_key)
        b, note = tc.boundary_for(int(t1s[i]), max_boundary_gap) if tc.present else (None, "")
        if note:
            notes.append(note)
        if b is not None and b in tc.failed_boundaries:
            notes.append(f"continuation_failed:{b}")
        cont = _group_max(tc.cont.get(b, []) if b is not None else [], impulse_key)
        for g in GROUPS:
            cols[f"window_{g}"][i] = win[g]
            cols[f"continuation_{g}"][i] = cont[g]
            cols[f"union_{g}"][i] = max(win[g], cont[g])
            cols[f"trajectory_{g}"][i] = tc.traj_max[g]
        flags[i] = ";".join(notes)
    out = pd.DataFrame(cols, index=windows_df.index)
    out["fall"] = fall
    out["label_flag"] = flags
    return out


def labels_from_evidence(ev: pd.DataFrame, mode: str, threshold=0.0) -> np.ndarray:
    """Hierarchy Head > Trunk > Supported on one mode's per-group maxima; strict ``> tau``; no-fall -> 0."""
    if mode not in MODES:
        raise ValueError(f"unknown label mode {mode!r}; expected one of {MODES}")
    th = _as_thresholds(threshold)
    head = ev[f"{mode}_head"].to_numpy(float) > th["head"]
    trunk = ev[f"{mode}_trunk"].to_numpy(float) > th["trunk"]
    lab = np.where(head, HEAD, np.where(trunk, TRUNK, SUPPORTED)).astype(np.int64)
    lab[~ev["fall"].to_numpy(bool)] = SUPPORTED
    return lab


def window_labels(windows_df: pd.DataFrame, contacts_by_traj: Mapping, fall_by_traj: Mapping | None = None,
                  threshold=0.0, impulse_key: str = "impulse", prefix: str = "",
                  fps_by_traj: Mapping | None = None, max_boundary_gap: int | None = None,
                  head_clearance: float | None = None) -> pd.DataFrame:
    """A copy of ``windows_df`` with one label column per mode (``union, window, continuation, trajectory``;
    ints 0 Supported / 1 Trunk / 2 Head) and ``label_flag``.

    ``contacts_by_traj``: traj_id -> ``contacts/<id>.json`` content (``{"records", "meta", "flags"}``) or a
    bare record list. ``fall_by_traj``: traj_id -> bool (default: the ``fall`` column). ``threshold``: the
    paper's 0.0 N·s, a calibrated float, or a per-group ``{"head": ., "trunk": .}`` (see
    :func:`calibrate_threshold`). ``prefix="gt_"`` writes ``gt_<mode>`` / ``gt_label_flag`` instead (ground
    truth contacts).

    ``label_flag`` lists, ``;``-separated: ``no_contacts`` (trajectory absent: Supported), ``sim_failed:<why>``,
    ``continuation_failed:<frame>``, ``boundary_nearest:<frame>`` (completion used a neighbouring boundary),
    ``no_continuation``. A flagged window still gets labels from the evidence that exists; callers that
    must not train on it filter on ``label_flag``. ``head_clearance`` (m, None or 0 = off): the head-clearance
    filter of the module docstring (``physics.head_clearance_m``).
    """
    by_run = _split_runs(contacts_by_traj)
    out = windows_df.copy()
    if by_run is None:
        ev = evidence_table(windows_df, contacts_by_traj, fall_by_traj, impulse_key, fps_by_traj, max_boundary_gap,
                            head_clearance)
        for m in MODES:
            out[prefix + m] = labels_from_evidence(ev, m, threshold)
        out[prefix + "label_flag"] = ev["label_flag"].to_numpy()
        return out
    # K perturbed simulations: label each run, combine by majority (ties: the nominal run 0 if tied,
    # else the more severe label); flags come from the nominal run
    votes = {m: [] for m in MODES}
    flags = None
    for run in sorted(by_run):
        ev = evidence_table(windows_df, by_run[run], fall_by_traj, impulse_key, fps_by_traj, max_boundary_gap,
                            head_clearance)
        for m in MODES:
            votes[m].append(labels_from_evidence(ev, m, threshold))
        if flags is None:
            flags = ev["label_flag"].to_numpy()
    for m in MODES:
        out[prefix + m] = _majority(np.stack(votes[m], axis=0))
    out[prefix + "label_flag"] = flags
    return out


def _split_runs(contacts_by_traj: Mapping):
    """traj contacts whose records carry ``run`` -> {run: contacts_by_traj} (None when no record has one)."""
    runs = set()
    for entry in contacts_by_traj.values():
        recs, meta, _ = _unpack(entry)
        runs |= {int(r["run"]) for r in recs if r.get("run") is not None}
        if meta.get("perturbations"):
            runs |= set(range(int(meta["perturbations"]) + 1))  # runs without any contact vote too
    if len(runs) <= 1:
        return None
    out = {}
    for run in sorted(runs):
        sub = {}
        for tid, entry in contacts_by_traj.items():
            recs, meta, flags = _unpack(entry)
            sub[tid] = {"records": [r for r in recs if int(r.get("run", 0) or 0) == run], "meta": meta,
                        "flags": flags}
        out[run] = sub
    return out


def _majority(v: np.ndarray) -> np.ndarray:
    """(n_runs, n_windows) labels -> majority per window; ties: run 0's label if tied, else the highest."""
    counts = np.stack([(v == k).sum(0) for k in CLASSES], axis=1)  # (n, 3)
    best = counts.max(1, keepdims=True)
    tied = counts == best
    nominal = v[0]
    pick = np.where(tied[np.arange(v.shape[1]), nominal], nominal, HEAD - np.argmax(tied[:, ::-1], axis=1))
    return pick.astype(np.int64)


def label_window(records: list[dict], start_s: float, end_s: float, t1: int, fall: bool = True,
                 mode: str = "union", threshold=0.0, impulse_key: str = "impulse",
                 head_clearance: float | None = None) -> int:
    """One window's label straight from its records (reference path, used by tests and notebooks)."""
    th = _as_thresholds(threshold)
    if not fall:
        return SUPPORTED
    keep = []
    for r in records:
        if _clear_of_floor(r, head_clearance):
            continue
        if r.get("source") == "window" and mode in ("union", "window", "trajectory"):
            if mode == "trajectory" or _overlaps(r, start_s, end_s):
                keep.append(r)
        elif r.get("source") == "continuation" and mode in ("union", "continuation"):
            if r.get("boundary_frame") is not None and int(r["boundary_frame"]) == int(t1):
                keep.append(r)
    keep = [r for r in keep if r.get("group") in LABEL_GROUPS and float(r[impulse_key]) > th[r["group"]]]
    groups = {r["group"] for r in keep}
    return outcome_of_groups(groups)


def ideal_continuations(records: list[dict], boundary_frames, fps: float, horizon_s: float) -> list[dict]:
    """Ground-truth stand-ins for continuation records: for every boundary ``b``, the true (in-window)
    contacts overlapping ``[b / fps, b / fps + horizon_s)``, copied with ``source = "continuation"`` and
    ``boundary_frame = b`` (impulses are those of the whole true interval). Gives the ``gt_continuation`` /
    ``gt_union`` modes a meaning when the ground truth has no simulated continuations."""
    out = []
    win = [r for r in records if r.get("source", "window") == "window"]
    for b in sorted({int(x) for x in boundary_frames}):
        s0, s1 = b / float(fps), b / float(fps) + float(horizon_s)
        for r in win:
            if _overlaps(r, s0, s1):
                out.append(dict(r, source="continuation", boundary_frame=b))
    return out


# --------------------------------------------------------------------------------------------------------
# calibration
# --------------------------------------------------------------------------------------------------------
def _score(y_true: np.ndarray, y_pred: np.ndarray, metric: str) -> float:
    if metric == "accuracy":
        return float(np.mean(y_true == y_pred)) if len(y_true) else float("nan")
    from sklearn.metrics import cohen_kappa_score, f1_score

    if metric == "macro_f1":
        present = np.union1d(y_true, y_pred)  # classes absent from both would count as F1 = 0
        return float(f1_score(y_true, y_pred, labels=present, average="macro", zero_division=0))
    if metric == "kappa":
        k = cohen_kappa_score(y_true, y_pred, labels=list(CLASSES))
        return float(k) if k == k else 0.0
    raise ValueError(f"unknown metric {metric!r}: accuracy, macro_f1 or kappa")


def _candidates(values: np.ndarray, n: int) -> np.ndarray:
    """0.0, midpoints between consecutive impulse quantiles (a margin on both sides), and the maximum."""
    v = values[np.isfinite(values) & (values > 0)]
    if len(v) == 0:
        return np.array([0.0])
    qs = np.unique(np.quantile(v, np.linspace(0, 1, n)))
    return np.unique(np.concatenate([[0.0], (qs[:-1] + qs[1:]) / 2, qs[-1:]]))


def calibrate_threshold(windows_df: pd.DataFrame, contacts_by_traj: Mapping, gt_labels, mode: str = "union",
                        fall_by_traj: Mapping | None = None, impulse_keys=IMPULSE_KEYS, per_group: bool = True,
                        metric: str = "macro_f1", split: str | None = "train", n_candidates: int = 40,
                        fps_by_traj: Mapping | None = None) -> dict:
    """Choose the impulse key and threshold(s) that maximise agreement with ground-truth labels.

    ``gt_labels``: a column name of ``windows_df`` (e.g. ``"gt_union"``) or an array aligned with it. Only rows
    of ``split`` (default ``"train"``; ``None`` = all rows) with a ground-truth label are used, so the result
    is only meaningful where ground truth exists (SimFall). Candidates are quantiles of the observed
    impulses (and 0.0). ``per_group=True`` searches head and trunk thresholds separately (the head threshold
    first, then trunk given head, then head again given trunk); otherwise one global threshold.

    Returns ``{"impulse_key", "threshold" (float or {"head", "trunk"}), "score", "metric", "baseline_score"
    (the paper's 0.0 on "impulse"), "n_windows"}``; pass ``threshold`` and ``impulse_key`` to
    :func:`window_labels`.
    """
    y = windows_df[gt_labels].to_numpy() if isinstance(gt_labels, str) else np.asarray(gt_labels)
    mask = pd.notna(y)
    if split is not None and "split" in windows_df:
        mask &= (windows_df["split"].to_numpy() == split)
    if not mask.any():
        raise ValueError(f"no windows with ground truth in split {split!r}: calibration needs ground truth")
    sub = windows_df.loc[mask]
    y = y[mask].astype(np.int64)
    best = None
    baseline = None
    for key in impulse_keys:
        ev = evidence_table(sub, contacts_by_traj, fall_by_traj, key, fps_by_traj)
        if key == "impulse":
            baseline = _score(y, labels_from_evidence(ev, mode, 0.0), metric)
        if per_group:
            ch = _candidates(ev[f"{mode}_head"].to_numpy(), n_candidates)
            ct = _candidates(ev[f"{mode}_trunk"].to_numpy(), n_candidates)
            th = {"head": 0.0, "trunk": 0.0}
            score = _score(y, labels_from_evidence(ev, mode, th), metric)
            for g, cands in (("head", ch), ("trunk", ct), ("head", ch)):
                for c in cands:
                    trial = dict(th, **{g: float(c)})
                    s = _score(y, labels_from_evidence(ev, mode, trial), metric)
                    if s > score + 1e-12:
                        score, th = s, trial
            cand = (score, key, th)
        else:
            allv = np.concatenate([ev[f"{mode}_head"].to_numpy(), ev[f"{mode}_trunk"].to_numpy()])
            score, thr = -np.inf, 0.0
            for c in _candidates(allv, n_candidates):
                s = _score(y, labels_from_evidence(ev, mode, float(c)), metric)
                if s > score + 1e-12:
                    score, thr = s, float(c)
            cand = (score, key, thr)
        if best is None or cand[0] > best[0] + 1e-12:
            best = cand
    return {"impulse_key": best[1], "threshold": best[2], "score": float(best[0]), "metric": metric,
            "baseline_score": baseline, "n_windows": int(mask.sum()), "mode": mode}
