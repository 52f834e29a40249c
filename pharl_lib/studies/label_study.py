"""The label study: labelling settings scored against SimFall's ground truth on selection worlds only.

For each selection world (a 300-trajectory SimFall draw of the `cpu` profile with its own generator seed,
never the evaluation world's) and each simulation setting (timestep and IK iterations), the contacts stage
runs once with the head-clearance annotation on; every head-clearance height and impulse threshold is then
a relabelling of the same contacts. Printed and written per row: union macro-F1 against ``gt_union``, Head
precision and recall (windows), Trunk recall, the share of falls with a Head window (pipeline and truth),
the contacts stage's seconds of video per CPU-second (its own ``meta.cpu_s``), and the confusion matrix.

    PHARL_ARTIFACTS=<cpu artifacts> MUJOCO_GL=egl .venv/bin/python -m pharl_lib.studies.label_study \
        [--seeds 2000,2001] [--sims A,B] [--out CSV]

The chosen row is the `cpu` profile's (pharl_lib/config/profiles.py; docs/pose.md §8). ``--sims`` also takes the
tracking levers of :data:`LEVERS` on top of B; ``--levers`` runs B and all of them and writes
``figures/02_label_levers.csv``. ``--ceiling`` runs B and the settings of :data:`CEILING` (the labeller given
SimFall's true motion, stiffer PD tracking) with the `cpu` head check and without, and adds the in-window
score (the tracking run's ``window`` labels against ``gt_window``) and the scores against the floor-only truth
(:func:`floor_records`); it writes ``figures/02_label_ceiling.csv`` (docs/pose.md §8).
"""
from __future__ import annotations

import argparse
import time

import pandas as pd

from .. import load_config, paths, pipeline
from ..physics.labels import window_labels
from ..pipeline.evaluation_world import eval_world_config
from .labelling import CEILING, LEVERS, SIMS, floor_truth, scores, setting_config

CEILING_RULES = ((0.0, 0.0), (0.20, 0.0))      # (head clearance m, threshold N·s): no check, and the `cpu` rule
CLEARANCES = (0.0, 0.15, 0.20, 0.25, 0.30)     # m; 0 = off
THRESHOLDS = (0.0, 5.0, 10.0, 15.0, 20.0)      # N·s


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
