"""The estimated 3D pose's geometry per window, and a small model on it as a reference row beside the box
geometry (:mod:`.box_geometry`): trained on the training world's ``union`` labels, scored by the evaluation
protocol with no encoder (:func:`pose_reference`, the row ``pose-reference``).

The input is what the labeller sees: ``motion/<traj_id>.npz`` (docs/design.md §6), gap-filled as the
labeller fills it (:func:`pharl_lib.motion.fill_gaps`), on the window's frames ``[t0, t1)``. Per window it
computes :data:`POSE_FEATURES` (:func:`window_pose_features`: pelvis and head height, their vertical
velocity, trunk tilt, the body's vertical and horizontal extent). The model is a one-hidden-layer network,
standardised features -> 32 ReLU units -> 3 logits, trained full-batch (AdamW, lr 0.01, up to 1000 steps)
with the class-weighted cross-entropy of the ``supervised`` reference
(:func:`pharl_lib.learning.supervised.class_weighted_ce`) on the train split, its weights taken at the step
of least validation loss (the paper's checkpoint rule). Its three logits are the embedding the protocol
scores, as the encoders' embeddings are. A window without motion (a trajectory the motion stage reported)
gets the train split's mean features.

What it bounds: its input is the labeller's own input, so against ``union`` it reads the motion the labels
were simulated from; against ``gt_union`` it reads an estimate of the true motion. The encoders see only
pixels. On SimFall that estimate is the noise model's, which is kinder than a real pose estimator
(docs/pose.md §5).
"""
from __future__ import annotations

import warnings

import numpy as np
import pandas as pd
import torch

from ..config import Config
from ..learning.supervised import class_weighted_ce
from ..motion import J, fill_gaps, load_motion
from ..outcomes import CLASSES
from ..seeding import torch_generator
from .box_geometry import reference_worlds, score_reference
from .runs import EVAL_TARGETS
from .stages import benchmark, given, motion_dir

NAME = "pose-reference"                  # its name in an access row of the report world
TRAIN_LABEL = "union"
POSE_FEATURES = ("pelvis_z_mean", "pelvis_z_min", "head_z_mean", "head_z_min", "head_z_end", "head_dz",
                 "head_vz_min", "pelvis_vz_min", "trunk_tilt_mean", "trunk_tilt_max", "trunk_z_min",
                 "head_over_pelvis_mean", "height_extent_mean", "height_extent_min", "width_extent_max")
_TRUNK = [J["pelvis"], J["spine"], J["thorax"]]


def frame_pose_features(joints: np.ndarray, fps: float) -> dict[str, np.ndarray]:
    """Per frame of ``joints`` (T, 17, 3), z up, floor at 0: the quantities the window features summarise,
    each (T,); NaN where a joint they need is missing."""
    j = np.asarray(joints, dtype=np.float64)
    pelvis, head = j[:, J["pelvis"], 2], j[:, J["head"], 2]
    vz = lambda z: np.concatenate([[np.nan], np.diff(z) * float(fps)])               # noqa: E731 (T,) m/s
    trunk = j[:, J["thorax"]] - j[:, J["pelvis"]]                                    # (T, 3)
    with np.errstate(invalid="ignore", divide="ignore"):
        tilt = np.degrees(np.arccos(np.clip(trunk[:, 2] / np.linalg.norm(trunk, axis=1), -1, 1)))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)                             # all-NaN frames
        span = np.nanmax(j, axis=1) - np.nanmin(j, axis=1)                          # (T, 3)
        trunk_z = np.nanmin(j[:, _TRUNK, 2], axis=1)
    return {"pelvis_z": pelvis, "head_z": head, "head_vz": vz(head), "pelvis_vz": vz(pelvis), "tilt": tilt,
            "trunk_z": trunk_z, "head_over_pelvis": head - pelvis, "height": span[:, 2],
            "width": np.hypot(span[:, 0], span[:, 1])}


def window_pose_features(joints: np.ndarray, fps: float, t0, t1) -> np.ndarray:
    """:data:`POSE_FEATURES` of each window ``[t0[i], t1[i])`` (motion frames) of one trajectory: (n, F),
    NaN where the window holds no frame with the joints a feature needs."""
    f = frame_pose_features(joints, fps)
    T = len(f["head_z"])
    out = np.full((len(t0), len(POSE_FEATURES)), np.nan)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)                             # empty or all-NaN slices
        for i, (a, b) in enumerate(zip(np.asarray(t0, int), np.asarray(t1, int))):
            a, b = max(0, a), min(T, b)
            if b <= a:
                continue
            w = {k: v[a:b] for k, v in f.items()}
            head = w["head_z"][np.isfinite(w["head_z"])]
            end, dz = (head[-1], head[-1] - head[0]) if head.size else (np.nan, np.nan)
            # a velocity needs the frame before it inside the window
            hv, pv = (np.nanmin(w[k][1:]) if b - a > 1 else np.nan for k in ("head_vz", "pelvis_vz"))
            out[i] = [np.nanmean(w["pelvis_z"]), np.nanmin(w["pelvis_z"]), np.nanmean(w["head_z"]),
                      np.nanmin(w["head_z"]), end, dz, hv, pv, np.nanmean(w["tilt"]), np.nanmax(w["tilt"]),
                      np.nanmin(w["trunk_z"]), np.nanmean(w["head_over_pelvis"]), np.nanmean(w["height"]),
                      np.nanmin(w["height"]), np.nanmax(w["width"])]
    return out


