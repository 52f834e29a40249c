"""Estimators' skeletons mapped onto the motion contract's Human3.6M-17 joints (docs/design.md §6): SMPL-24
(world-grounded mesh estimators) and BlazePose-33 (the pose stage's, :mod:`.grounding`). Frame and units
pass through; the contract itself is :mod:`pharl_lib.motion`.
"""
from __future__ import annotations

import numpy as np

from ..motion import J, MotionError

SMPL24_JOINTS = ("pelvis", "l_hip", "r_hip", "spine1", "l_knee", "r_knee", "spine2", "l_ankle", "r_ankle",
                 "spine3", "l_foot", "r_foot", "neck", "l_collar", "r_collar", "head", "l_shoulder",
                 "r_shoulder", "l_elbow", "r_elbow", "l_wrist", "r_wrist", "l_hand", "r_hand")
BLAZEPOSE33_JOINTS = ("nose", "l_eye_inner", "l_eye", "l_eye_outer", "r_eye_inner", "r_eye", "r_eye_outer",
                      "l_ear", "r_ear", "mouth_l", "mouth_r", "l_shoulder", "r_shoulder", "l_elbow", "r_elbow",
                      "l_wrist", "r_wrist", "l_pinky", "r_pinky", "l_index", "r_index", "l_thumb", "r_thumb",
                      "l_hip", "r_hip", "l_knee", "r_knee", "l_ankle", "r_ankle", "l_heel", "r_heel",
                      "l_foot_index", "r_foot_index")


def _mean(*xs):
    return sum(xs) / len(xs)


def _min_conf(c, *idx):
    return np.min(np.stack([c[:, i] for i in idx], axis=1), axis=1)


def smpl24_to_h36m(joints, conf=None):
    """SMPL-24 joints (T, 24, 3) -> H36M-17 (T, 17, 3) and conf (T, 17).

    Direct: pelvis, hips, knees, ankles, shoulders, elbows, wrists. Derived (approximations, a few cm):
    spine = spine2 (mid torso); thorax = SMPL neck (base of the neck, shoulder level); neck = midpoint of neck
    and head; head (H36M: top of head) = head + 0.6 (head - neck). Frame and units are passed through.
    """
    s = np.asarray(joints, dtype=np.float64)
    if s.ndim != 3 or s.shape[1:] != (24, 3):
        raise MotionError(f"SMPL-24 joints must have shape (T, 24, 3), got {s.shape}")
    c = np.ones(s.shape[:2]) if conf is None else np.asarray(conf, dtype=np.float64)
    S = {n: i for i, n in enumerate(SMPL24_JOINTS)}
    out = np.empty((s.shape[0], 17, 3))
    oc = np.empty((s.shape[0], 17))
    direct = {"pelvis": "pelvis", "r_hip": "r_hip", "r_knee": "r_knee", "r_ankle": "r_ankle", "l_hip": "l_hip",
              "l_knee": "l_knee", "l_ankle": "l_ankle", "spine": "spine2", "thorax": "neck",
              "l_shoulder": "l_shoulder", "l_elbow": "l_elbow", "l_wrist": "l_wrist",
              "r_shoulder": "r_shoulder", "r_elbow": "r_elbow", "r_wrist": "r_wrist"}
    for h, sm in direct.items():
        out[:, J[h]] = s[:, S[sm]]
        oc[:, J[h]] = c[:, S[sm]]
    neck, head = s[:, S["neck"]], s[:, S["head"]]
    out[:, J["neck"]] = _mean(neck, head)
    out[:, J["head"]] = head + 0.6 * (head - neck)
    oc[:, J["neck"]] = oc[:, J["head"]] = _min_conf(c, S["neck"], S["head"])
    return out.astype(np.float32), np.clip(oc, 0, 1).astype(np.float32)


def blazepose33_to_h36m(joints, conf=None):
    """BlazePose-33 landmarks (T, 33, 3; e.g. MediaPipe world landmarks, visibility as conf) -> H36M-17.

    pelvis = mid-hip; thorax = mid-shoulder; spine = midpoint of pelvis and thorax; neck = 0.6 thorax + 0.4
    mid-ear; head (top of head) = mid-ear + 0.35 (mid-ear - thorax); approximations of a few cm.
    MediaPipe world landmarks are y-down: negate y, then :func:`pharl_lib.motion.y_up_to_z_up`.
    """
    b = np.asarray(joints, dtype=np.float64)
    if b.ndim != 3 or b.shape[1:] != (33, 3):
        raise MotionError(f"BlazePose-33 joints must have shape (T, 33, 3), got {b.shape}")
    c = np.ones(b.shape[:2]) if conf is None else np.asarray(conf, dtype=np.float64)
    B = {n: i for i, n in enumerate(BLAZEPOSE33_JOINTS)}
    out = np.empty((b.shape[0], 17, 3))
    oc = np.empty((b.shape[0], 17))
    for n in ("r_hip", "r_knee", "r_ankle", "l_hip", "l_knee", "l_ankle", "l_shoulder", "l_elbow", "l_wrist",
              "r_shoulder", "r_elbow", "r_wrist"):
        out[:, J[n]] = b[:, B[n]]
        oc[:, J[n]] = c[:, B[n]]
    pelvis = _mean(b[:, B["l_hip"]], b[:, B["r_hip"]])
    thorax = _mean(b[:, B["l_shoulder"]], b[:, B["r_shoulder"]])
    ear = _mean(b[:, B["l_ear"]], b[:, B["r_ear"]])
    out[:, J["pelvis"]] = pelvis
    out[:, J["thorax"]] = thorax
    out[:, J["spine"]] = _mean(pelvis, thorax)
    out[:, J["neck"]] = 0.6 * thorax + 0.4 * ear
    out[:, J["head"]] = ear + 0.35 * (ear - thorax)
    oc[:, J["pelvis"]] = _min_conf(c, B["l_hip"], B["r_hip"])
    oc[:, J["thorax"]] = _min_conf(c, B["l_shoulder"], B["r_shoulder"])
    oc[:, J["spine"]] = np.minimum(oc[:, J["pelvis"]], oc[:, J["thorax"]])
    oc[:, J["neck"]] = oc[:, J["head"]] = np.minimum(oc[:, J["thorax"]], _min_conf(c, B["l_ear"], B["r_ear"]))
    return out.astype(np.float32), np.clip(oc, 0, 1).astype(np.float32)


ADAPTERS = {24: smpl24_to_h36m, 33: blazepose33_to_h36m}


def to_h36m(joints, conf=None):
    """Dispatch on the joint count: 17 (identity), 24 (SMPL), 33 (BlazePose)."""
    n = np.asarray(joints).shape[1]
    if n == 17:
        j = np.asarray(joints, dtype=np.float32)
        return j, (np.ones(j.shape[:2], np.float32) if conf is None else np.asarray(conf, np.float32))
    if n not in ADAPTERS:
        raise MotionError(f"no adapter for a {n}-joint skeleton (known: 17, 24, 33)")
    return ADAPTERS[n](joints, conf)
