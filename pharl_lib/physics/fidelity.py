"""Label fidelity: pipeline window labels vs ground-truth window labels (SimFall), and sensitivity analysis.

* :func:`agreement` - confusion matrix (rows = ground truth Supported/Trunk/Head, columns = pipeline),
  accuracy, macro-F1 and Cohen's kappa (scikit-learn) for one pair of label vectors.
* :func:`fidelity_table` - that, per label mode and per group (e.g. SimFall domain), as a tidy DataFrame.
* :func:`relabel` - rerun the whole labeller (estimator noise -> retarget -> simulate -> window labels) on a
  subset of ground-truth trajectories with one setting changed.
* ground-truth labels: ``gt_<mode>`` columns already in the windows are used; otherwise they come from
  the ground-truth records, with :func:`labels.ideal_continuations` standing in for continuations (the
  true contacts within the horizon after each window end), at threshold 0.
* :func:`noise_sweep` / :func:`sensitivity` - tidy DataFrames of fidelity against the estimator-noise level,
  or against one of ``friction``, ``solref_timeconst``, ``impulse_threshold``, ``horizon_s``,
  ``boundary_velocity`` (the paper's "zero" vs "finite-difference").

Ground truth per trajectory (``gt_by_traj``): ``{"joints" (T, 17, 3), "fps", "camera_pos" (3,), "records"
(ground-truth contact descriptors), "fall" (bool, optional)}`` - what the SimFall generator writes, or
the test motion of :mod:`pharl_lib.physics.synthetic_fall`.
"""
from __future__ import annotations

import copy
from pathlib import Path
from typing import Iterable, Mapping

import numpy as np
import pandas as pd

from .. import motion as motion_mod
from ..keys import stage_key
from ..paths import read_json, write_json
from ..outcomes import CLASSES
from . import labels as L

SENSITIVITY_PARAMETERS = ("friction", "solref_timeconst", "impulse_threshold", "horizon_s", "boundary_velocity")


def agreement(y_true, y_pred) -> dict:
    """Confusion matrix (3x3, rows = truth), accuracy, macro-F1 over the classes present, Cohen's kappa."""
    from sklearn.metrics import cohen_kappa_score, confusion_matrix, f1_score

    yt = np.asarray(y_true, dtype=np.int64)
    yp = np.asarray(y_pred, dtype=np.int64)
    cm = confusion_matrix(yt, yp, labels=list(CLASSES)) if len(yt) else np.zeros((3, 3), np.int64)
    present = np.union1d(yt, yp)
    f1 = float(f1_score(yt, yp, labels=present, average="macro", zero_division=0)) if len(yt) else float("nan")
    if len(yt) == 0:
        kappa = float("nan")
    elif len(present) == 1:
        kappa = 1.0   # both constant and equal: perfect agreement (sklearn returns NaN)
    else:
        kappa = float(cohen_kappa_score(yt, yp, labels=list(CLASSES)))
    return {"n": int(len(yt)), "accuracy": float(np.mean(yt == yp)) if len(yt) else float("nan"),
            "macro_f1": f1, "kappa": kappa, "confusion": cm}


def fidelity_table(df: pd.DataFrame, modes: Iterable[str] = L.MODES, gt_prefix: str = "gt_",
                   gt_col: str | None = None, by: str | None = None, drop_flagged: bool = False) -> pd.DataFrame:
    """Tidy rows ``mode, group, n, accuracy, macro_f1, kappa, cm_<t><p>`` comparing column ``<mode>`` with
    ``<gt_prefix><mode>`` (or one fixed ``gt_col`` for every mode). ``by``: a grouping column (e.g.
    ``dataset`` or a SimFall ``domain``); the ``all`` group is always included. ``drop_flagged`` ignores
    windows whose ``label_flag`` is not empty."""
    d = df
    if drop_flagged and "label_flag" in d:
        d = d[d["label_flag"].fillna("") == ""]
    groups = [("all", d)]
    if by is not None and by in d:
        groups += [(str(k), g) for k, g in d.groupby(by, sort=True)]
    rows = []
    for mode in modes:
        ref = gt_col or f"{gt_prefix}{mode}"
        if ref not in d or mode not in d:
            continue
        for name, g in groups:
            ok = g[ref].notna() & g[mode].notna()
            a = agreement(g.loc[ok, ref], g.loc[ok, mode])
            row = {"mode": mode, "group": name, "reference": ref, "n": a["n"], "accuracy": a["accuracy"],
                   "macro_f1": a["macro_f1"], "kappa": a["kappa"]}
            for i, t in enumerate(CLASSES):
                for j, p in enumerate(CLASSES):
                    row[f"cm_{t}{p}"] = int(a["confusion"][i, j])
            rows.append(row)
    return pd.DataFrame(rows)


