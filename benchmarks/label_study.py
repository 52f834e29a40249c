"""The label study: labelling settings scored against SimFall's ground truth on selection worlds only.

For each selection world (a 300-trajectory SimFall draw of the `cpu` profile with its own generator seed,
never the evaluation world's) and each simulation setting (timestep and IK iterations), the contacts stage
runs once with the head-clearance annotation on; every head-clearance height and impulse threshold is then
a relabelling of the same contacts. Printed and written per row: union macro-F1 against ``gt_union``, Head
precision and recall (windows), Trunk recall, the share of falls with a Head window (pipeline and truth),
the contacts stage's seconds of video per CPU-second (its own ``meta.cpu_s``), and the confusion matrix.

    PHARL_ARTIFACTS=<cpu artifacts> MUJOCO_GL=egl .venv/bin/python benchmarks/label_study.py \
        [--seeds 2000,2001] [--sims A,B] [--out CSV]

The chosen row is the `cpu` profile's (pharl_lib/config.py; docs/pose.md §8). ``--sims`` also takes the
tracking levers of :data:`LEVERS` on top of B; ``--levers`` runs B and all of them and writes
``figures/02_label_levers.csv``. ``--ceiling`` runs B and the settings of :data:`CEILING` (the labeller given
SimFall's true motion, stiffer PD tracking) with the `cpu` head check and without, and adds the in-window
score (the tracking run's ``window`` labels against ``gt_window``) and the scores against the floor-only truth
(:func:`floor_records`); it writes ``figures/02_label_ceiling.csv`` (docs/pose.md §8).
"""
from __future__ import annotations

import argparse
import copy
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

from pharl_lib import load_config, paths, pipeline  # noqa: E402
from pharl_lib.motion import J  # noqa: E402
from pharl_lib.outcomes import HEAD, TRUNK  # noqa: E402
from pharl_lib.physics.fidelity import agreement, gt_contacts  # noqa: E402
from pharl_lib.physics.labels import window_labels  # noqa: E402
from pharl_lib.pipeline.evaluation_world import eval_world_config  # noqa: E402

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
CEILING_RULES = ((0.0, 0.0), (0.20, 0.0))      # (head clearance m, threshold N·s): no check, and the `cpu` rule
CLEARANCES = (0.0, 0.15, 0.20, 0.25, 0.30)     # m; 0 = off
THRESHOLDS = (0.0, 5.0, 10.0, 15.0, 20.0)      # N·s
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


def world_rows(seed: int, sims: list[str], rules=None, ceiling: bool = False) -> list[dict]:
    """One row per setting of ``sims`` and (head clearance, threshold) rule (default every pair of
    :data:`CLEARANCES` x :data:`THRESHOLDS`); ``ceiling`` adds the in-window and floor-only scores."""
    cfg = load_config("cpu")
    cfg.eval_world.seed = seed
    w = eval_world_config(cfg)
    idx = pipeline.benchmark(w, progress=False)
    win = pipeline.windows(w, idx)
    fall_of = dict(zip(idx.traj_id, idx.fall.astype(bool)))
    gt = pipeline.gt_labels(w, idx, win)
    floor = floor_truth(w, idx, win, fall_of)[0] if ceiling else None
    rules = rules or [(hc, th) for hc in CLEARANCES for th in THRESHOLDS]
    rows = []
    for sim in sims:
        c = setting_config(w, sim)
        cdir = pipeline.contacts(c, idx, win, progress=False)
        con = pipeline.read_contacts(cdir, win.traj_id.unique())
        metas = [e["meta"] for e in con.values() if e and "cpu_s" in e.get("meta", {})]
        rate = sum(m["n_frames"] / m["fps"] for m in metas) / sum(m["cpu_s"] for m in metas)
        for hc, th in rules:
            lab = window_labels(win, con, fall_of, threshold=th, head_clearance=hc or None)
            g = gt.loc[lab.index, "gt_union"].to_numpy()
            tr, fl = lab.traj_id.to_numpy(), lab.traj_id.map(fall_of).to_numpy(bool)
            row = {"world_seed": seed, "sim": sim, **SIMS[sim], "head_clearance_m": hc, "impulse_threshold": th,
                   "windows": len(lab), "video_s_per_cpu_s": rate, **scores(lab.union.to_numpy(), g, tr, fl)}
            if ceiling:
                inw = scores(lab.window.to_numpy(), gt.loc[lab.index, "gt_window"].to_numpy(), tr, fl)
                flo = scores(lab.union.to_numpy(), floor.loc[lab.index].to_numpy(), tr, fl)
                row.update({"window_macro_f1": inw["macro_f1"], "window_head_precision": inw["head_precision"],
                            "window_head_recall": inw["head_recall"], "floor_macro_f1": flo["macro_f1"],
                            "floor_head_precision": flo["head_precision"], "floor_head_recall": flo["head_recall"]})
            rows.append(row)
    return rows


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", default="2000,2001", help="selection worlds' generator seeds")
    ap.add_argument("--sims", default="A,B", help=f"simulation settings among {sorted(SIMS)}")
    ap.add_argument("--levers", action="store_true",
                    help="B and the tracking levers of LEVERS on top of it (writes figures/02_label_levers.csv)")
    ap.add_argument("--ceiling", action="store_true",
                    help="B and the settings of CEILING, with the in-window and floor-only scores "
                         "(writes figures/02_label_ceiling.csv)")
    ap.add_argument("--out", default=None, help="CSV path (default: figures/02_label_study.csv)")
    args = ap.parse_args(argv)
    if args.levers and args.ceiling:
        raise SystemExit("--levers and --ceiling write different tables: run them one at a time")
    if args.levers:
        args.sims = ",".join(["B", *LEVERS])
    if args.ceiling:
        args.sims = ",".join(["B", *CEILING])
    t = time.time()
    seeds = [int(s) for s in args.seeds.split(",")]
    eval_seed = load_config("cpu").eval_world.seed
    if eval_seed in seeds:
        raise SystemExit(f"seed {eval_seed} is the evaluation world's: settings are chosen on selection worlds only")
    df = pd.DataFrame([r for s in seeds for r in world_rows(s, args.sims.split(","),
                                                            CEILING_RULES if args.ceiling else None, args.ceiling)])
    if args.out:
        df.to_csv(args.out, index=False, float_format="%.4f")
    elif args.levers:
        df.to_csv(paths.figures_dir() / "02_label_levers.csv", index=False, float_format="%.4f")
    elif args.ceiling:
        df.to_csv(paths.figures_dir() / "02_label_ceiling.csv", index=False, float_format="%.4f")
    else:
        df.to_csv(paths.figures_dir() / "02_label_study.csv", index=False, float_format="%.4f")
    cols = ["macro_f1", "head_precision", "head_recall", "head_among_falls", "video_s_per_cpu_s"]
    if args.ceiling:
        cols += ["window_macro_f1", "floor_macro_f1", "floor_head_recall"]
    mean = df.groupby(["sim", "head_clearance_m", "impulse_threshold"])[cols].mean()
    pd.set_option("display.width", 200)
    print(f"{len(seeds)} selection worlds ({args.seeds}), {time.time() - t:.0f} s; mean over the worlds:")
    print(mean.round(3).to_string())
    name = "02_label_levers.csv" if args.levers else "02_label_ceiling.csv" if args.ceiling else "02_label_study.csv"
    print(f"wrote {args.out or paths.figures_dir() / name}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
