"""Where the `cpu` labelling's errors sit on a selection world (docs/pose.md §8): the union confusion, the
first trunk/head contact's timing against the ground truth, the falls that start from furniture, and the
scores against a floor-only truth (the true trunk / head contacts made above the floor dropped).

    PHARL_ARTIFACTS=<cpu artifacts> MUJOCO_GL=egl .venv/bin/python benchmarks/label_errors.py [--seed 2000] [--sim B]

Uses the contacts that ``benchmarks/label_study.py`` simulated (simulation B by default, head records annotated) and
labels them with the `cpu` profile's threshold and head check.
"""
from __future__ import annotations

import argparse
import copy
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

from label_study import ANNOTATE, SIMS, scores  # noqa: E402
from pharl_lib import load_config, pipeline  # noqa: E402
from pharl_lib.motion import J  # noqa: E402
from pharl_lib.physics.fidelity import agreement, gt_contacts  # noqa: E402
from pharl_lib.physics.labels import window_labels  # noqa: E402
from pharl_lib.pipeline.evaluation_world import eval_world_config  # noqa: E402

FURNITURE = ("from_chair", "from_bed", "from_sitting")
# the H36M joint that stands for each trunk / head body of the humanoid, and the height (m) above which a
# contact of that body is taken to be with furniture (a seat or a bed top), not with the floor: lying on the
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


def first_contact(records, window_only: bool) -> float | None:
    t = [r["t_start"] for r in records if r["group"] in ("trunk", "head") and r.get("impulse", 0) > 0
         and (not window_only or r.get("source", "window") == "window")]
    return min(t) if t else None


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=2000, help="the selection world's generator seed")
    ap.add_argument("--sim", default="B", choices=sorted(SIMS), help="label_study's simulation setting (B: cpu's)")
    args = ap.parse_args(argv)
    cpu = load_config("cpu")
    cfg = copy.deepcopy(cpu)
    cfg.eval_world.seed = args.seed
    w = eval_world_config(cfg)
    for k, v in SIMS[args.sim].items():
        setattr(w.physics, k, v)
    w.physics.head_clearance_m = ANNOTATE
    idx = pipeline.benchmark(w, progress=False)
    win = pipeline.windows(w, idx)
    fall = dict(zip(idx.traj_id, idx.fall.astype(bool)))
    con = pipeline.read_contacts(pipeline.contacts(w, idx, win, progress=False), win.traj_id.unique())
    lab = window_labels(win, con, fall, threshold=cpu.physics.impulse_threshold,
                        head_clearance=cpu.physics.head_clearance_m)
    lab = pd.concat([lab, pipeline.gt_labels(w, idx, win).loc[lab.index]], axis=1)
    init = {r.traj_id: json.loads(r.meta).get("initiation") for r in idx.itertuples()}
    lab["furniture"] = lab.traj_id.map(init).isin(FURNITURE) & lab.traj_id.map(fall)
    print(f"selection world {args.seed}, simulation {args.sim}: {len(lab)} windows; union confusion (rows the truth, S / T / H):")
    print(agreement(lab.gt_union, lab.union)["confusion"])
    # first trunk/head contact of the labeller's tracking run against the truth's, per fall
    gt = pipeline.simfall_ground_truth(w, idx)
    err = {t: (p - g) for t in idx.traj_id[idx.fall.astype(bool)]
           if (g := first_contact(gt[t]["records"], False)) is not None
           and (p := first_contact(con[t]["records"], True)) is not None}
    e = np.array(list(err.values()))
    print(f"first contact, pipeline - truth over {len(e)} falls: median {np.median(e):+.3f} s, quartiles "
          f"{np.percentile(e, 25):+.3f} / {np.percentile(e, 75):+.3f} s")
    lab["k"] = lab.groupby("traj_id").cumcount()
    off = (lab[lab.union >= 1].groupby("traj_id").k.min() - lab[lab.gt_union >= 1].groupby("traj_id").k.min()).dropna()
    print("first window with a contact, pipeline - truth (windows: falls):", off.value_counts().sort_index().to_dict())
    by_init = pd.Series(err).groupby(pd.Series({t: init[t] for t in err}))
    print(by_init.agg(["count", "median", lambda s: float((s > 0.25).mean())]).round(3).to_string())
    for name, m in (("furniture-initiated falls", lab.furniture), ("other falls", ~lab.furniture & lab.traj_id.map(fall))):
        x = lab[m]
        cell = lambda a, b: int(((x.gt_union == a) & (x.union == b)).sum())  # noqa: E731
        print(f"{name}: {x.traj_id.nunique()} falls, T->S {cell(1, 0)}, S->T {cell(0, 1)}, H->T {cell(2, 1)}, "
              f"T->H {cell(1, 2)}")
    # the truth with its furniture contacts dropped (a diagnostic of the ground truth's definition; nothing reads it)
    fps = dict(zip(idx.traj_id, idx.fps.astype(float)))
    floor = {t: floor_records(g["records"], g["joints"], g["fps"]) for t, g in gt.items()}
    dropped = sum(len(g["records"]) - len(floor[t]) for t, g in gt.items())
    fl = window_labels(win[win.traj_id.isin(floor)], gt_contacts(floor, win, fps, w.physics.horizon_s), fall,
                       threshold=0.0, prefix="gt_")
    lab["gt_floor"] = fl.gt_union.reindex(lab.index)
    print(f"floor-only truth: {dropped} trunk / head records above {FLOOR_HEIGHT} m dropped; "
          f"{int((lab.gt_floor != lab.gt_union).sum())} windows change class")
    for name, x in (("all windows", lab), ("without furniture-initiated falls", lab[~lab.furniture]),
                    ("against the floor-only truth", lab.assign(gt_union=lab.gt_floor))):
        sc = scores(x.union.to_numpy(), x.gt_union.to_numpy(), x.traj_id.to_numpy(), x.traj_id.map(fall).to_numpy(bool))
        print(f"{name}: macro-F1 {sc['macro_f1']:.3f}, Head precision {sc['head_precision']:.2f}, "
              f"recall {sc['head_recall']:.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
