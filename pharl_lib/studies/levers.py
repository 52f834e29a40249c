"""The lever study: what makes the representation carry physics rather than trajectory identity.

Each lever changes one thing against a common starting point and trains PHARL (and, for the input
levers, motion-only ``vanilla``) for seed 0. Every variant is scored on the *selection world*: a SimFall
draw with its own generator seed (:data:`SELECTION_WORLD_SEED`), used only to choose settings, never for
the numbers the artifact reports (those come from the evaluation world, ``eval_world.seed``). Measured per
variant: Spearman rho and POA against the pipeline's ``union`` labels and rho against the generator's
``gt_union``, the contact and fall probes, the share of windows whose nearest neighbour is in their own
trajectory, the class means along the severity axis, and the training cost.

``python -m pharl_lib.studies.levers`` runs the variants that are missing (cached like every run) and
writes ``figures/03_lever_study.{csv,md,tex}``; notebook 03 shows the table.
"""
from __future__ import annotations

import argparse
import copy
import time

import pandas as pd

from .. import pipeline
from ..config import load_config
from ..outcomes import CLASS_NAMES
from .selection import SELECTION_WORLD_SEED, STUDY_LABELLING, deep_merge, job_arguments

# The study's starting point, pinned so that its runs keep their keys when the `cpu` profile moves on
# (the profile was set from this study: docs/design.md §9). The study is cumulative: the levers after the
# variance term build on the person crop and the variance term it chose.
# The `cpu` profile of that time: 140 training trajectories, lr 1e-4 constant, tau_p 0.2, minimum validation loss.
LEVER_COUNTS = {"caucafall": [13, 13], "gmdcsa24": [20, 20], "le2i": [32, 16], "urfd": [16, 10]}
STUDY_BASE = {**STUDY_LABELLING, "simfall": {"counts": LEVER_COUNTS}, "windows": {"fps": 8.0}, "clips": {"width": 64, "height": 48},
              "train": {"width_mult": 0.25, "epochs": 10, "warmup_epochs": 2, "var_on": "p",
                        "augment": "default", "lr": 1e-4, "lr_schedule": "constant", "lr_warmup_frac": 0.0,
                        "tau_p": 0.2, "checkpoint": "min_val_loss", "channels_last": False,
                        "lambda_phys": 1.0, "phys_anchors": "contact"}}
CROP = {"clips": {"crop": "person"}}
CHOSEN = deep_merge(CROP, {"train": {"var_on": "z"}})      # person crop, L_var on sqrt(D) z
FPS4 = deep_merge(CHOSEN, {"windows": {"fps": 4.0}})
CPU_COST = deep_merge(FPS4, {"train": {"epochs": 5, "warmup_epochs": 1}})   # the cost levers' choice
CPU = deep_merge(CPU_COST, {"train": {"augment": "posture"}})               # the `cpu` profile this study set

# (variant, lever, overrides on the study's starting point, methods)
LEVERS: list[tuple[str, str, dict, tuple[str, ...]]] = [
    ("full frame 64x48", "input", {"clips": {"crop": "full"}}, ("pharl", "vanilla")),
    ("person crop 64x48", "input", CROP, ("pharl", "vanilla")),
    ("person crop, L_var on sqrt(D) z", "variance term", CHOSEN, ("pharl",)),
    ("person crop 96x72", "clip resolution", deep_merge(CHOSEN, {"clips": {"width": 96, "height": 72}}),
     ("pharl",)),
    ("person crop, 4 frames per window", "frames per window", FPS4, ("pharl",)),
    ("person crop, 20 epochs", "epochs", deep_merge(CHOSEN, {"train": {"epochs": 20, "warmup_epochs": 4}}),
     ("pharl",)),
    ("person crop, 2x training trajectories", "training trajectories",
     deep_merge(CHOSEN, {"simfall": {"counts": {"caucafall": [26, 26], "gmdcsa24": [40, 40], "le2i": [64, 32],
                                                "urfd": [32, 20]}}}), ("pharl",)),
    ("person crop, strong colour/crop augmentation", "appearance variety",
     deep_merge(CHOSEN, {"train": {"augment": "strong"}}), ("pharl",)),
    # the cost levers: what the 90-minute `make paper` can afford (42 runs on two cores)
    ("person crop, 4 frames, width 1/8", "cost", deep_merge(FPS4, {"train": {"width_mult": 0.125}}),
     ("pharl", "vanilla")),
    ("person crop, 4 frames, 5 epochs", "cost", CPU_COST, ("pharl", "vanilla")),
    # after the cost levers: views that keep the body's geometry in the crop (the `cpu` profile)
    ("4 frames, 5 epochs, posture-preserving views (cpu profile)", "view geometry", CPU, ("pharl", "vanilla")),
]


