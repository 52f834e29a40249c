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
``figures/02_label_levers.csv`` (docs/pose.md §8).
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
from pharl_lib.outcomes import HEAD, TRUNK  # noqa: E402
from pharl_lib.physics.fidelity import agreement  # noqa: E402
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
SIMS.update({k: {**SIMS["B"], **v} for k, v in LEVERS.items()})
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


def world_rows(seed: int, sims: list[str]) -> list[dict]:
    cfg = load_config("cpu")
    cfg.eval_world.seed = seed
    w = eval_world_config(cfg)
    idx = pipeline.benchmark(w, progress=False)
    win = pipeline.windows(w, idx)
    fall_of = dict(zip(idx.traj_id, idx.fall.astype(bool)))
    gt = pipeline.gt_labels(w, idx, win)
    rows = []
    for sim in sims:
        c = copy.deepcopy(w)
        for k, v in SIMS[sim].items():
            setattr(c.physics, k, v)
        c.physics.head_clearance_m = ANNOTATE     # annotates every head record; the rule is applied below
        cdir = pipeline.contacts(c, idx, win, progress=False)
        con = pipeline.read_contacts(cdir, win.traj_id.unique())
        metas = [e["meta"] for e in con.values() if e and "cpu_s" in e.get("meta", {})]
        rate = sum(m["n_frames"] / m["fps"] for m in metas) / sum(m["cpu_s"] for m in metas)
        for hc in CLEARANCES:
            for th in THRESHOLDS:
                lab = window_labels(win, con, fall_of, threshold=th, head_clearance=hc or None)
                g = gt.loc[lab.index, "gt_union"].to_numpy()
                rows.append({"world_seed": seed, "sim": sim, **SIMS[sim], "head_clearance_m": hc,
                             "impulse_threshold": th, "windows": len(lab), "video_s_per_cpu_s": rate,
                             **scores(lab.union.to_numpy(), g, lab.traj_id.to_numpy(),
                                      lab.traj_id.map(fall_of).to_numpy(bool))})
    return rows


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", default="2000,2001", help="selection worlds' generator seeds")
    ap.add_argument("--sims", default="A,B", help=f"simulation settings among {sorted(SIMS)}")
    ap.add_argument("--levers", action="store_true",
                    help="B and the tracking levers of LEVERS on top of it (writes figures/02_label_levers.csv)")
    ap.add_argument("--out", default=None, help="CSV path (default: figures/02_label_study.csv)")
    args = ap.parse_args(argv)
    if args.levers:
        args.sims = ",".join(["B", *LEVERS])
    t = time.time()
    seeds = [int(s) for s in args.seeds.split(",")]
    eval_seed = load_config("cpu").eval_world.seed
    if eval_seed in seeds:
        raise SystemExit(f"seed {eval_seed} is the evaluation world's: settings are chosen on selection worlds only")
    df = pd.DataFrame([r for s in seeds for r in world_rows(s, args.sims.split(","))])
    if args.out:
        df.to_csv(args.out, index=False, float_format="%.4f")
    elif args.levers:
        df.to_csv(paths.figures_dir() / "02_label_levers.csv", index=False, float_format="%.4f")
    else:
        df.to_csv(paths.figures_dir() / "02_label_study.csv", index=False, float_format="%.4f")
    mean = (df.groupby(["sim", "head_clearance_m", "impulse_threshold"])
              [["macro_f1", "head_precision", "head_recall", "head_among_falls", "video_s_per_cpu_s"]].mean())
    pd.set_option("display.width", 200)
    print(f"{len(seeds)} selection worlds ({args.seeds}), {time.time() - t:.0f} s; mean over the worlds:")
    print(mean.round(3).to_string())
    name = "02_label_levers.csv" if args.levers else "02_label_study.csv"
    print(f"wrote {args.out or paths.figures_dir() / name}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
