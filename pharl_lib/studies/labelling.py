"""The label study's settings and scores, shared by :mod:`.label_study` and :mod:`.label_errors`.

:data:`SIMS` names every simulation setting the label study runs (timestep and IK iterations, the tracking
levers of :data:`LEVERS` and the ceiling settings of :data:`CEILING` on top of B); :func:`setting_config`
applies one to a selection world's config. :func:`scores` scores union labels against the truth;
:func:`floor_records` and :func:`floor_truth` give the floor-only truth (docs/pose.md §8).
"""
from __future__ import annotations

import copy

import numpy as np
import pandas as pd

from .. import pipeline
from ..motion import J
from ..outcomes import HEAD, TRUNK
from ..physics.fidelity import agreement, gt_contacts
from ..physics.labels import window_labels

# simulation settings (the contacts stage re-runs per setting); the paper's labelling is A with no check
SIMS = {"A": {"sim_dt": 0.002, "ik_iters": 12, "ik_iters_first": 60},     # the dataclass defaults
        "B": {"sim_dt": 0.004, "ik_iters": 6, "ik_iters_first": 30}}      # the cpu profile's
# the tracking run's own levers on top of B (docs/pose.md §8, "the labeller's levers"): the boundary
# velocity of the continuations (the paper's zero against finite differences) and the posture weld
LEVERS = {"B-zero-velocity": {"boundary_velocity": "zero"},
          "B-no-weld": {"posture_hold": 0.0},
          "B-stiff-weld": {"posture_hold": 0.05},
          "B-weld-to-1-mps": {"posture_max_speed": 1.0}}
# what the labeller reaches when its input is SimFall's true motion (motion.noise_level 0, a setting no real
# video has), and with stiffer PD tracking (physics.pd_gain_scale): a ceiling for better pose estimates
CEILING = {"B-true-motion": {"noise_level": 0.0},
           "B-gain-2": {"pd_gain_scale": 2.0},
           "B-true-motion-gain-2": {"noise_level": 0.0, "pd_gain_scale": 2.0},
           "B-true-motion-gain-4": {"noise_level": 0.0, "pd_gain_scale": 4.0}}
SIMS.update({k: {**SIMS["B"], **v} for k, v in {**LEVERS, **CEILING}.items()})
MOTION_FIELDS = ("noise_level",)               # SIMS keys that belong to cfg.motion; the rest to cfg.physics
ANNOTATE = 0.25    # any clearance > 0 makes the contacts stage annotate every head record; the value only keys it


def scores(y: np.ndarray, g: np.ndarray, traj: np.ndarray, fall: np.ndarray) -> dict:
    """Union labels ``y`` against the truth ``g`` (window arrays; ``fall`` per window)."""
    a = agreement(g, y)
    f = pd.DataFrame({"t": traj[fall], "y": y[fall], "g": g[fall]}).groupby("t").max()
    return {"macro_f1": a["macro_f1"], "head_precision": float(np.mean(g[y == HEAD] == HEAD)),
            "head_recall": float(np.mean(y[g == HEAD] == HEAD)), "trunk_recall": float(np.mean(y[g == TRUNK] == TRUNK)),
            "head_among_falls": float(np.mean(f.y == HEAD)), "head_among_falls_truth": float(np.mean(f.g == HEAD)),
            "confusion": " / ".join(" ".join(str(v) for v in row) for row in a["confusion"])}


# a contact of these humanoid bodies is taken to be with furniture (a seat, a bed top), not with the floor, when
# the H36M joint standing for the body is higher than FLOOR_HEIGHT (m) at the contact's first frame: lying on the
# floor puts these joints 0.05-0.2 m up, sitting on a seat 0.4 m or more
BODY_JOINT = {"head": "head", "thorax": "thorax", "abdomen": "spine", "pelvis": "pelvis"}
FLOOR_HEIGHT = 0.3


def floor_records(records, joints: np.ndarray, fps: float) -> list:
    """``records`` less the trunk / head contacts made above :data:`FLOOR_HEIGHT` (a joint's height at the
    contact's first frame, ``joints`` (T, 17, 3) z up): the truth's contacts with the floor alone, which is the
    labeller's whole world."""
    out = []
    for r in records:
        j = BODY_JOINT.get(r["body"])
        if j is not None and r["group"] in ("trunk", "head"):
            k = min(int(r["t_start"] * fps), len(joints) - 1)
            if joints[k, J[j], 2] > FLOOR_HEIGHT:
                continue
        out.append(r)
    return out


def floor_truth(w, idx, win, fall_of: dict) -> tuple[pd.Series, int]:
    """Per window of ``win`` the ``gt_union`` class of the floor-only truth (:func:`floor_records`), and the
    number of true records it dropped."""
    gt = pipeline.simfall_ground_truth(w, idx)
    fps = dict(zip(idx.traj_id, idx.fps.astype(float)))
    floor = {t: floor_records(g["records"], g["joints"], g["fps"]) for t, g in gt.items()}
    fl = window_labels(win[win.traj_id.isin(floor)], gt_contacts(floor, win, fps, w.physics.horizon_s), fall_of,
                       threshold=0.0, prefix="gt_")
    return fl.gt_union.reindex(win.index), sum(len(g["records"]) - len(floor[t]) for t, g in gt.items())


def setting_config(w, sim: str):
    """The selection world's config ``w`` with the simulation setting ``sim`` applied (head records annotated)."""
    c = copy.deepcopy(w)
    for k, v in SIMS[sim].items():
        setattr(c.motion if k in MOTION_FIELDS else c.physics, k, v)
    c.physics.head_clearance_m = ANNOTATE     # annotates every head record; the rule is applied by the caller
    return c