def variant_config(overrides: dict, threads: int | None = None):
    """The study's starting point (:data:`STUDY_BASE` on the `cpu` profile) with ``overrides``, scored on the
    selection world (same size as the training world). ``threads`` sets torch's thread count (not part of
    any key)."""
    start = deep_merge(STUDY_BASE, {"eval_world": {"seed": SELECTION_WORLD_SEED,
                                                   "counts": copy.deepcopy(LEVER_COUNTS)}})
    if threads:
        start = deep_merge(start, {"train": {"num_threads": int(threads)}})
    return load_config("cpu", deep_merge(start, overrides))


def _row(variant: str, lever: str, method: str, m: dict) -> dict:
    best = m["best"]
    u, g = best["union"]["world"], best.get("gt_union", {}).get("world", {})
    cm = u["category_means"]
    means = [cm.get(c, {}).get("mean", float("nan")) for c in CLASS_NAMES]
    hist = m["train"].get("history", [])
    return {
        "lever": lever, "variant": variant, "method": method,
        "spearman_rho": u["metrics"]["spearman_rho"], "spearman_rho_lo": u["ci"]["spearman_rho"]["lo"],
        "spearman_rho_hi": u["ci"]["spearman_rho"]["hi"], "poa_macro": u["metrics"]["poa_macro"],
        "rho_gt": g.get("metrics", {}).get("spearman_rho", float("nan")),
        "contact_auc": u["metrics"]["contact_auc"], "fall_auc": u["metrics"]["fall_auc"],
        "same_traj_nn": best["same_trajectory_nn"]["world"],
        "mean_S": means[0], "mean_T": means[1], "mean_H": means[2],
        "ordered": bool(means[0] < means[1] < means[2]),
        "train_s": pipeline.train_seconds(m),     # the epochs' seconds: right for a re-evaluated run too
        "windows_per_s": (sum(h["windows_per_s"] for h in hist) / len(hist)) if hist else float("nan"),
        "var_hinge_last": hist[-1].get("var", float("nan")) if hist else float("nan"),
    }


def run_levers(progress: bool = False, only: str | None = None, part: tuple[int, int] = (0, 1),
               threads: int | None = None, collect: bool = False, seed: int = 0) -> pd.DataFrame:
    """Train and score every variant (cached); one row per (variant, method).

    ``part = (k, n)`` runs only every n-th (variant, method) job starting at k, so n processes with one
    torch thread each can share the machine (on 2 cores that is faster than one 2-thread process when
    anything else runs: OpenMP barriers stall whenever one thread is preempted). ``collect`` trains
    nothing: variants without a finished run get a row marked ``not run``. ``seed`` other than 0 re-runs
    variants with another training seed, to see how far one seed's row can be trusted.
    """
    rows = []
    jobs = [(v, lv, ov, m) for v, lv, ov, ms in LEVERS for m in ms if not only or only in v]
    for j, (variant, lever, overrides, method) in enumerate(jobs):
        if j % part[1] != part[0]:
            continue
        cfg = variant_config(overrides, threads)
        if collect and not pipeline.is_evaluated(cfg, method, seed):
            status = "trained" if (pipeline.run_dir(cfg, method, seed) / "result.json").exists() else "not run"
            rows.append({"lever": lever, "variant": variant, "method": method, "status": status})
            continue
        t0 = time.time()
        m = pipeline.train(cfg, method, seed, progress=progress)
        rows.append({**_row(variant, lever, method, m), "status": "done"})
        print(f"{variant:45s} {method:8s} rho {rows[-1]['spearman_rho']:+.3f} POA {rows[-1]['poa_macro']:.3f} "
              f"nn {rows[-1]['same_traj_nn']:.2f} ({time.time() - t0:.0f} s)", flush=True)
    return pd.DataFrame(rows)


def main(argv=None) -> int:
    from ..evaluation.tables import write_table

    ap = argparse.ArgumentParser(prog="python -m pharl_lib.studies.levers", description=__doc__.splitlines()[0])
    job_arguments(ap, "variants")
    ap.add_argument("--no-table", action="store_true", help="do not write figures/03_lever_study.*")
    ap.add_argument("--seed", type=int, default=0, help="training seed (the committed table is seed 0)")
    args = ap.parse_args(argv)
    k, n = args.part
    df = run_levers(only=args.only, part=(k, n), threads=args.threads, collect=args.collect, seed=args.seed)
    if not args.no_table and args.only is None and n == 1 and args.seed == 0:
        write_table(df, "03_lever_study", best={"spearman_rho": "max", "poa_macro": "max", "rho_gt": "max", "same_traj_nn": "min"}, digits=3,
                    groups=None)
    print(df.round(3).to_string(index=False))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
