"""Where the `cpu` labelling's errors sit on a selection world (docs/pose.md §8): the union confusion, the
first trunk/head contact's timing against the ground truth, the falls whose first contact window comes one
window late, the continuations with the tracking run's own future, the falls that start from furniture, and
the scores against a floor-only truth (the true trunk / head contacts made above the floor dropped).

    PHARL_ARTIFACTS=<cpu artifacts> MUJOCO_GL=egl .venv/bin/python -m pharl_lib.studies.label_errors [--seed 2000] [--sim B]

Uses the contacts that :mod:`.label_study` simulated (simulation B by default, head records annotated;
``--sim B-true-motion`` gives the labeller SimFall's true motion) and labels them with the `cpu` profile's
threshold and head check.
"""
from __future__ import annotations

import argparse
import copy
import json

import numpy as np
import pandas as pd

from .. import load_config, pipeline
from ..physics.fidelity import agreement
from ..physics.labels import ideal_continuations, window_labels
from ..pipeline.evaluation_world import eval_world_config
from .labelling import FLOOR_HEIGHT, SIMS, floor_truth, scores, setting_config

FURNITURE = ("from_chair", "from_bed", "from_sitting")


def first_contact(records, window_only: bool) -> float | None:
    t = [r["t_start"] for r in records if r["group"] in ("trunk", "head") and r.get("impulse", 0) > 0
         and (not window_only or r.get("source", "window") == "window")]
    return min(t) if t else None


def report(name: str, lab: pd.DataFrame, fall: dict) -> None:
    """Print the union labels' macro-F1 and Head precision / recall against ``gt_union`` (window rows of ``lab``)."""
    sc = scores(lab.union.to_numpy(), lab.gt_union.to_numpy(), lab.traj_id.to_numpy(),
                lab.traj_id.map(fall).to_numpy(bool))
    print(f"{name}: macro-F1 {sc['macro_f1']:.3f}, Head precision {sc['head_precision']:.2f}, "
          f"recall {sc['head_recall']:.2f}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=2000, help="the selection world's generator seed")
    ap.add_argument("--sim", default="B", choices=sorted(SIMS), help="label_study's simulation setting (B: cpu's)")
    args = ap.parse_args(argv)
    cpu = load_config("cpu")
    cfg = copy.deepcopy(cpu)
    cfg.eval_world.seed = args.seed
    w = setting_config(eval_world_config(cfg), args.sim)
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
    kg = lab[lab.gt_union >= 1].groupby("traj_id").k.min()          # per fall: the truth's first contact window
    off = (lab[lab.union >= 1].groupby("traj_id").k.min() - kg).dropna()
    print("first window with a contact, pipeline - truth (windows: falls):", off.value_counts().sort_index().to_dict())
    # the falls one window late: where the truth's first contact is (inside the truth's first contact window, or
    # in the 0.5 s after it, which the truth counts as that window's continuation), where the tracking run's is,
    # and whether the labeller's continuation from that window's end has a trunk / head contact
    late = off[off == 1].index
    after, near, cont = 0, 0, 0
    for t in late:
        wk = lab[(lab.traj_id == t) & (lab.k == kg[t])].iloc[0]
        g, p = first_contact(gt[t]["records"], False), first_contact(con[t]["records"], True)
        after += g >= wk.end_s
        near += p is not None and abs(p - g) < 0.1
        cont += any(r.get("source") == "continuation" and r["boundary_frame"] == int(wk.t1)
                    and r["group"] in ("trunk", "head") for r in con[t]["records"])
    print(f"falls one window late: {len(late)}; the true first contact after that window's end in {after}, the "
          f"tracking run's within 0.1 s of it in {near}, a trunk / head contact in the continuation from that "
          f"window's end in {cont}")
    # the continuations with the tracking run's own future (its records within the horizon after each boundary,
    # what the truth's continuation is) added, or instead of them
    fps = dict(zip(idx.traj_id, idx.fps.astype(float)))
    for name, keep in (("continuations plus the tracking run's future", True),
                       ("the tracking run's future instead of the continuations", False)):
        new = {}
        for t, c in con.items():
            inw = [r for r in c["records"] if r.get("source") == "window"]
            fut = ideal_continuations(inw, c["meta"]["boundary_frames"], fps[t], w.physics.horizon_s)
            kept = [r for r in c["records"] if keep or r.get("source") == "window"]
            new[t] = dict(c, records=kept + fut)
        y = window_labels(win, new, fall, threshold=cpu.physics.impulse_threshold,
                          head_clearance=cpu.physics.head_clearance_m).union.reindex(lab.index)
        report(name, lab.assign(union=y), fall)
    by_init = pd.Series(err).groupby(pd.Series({t: init[t] for t in err}))
    print(by_init.agg(["count", "median", lambda s: float((s > 0.25).mean())]).round(3).to_string())
    for name, m in (("furniture-initiated falls", lab.furniture), ("other falls", ~lab.furniture & lab.traj_id.map(fall))):
        x = lab[m]
        cell = lambda a, b: int(((x.gt_union == a) & (x.union == b)).sum())  # noqa: E731
        print(f"{name}: {x.traj_id.nunique()} falls, T->S {cell(1, 0)}, S->T {cell(0, 1)}, H->T {cell(2, 1)}, "
              f"T->H {cell(1, 2)}")
    # the truth with its furniture contacts dropped (a diagnostic of the ground truth's definition; nothing reads it)
    floor, dropped = floor_truth(w, idx, win, fall)
    lab["gt_floor"] = floor.reindex(lab.index)
    print(f"floor-only truth: {dropped} trunk / head records above {FLOOR_HEIGHT} m dropped; "
          f"{int((lab.gt_floor != lab.gt_union).sum())} windows change class")
    for name, x in (("all windows", lab), ("without furniture-initiated falls", lab[~lab.furniture]),
                    ("against the floor-only truth", lab.assign(gt_union=lab.gt_floor))):
        report(name, x, fall)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