def _with(cfg, section: str, **values):
    c = copy.deepcopy(cfg)
    sec = getattr(c, section)
    for k, v in values.items():
        if not hasattr(sec, k):
            raise ValueError(f"unknown {section} setting {k!r}")
        setattr(sec, k, v)
    return c


def _subset_job(job):
    """One trajectory of :func:`simulate_subset`: estimator noise -> retarget -> simulate (a worker's job)."""
    from .labeller import label_trajectory_contacts

    tid, joints, fps, camera_pos, level, motion_seed, spans, cfg, noise_params = job
    j, conf = motion_mod.add_estimator_noise(joints, fps, camera_pos, level, motion_seed, (tid,), params=noise_params)
    mot = motion_mod.validate_motion(j, conf, fps, "simfall-gt+noise", name=str(tid))
    return label_trajectory_contacts(mot, spans, cfg, traj_id=str(tid))


def simulate_subset(gt_by_traj: Mapping, windows_df: pd.DataFrame, cfg, noise_level: float | None = None,
                    cache: Path | str | None = None, noise_params: Mapping | None = None, **physics_overrides):
    """Estimator noise -> retarget -> simulate for the trajectories of ``windows_df`` in ``gt_by_traj``.
    Returns ``(windows, contacts_by_traj, gt_records_by_traj, fall_by_traj)``.

    Trajectories are simulated in ``physics.workers`` processes (or on ``physics.executor``), one thread
    each, as the contacts stage does. With ``cache`` (a folder), each trajectory's contacts are stored
    there as JSON under a key of everything they depend on (SimFall, motion and physics settings, the
    noise level, the windows), and a later call reads them instead of simulating; fresh contacts pass
    through the same JSON round trip, so a cached sweep gives the same numbers as the first one.
    ``noise_params``: the noise model's components (``motion.NOISE_DEFAULTS`` keys; default: those of
    ``motion.noise_model``)."""
    from ..executors import run_jobs

    c = _with(cfg, "physics", **physics_overrides) if physics_overrides else cfg
    lv = cfg.motion.noise_level if noise_level is None else float(noise_level)
    params = dict(motion_mod.NOISE_MODELS[cfg.motion.noise_model] if noise_params is None else noise_params)
    w = windows_df[windows_df["traj_id"].isin(list(gt_by_traj))].copy()
    job_cfg = _with(c, "physics", workers=1)
    contacts, gt, fall, jobs, files = {}, {}, {}, [], {}
    for tid, tw in w.groupby("traj_id", sort=True):
        g = gt_by_traj[tid]
        spans = list(zip(tw["t0"].astype(float), tw["t1"].astype(float)))
        if cache is not None:
            key = stage_key("fidelity", c.section_hash("simfall", "motion", "physics"), lv, str(tid), spans,
                            *([params] if params else []))
            files[tid] = Path(cache) / f"{tid}-{key}.json"
        if tid in files and files[tid].exists():
            contacts[tid] = read_json(files[tid])
        else:
            jobs.append((tid, g["joints"], g["fps"], g["camera_pos"], lv, cfg.motion.seed, spans, job_cfg, params))
        gt[tid] = g["records"]
        fall[tid] = bool(g.get("fall", tw["fall"].iloc[0] if "fall" in tw else True))
    for i, res, exc in run_jobs(_subset_job, jobs, c.physics.executor, c.physics.workers):
        tid = jobs[i][0]
        if exc is not None:
            exc.add_note(f"while simulating trajectory {tid} of the subset")
            raise exc
        if tid in files:
            write_json(files[tid], res)
            res = read_json(files[tid])
        contacts[tid] = res
    return w, {t: contacts[t] for t in sorted(contacts)}, gt, fall


def gt_contacts(gt_records: Mapping, windows_df: pd.DataFrame, fps_by_traj: Mapping, horizon_s: float) -> dict:
    """Ground-truth contacts per trajectory, completed with :func:`labels.ideal_continuations` at every
    window end when the ground truth has no continuation records of its own."""
    out = {}
    for tid, recs in gt_records.items():
        recs = list(recs)
        if not any(r.get("source") == "continuation" for r in recs):
            ends = windows_df.loc[windows_df["traj_id"] == tid, "t1"].tolist()
            recs = recs + L.ideal_continuations(recs, ends, fps_by_traj[tid], horizon_s)
            out[tid] = {"records": recs, "meta": {"boundary_frames": sorted({int(e) for e in ends})}}
        else:
            out[tid] = recs
    return out


