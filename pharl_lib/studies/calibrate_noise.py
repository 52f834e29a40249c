"""Calibrate the estimator-noise model to the BlazePose label path (issue: a noise model that matches the real path).

On the trajectories of notebook 02's BlazePose check (rendered at 640 px, BlazePose, grounding, labeller;
cached under ``artifacts/pose_simfall/``), the BlazePose path's union labels give one confusion matrix
against SimFall's ``gt_union``. The same trajectories are relabelled through the noise model at each setting
of its two BlazePose-like components (``down_drop_p``: whole frames lost while the true pelvis is low;
``tilt_sd_deg``: one ground-plane tilt per trajectory), and each confusion is compared with BlazePose's by the
summed absolute difference of the row-normalised matrices (0 = the same confusion). The best setting is the
``"blazepose"`` entry of ``pharl_lib.motion.NOISE_MODELS``.

    PHARL_ARTIFACTS=<cpu artifacts with notebook 02's check> MUJOCO_GL=egl .venv/bin/python -m pharl_lib.studies.calibrate_noise

The check's trajectories are drawn from the training world, never the evaluation world.
"""
from __future__ import annotations

import argparse
import itertools
import time

import numpy as np
import pandas as pd

from .. import load_config, paths, pipeline
from ..motion import NOISE_DEFAULTS, NOISE_MODELS
from ..outcomes import HEAD
from ..physics import fidelity
from ..pose import simfall_check as SC

DOWN_DROP = (0.0, 0.3, 0.6)
TILT_SD = (0.0, 5.0, 10.0, 20.0)


def row_normalised(cm: np.ndarray) -> np.ndarray:
    return cm / np.maximum(cm.sum(axis=1, keepdims=True), 1)


def row(name: str, y: np.ndarray, g: np.ndarray, ref: np.ndarray | None) -> dict:
    a = fidelity.agreement(g, y)
    cm = a["confusion"]
    return {"setting": name, "macro_f1": a["macro_f1"],
            "head_precision": float(np.mean(g[y == HEAD] == HEAD)) if (y == HEAD).any() else float("nan"),
            "head_recall": float(np.mean(y[g == HEAD] == HEAD)),
            "distance_to_blazepose": float(np.abs(row_normalised(cm) - ref).sum()) if ref is not None else 0.0,
            "confusion": " / ".join(" ".join(str(v) for v in r) for r in cm)}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--profile", default="cpu")
    ap.add_argument("--n", type=int, default=40, help="trajectories of notebook 02's check")
    args = ap.parse_args(argv)
    t = time.time()
    cfg = load_config(args.profile, {"physics": {"workers": 2}})
    index = pipeline.benchmark(cfg, progress=False)
    lab = pipeline.labels(cfg, index, progress=False)
    ids = SC.pick_subset(index[index.dataset == "simfall"], args.n, cfg.physics.seed)
    res = SC.load_results(SC.labels_dir(cfg), ids)
    if len(res) < len(ids):
        raise SystemExit(f"{SC.labels_dir(cfg)}: {len(ids) - len(res)} of {len(ids)} trajectories have no cached "
                         "BlazePose result; run notebook 02 (or python -m pharl_lib.studies.pose_simfall --label-path) first")
    win = SC.scored_windows(lab, res, SC.check_dir(cfg), cfg)
    g = win.gt_union.to_numpy()
    ref = row_normalised(fidelity.agreement(g, win.pose_union.to_numpy())["confusion"])
    rows = [row("BlazePose", win.pose_union.to_numpy(), g, ref)]
    gt = pipeline.simfall_ground_truth(cfg, index, ids)
    cache = paths.stage_dir("fidelity", "contacts")
    for drop, sd in itertools.product(DOWN_DROP, TILT_SD):
        params = {} if drop == 0 and sd == 0 else {"down_drop_p": drop, "tilt_sd_deg": sd}
        out = fidelity.relabel(gt, win, cfg, cache=cache, noise_params=params)
        out = out.set_index("window_id").loc[win.window_id]
        rows.append({**row(f"noise model, down_drop_p {drop:g}, tilt_sd_deg {sd:g}", out.union.to_numpy(), g, ref),
                     "down_drop_p": drop, "tilt_sd_deg": sd})
    df = pd.DataFrame(rows)
    df.to_csv(paths.figures_dir() / "02_noise_calibration.csv", index=False, float_format="%.4f")
    pd.set_option("display.width", 220)
    pd.set_option("display.max_colwidth", 60)
    print(f"{len(win)} windows of {len(res)} trajectories, {time.time() - t:.0f} s; the cpu noise model's components "
          f"{ {k: NOISE_DEFAULTS[k] for k in ('down_drop_p', 'tilt_sd_deg')} }, 'blazepose': {NOISE_MODELS['blazepose']}")
    print(df.drop(columns=["down_drop_p", "tilt_sd_deg"]).round(3).to_string(index=False))
    best = df.iloc[1:].sort_values("distance_to_blazepose").iloc[0]
    print(f"closest to BlazePose: {best.setting} (distance {best.distance_to_blazepose:.3f})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