def pose_features(cfg: Config, lab: pd.DataFrame, index: pd.DataFrame | None = None) -> np.ndarray:
    """:data:`POSE_FEATURES` of every window of ``lab`` (N, F) from the motion stage of ``cfg``'s world;
    NaN rows for trajectories without a motion file."""
    index = given(index, benchmark, cfg, progress=False)
    folder = motion_dir(cfg, index)
    out = np.full((len(lab), len(POSE_FEATURES)), np.nan)
    for tid, rows in lab.groupby("traj_id", sort=False).indices.items():
        f = folder / f"{tid}.npz"
        if f.exists():
            m = load_motion(f)
            joints, _, _ = fill_gaps(m.joints, m.conf, m.fps, name=str(tid))
            w = lab.iloc[rows]
            out[rows] = window_pose_features(joints, m.fps, w.t0, w.t1)
    return out


def fit_pose_model(x: np.ndarray, y: np.ndarray, train: np.ndarray, val: np.ndarray, seed: int = 0,
                   hidden: int = 32, steps: int = 1000, lr: float = 0.01, weight_decay: float = 1e-4):
    """Train the reference's network on rows ``train`` of ``x`` (N, F; standardised, finite) with labels
    ``y`` (N,) in {0, 1, 2} (-1 = none), keeping the weights of the step with the least class-weighted
    cross-entropy on rows ``val`` (the last step's when ``val`` has no labelled row). Returns
    ``(embed, info)``: ``embed(x)`` gives the (n, 3) logits; ``info`` the chosen step and its losses."""
    g = torch_generator(seed, "pose-reference")
    xt = torch.as_tensor(x, dtype=torch.float32)                                     # (N, F)
    yt = torch.as_tensor(np.array(y, dtype=np.int64))                                  # (N,)
    n_in, n_out = xt.shape[1], len(CLASSES)
    params = [(torch.rand(n_in, hidden, generator=g, dtype=torch.float32) * 2 - 1) / n_in ** 0.5,
              torch.zeros(hidden, dtype=torch.float32),
              (torch.rand(hidden, n_out, generator=g, dtype=torch.float32) * 2 - 1) / hidden ** 0.5,
              torch.zeros(n_out, dtype=torch.float32)]
    for p in params:
        p.requires_grad_(True)
    net = lambda w, inp: torch.relu(inp @ w[0] + w[1]) @ w[2] + w[3]                 # noqa: E731 (n, 3)
    opt = torch.optim.AdamW(params, lr=lr, weight_decay=weight_decay)
    tr, va = torch.as_tensor(np.flatnonzero(train)), torch.as_tensor(np.flatnonzero(val))
    has_val = bool((yt[va] >= 0).any()) if len(va) else False
    best = (float("inf"), -1, [p.detach().clone() for p in params], float("nan"))
    for step in range(steps):
        opt.zero_grad()
        loss = class_weighted_ce(net(params, xt[tr]), yt[tr])
        loss.backward()
        opt.step()
        with torch.no_grad():
            v = float(class_weighted_ce(net(params, xt[va]), yt[va])) if has_val else -step
            if v < best[0]:
                best = (v, step, [p.detach().clone() for p in params], float(loss))
    w = best[2]
    info = {"best_step": best[1] + 1, "steps": steps, "val_loss": best[0] if has_val else None,
            "train_loss": best[3], "hidden": hidden}

    def embed(inp: np.ndarray) -> np.ndarray:
        with torch.no_grad():
            return net(w, torch.as_tensor(inp, dtype=torch.float32)).numpy()

    return embed, info


def pose_reference(cfg: Config, targets=EVAL_TARGETS, splits=("world", "test"), on=None, seed: int = 0) -> dict:
    """The evaluation protocol on the pose model's logits, no encoder: ``{target: {split: evaluate(...)
    result}}``, each result also holding ``reference`` (the model's chosen step and losses, the windows
    without motion). The model is trained once, on the training world's train split (``union``; early
    stopping on val) and scored on the training world's test split and on the development world's windows
    (split ``world``). With ``on`` a report world (:func:`.report.report_world`, opened for
    ``"pose-reference"``) its windows replace the development world's, and split ``world`` reads ``report``.
    """
    index, lab, wcfg, wlab, splits = reference_worlds(cfg, NAME, splits, on)
    both = pd.concat([lab, wlab], ignore_index=True)
    x = np.concatenate([pose_features(cfg, lab, index), pose_features(wcfg, wlab)])   # (N, F)
    tr = (both.split == "train").to_numpy()
    missing = ~np.isfinite(x).all(1)
    mu, sd = np.nanmean(x[tr], 0), np.nanstd(x[tr], 0)
    x = np.nan_to_num((x - mu) / np.where(sd > 0, sd, 1.0), nan=0.0)                  # NaN -> the train mean
    y = pd.to_numeric(both[TRAIN_LABEL], errors="coerce").fillna(-1).astype(int).to_numpy()
    embed, info = fit_pose_model(x, y, tr, (both.split == "val").to_numpy(), seed=seed)
    z = embed(x)                                                                       # (N, 3)
    info = {**info, "seed": seed, "features": list(POSE_FEATURES), "train_label": TRAIN_LABEL,
            "windows_without_motion": {sp: int(missing[(both.split == sp).to_numpy()].sum()) for sp in splits}}
    return score_reference(cfg, z, both, targets, splits, {"reference": info})