def _label(w, contacts, gt, fall, threshold, impulse_key, fps, horizon_s, head_clearance=None):
    out = L.window_labels(w, contacts, fall, threshold=threshold, impulse_key=impulse_key,
                          head_clearance=head_clearance or None)
    if not all(f"gt_{m}" in out for m in L.MODES):
        out = L.window_labels(out, gt_contacts(gt, w, fps, horizon_s), fall, threshold=0.0, prefix="gt_")
    return out


def relabel(gt_by_traj: Mapping, windows_df: pd.DataFrame, cfg, noise_level: float | None = None,
            threshold=None, impulse_key: str = "impulse", cache: Path | str | None = None,
            noise_params: Mapping | None = None, **physics_overrides) -> pd.DataFrame:
    """Run the labeller on the trajectories of ``windows_df`` found in ``gt_by_traj`` and return the windows
    with pipeline labels (``union`` ... ``trajectory``, ``label_flag``) and ground-truth labels (``gt_*``,
    kept when ``windows_df`` already has them, else from the ground-truth records at threshold 0).
    ``physics_overrides`` replace ``cfg.physics`` fields (e.g. ``friction=0.5``, ``horizon_s=0.3``);
    ``cache`` and ``noise_params``: see :func:`simulate_subset`."""
    w, contacts, gt, fall = simulate_subset(gt_by_traj, windows_df, cfg, noise_level, cache, noise_params,
                                            **physics_overrides)
    th = (physics_overrides.get("impulse_threshold", cfg.physics.impulse_threshold)
          if threshold is None else threshold)
    hz = physics_overrides.get("horizon_s", cfg.physics.horizon_s)
    hc = physics_overrides.get("head_clearance_m", cfg.physics.head_clearance_m)
    fps = {t: float(g["fps"]) for t, g in gt_by_traj.items()}
    return _label(w, contacts, gt, fall, th, impulse_key, fps, hz, hc)


def noise_sweep(gt_by_traj: Mapping, windows_df: pd.DataFrame, cfg, levels=(0.0, 0.5, 1.0, 2.0),
                modes=L.MODES, by: str | None = None, cache: Path | str | None = None) -> pd.DataFrame:
    """Fidelity per mode against the estimator-noise level: tidy rows with a ``noise_level`` column
    (``cache``: see :func:`simulate_subset`)."""
    rows = []
    for lv in levels:
        lab = relabel(gt_by_traj, windows_df, cfg, noise_level=lv, cache=cache)
        t = fidelity_table(lab, modes, by=by)
        t.insert(0, "noise_level", float(lv))
        rows.append(t)
    return pd.concat(rows, ignore_index=True)


def sensitivity(gt_by_traj: Mapping, windows_df: pd.DataFrame, cfg, parameter: str, values,
                modes=L.MODES, noise_level: float | None = None, by: str | None = None,
                cache: Path | str | None = None) -> pd.DataFrame:
    """Fidelity with one labeller setting changed at a time: tidy rows ``parameter, value, mode, ...``.

    ``impulse_threshold`` only relabels (the simulation is shared); the other parameters re-simulate
    (``cache``: see :func:`simulate_subset`)."""
    if parameter not in SENSITIVITY_PARAMETERS:
        raise ValueError(f"parameter must be one of {SENSITIVITY_PARAMETERS}, got {parameter!r}")
    rows = []
    if parameter == "impulse_threshold":
        w, contacts, gt, fall = simulate_subset(gt_by_traj, windows_df, cfg, noise_level, cache)
        fps = {t: float(g["fps"]) for t, g in gt_by_traj.items()}
        labs = [(v, _label(w, contacts, gt, fall, v, "impulse", fps, cfg.physics.horizon_s,
                           cfg.physics.head_clearance_m)) for v in values]
    else:
        labs = [(v, relabel(gt_by_traj, windows_df, cfg, noise_level=noise_level, cache=cache, **{parameter: v}))
                for v in values]
    for v, lab in labs:
        t = fidelity_table(lab, modes, by=by)
        t.insert(0, "value", v)
        t.insert(0, "parameter", parameter)
        rows.append(t)
    return pd.concat(rows, ignore_index=True)

