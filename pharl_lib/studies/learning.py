"""The learning study: what makes the encoders beat their own initial weights (docs/design.md §9).

Every row trains one method (seed 0; the rows of :data:`SEED_ONE` also seed 1) on the paper-size training world (:data:`PAPER_COUNTS`, 550
trajectories split 438 / 56 / 56) with one lever moved from a common starting point (:data:`STUDY_BASE`),
and scores it on the *selection world*: a 300-trajectory SimFall draw with its own generator seed
(:data:`~.selection.SELECTION_WORLD_SEED`), used to choose settings and never for a reported number (those
come from the evaluation world, ``eval_world.seed``). Both checkpoints are scored, so every row also
shows what the checkpoint rule costs: ``best`` (minimum validation loss, the paper's) against ``final``
(the last epoch's weights).

Measured per row: Spearman rho against the pipeline's ``union`` labels (with its bootstrap interval) and
against the generator's ``gt_union``, POA, the best epoch, the last epoch's L_physics beside its chance
value, and the training seconds. A row whose run fails is kept in the table as ``failed`` with its
reason; the other rows go on.

``python -m pharl_lib.studies.learning`` runs the missing rows (cached like every run) and writes
``figures/03_learning_study.{csv,md,tex}``; notebook 03 shows the table.
"""
from __future__ import annotations

import argparse
import copy
import time
import traceback
from pathlib import Path

import numpy as np
import pandas as pd

from .. import paths, pipeline
from ..config import PAPER_COUNTS, load_config
from .selection import SELECTION_WORLD_SEED, STUDY_LABELLING, deep_merge, failure_reason, job_arguments

# The study's starting point, pinned so its runs keep their keys when the `cpu` profile moves on: the
# paper's counts, two epochs (about the old profile's steps, 308), the lr and warm-ups the old profile had.
STUDY_BASE = {
    **copy.deepcopy(STUDY_LABELLING),
    "simfall": {"counts": copy.deepcopy(PAPER_COUNTS)},
    "train": {"epochs": 2, "lr": 1e-4, "lr_schedule": "constant", "lr_warmup_frac": 0.0, "warmup_epochs": 1,
              "lambda_phys": 1.0, "tau_p": 0.2, "phys_form": "sum", "traj_pos_dt_s": 0.0, "checkpoint": "min_val_loss",
              "phys_anchors": "contact",
              "channels_last": True},      # NHWC: 1.38x the windows/s (benchmarks/README.md), keys nothing
    "evaluation": {"checkpoints": ["best", "final"]},
}
COSINE = {"train": {"lr": 1e-3, "lr_schedule": "cosine", "lr_warmup_frac": 0.1}}
TAU_P = deep_merge(COSINE, {"train": {"tau_p": 0.1}})


def anchors_all(lambda_phys: float, warmup_epochs: int = 0) -> dict:
    """:data:`TAU_P` with every labelled window an anchor of L_physics (``train.phys_anchors = "all"``)."""
    return deep_merge(TAU_P, {"train": {"phys_anchors": "all", "lambda_phys": float(lambda_phys),
                                        "warmup_epochs": int(warmup_epochs)}})


ANCHORS = anchors_all(25.0)       # the `cpu` profile's physics term (stage 5)
BASELINE_ROWS = ("random", "supervised", "pharl", "vanilla", "vanilla-var")
BASELINES = ("vanilla", "hnm", "bt", "simsiam", "cd", "mgc")      # the paper's Table 2 rows but PHARL

# (variant, lever, overrides on the starting point, methods). Stage 1 moves the optimiser; stage 2 moves
# one physics or positives lever on top of the cosine schedule.
ROWS: list[tuple[str, str, dict, tuple[str, ...]]] = [
    ("start: lr 1e-4 constant, 2 epochs", "start", {}, BASELINE_ROWS),
    ("lr 1e-3, 10% warm-up, cosine", "lr schedule", COSINE, ("supervised", "pharl", "vanilla", "vanilla-var")),
    ("lr 3e-4, 10% warm-up, cosine", "lr schedule", deep_merge(COSINE, {"train": {"lr": 3e-4}}),
     ("supervised", "pharl")),
    ("cosine 1e-3, trajectory positives within 1 s", "trajectory positives",
     deep_merge(COSINE, {"train": {"traj_pos_dt_s": 1.0}}), ("pharl", "vanilla", "vanilla-var")),
    ("cosine 1e-3, no lambda_phys warm-up", "lambda_phys warm-up",
     deep_merge(COSINE, {"train": {"warmup_epochs": 0}}), ("pharl",)),
    ("cosine 1e-3, lambda_phys 2", "lambda_phys", deep_merge(COSINE, {"train": {"lambda_phys": 2.0}}), ("pharl",)),
    ("cosine 1e-3, tau_p 0.1", "tau_p", TAU_P, ("pharl", "vanilla-var")),
    ("cosine 1e-3, L_physics as SupCon L_out", "physics form",
     deep_merge(COSINE, {"train": {"phys_form": "out"}}), ("pharl",)),
    ("cosine 1e-3, 4 epochs", "steps", deep_merge(COSINE, {"train": {"epochs": 4}}), ("supervised", "pharl")),
    # stage 3: the best stage-2 lever (tau_p 0.1) combined, and the steps the budget allows
    ("cosine 1e-3, tau_p 0.1, positives within 1 s", "combined",
     deep_merge(TAU_P, {"train": {"traj_pos_dt_s": 1.0}}), ("pharl",)),
    ("cosine 1e-3, tau_p 0.1, 3 epochs", "steps", deep_merge(TAU_P, {"train": {"epochs": 3}}),
     ("pharl", "supervised", "vanilla", "vanilla-var")),
    # stage 4: what else might let the contrastive encoders learn, on the stage-3 profile
    ("cosine 1e-3, tau_p 0.1, strong augmentation", "augmentation", deep_merge(TAU_P, {"train": {"augment": "strong"}}),
     ("pharl", "vanilla-var", "supervised")),
    ("cosine 1e-3, tau_p 0.1, default augmentation", "augmentation",
     deep_merge(TAU_P, {"train": {"augment": "default"}}), ("pharl",)),
    ("cosine 1e-3, tau_p 0.1, motion tau 0.5", "tau", deep_merge(TAU_P, {"train": {"tau": 0.5}}),
     ("pharl", "vanilla-var")),
    ("cosine 1e-3, tau_p 0.1, bank 256", "bank", deep_merge(TAU_P, {"train": {"bank_size": 256}}), ("pharl",)),
    ("cosine 1e-3, tau_p 0.1, bank 4096", "bank", deep_merge(TAU_P, {"train": {"bank_size": 4096}}),
     ("pharl", "vanilla-var")),
    ("cosine 1e-3, tau_p 0.05", "tau_p", deep_merge(COSINE, {"train": {"tau_p": 0.05}}), ("pharl",)),
    ("cosine 1e-3, tau_p 0.1, lambda_var 4", "lambda_var", deep_merge(TAU_P, {"train": {"lambda_var": 4.0}}),
     ("pharl", "vanilla-var")),
    ("cosine 1e-3, tau_p 0.1, lambda_phys 4", "lambda_phys", deep_merge(TAU_P, {"train": {"lambda_phys": 4.0}}),
     ("pharl",)),
    ("cosine 1e-3, tau_p 0.1, L_physics alone (lambda_phys 100, no warm-up)", "physics alone",
     deep_merge(TAU_P, {"train": {"lambda_phys": 100.0, "warmup_epochs": 0}}), ("pharl",)),
    # stage 5: every labelled window an anchor of L_physics (a documented deviation), and its weight
    ("cosine 1e-3, physics anchors all", "physics anchors", deep_merge(COSINE, {"train": {"phys_anchors": "all"}}),
     ("pharl",)),
    ("cosine 1e-3, tau_p 0.1, physics anchors all", "physics anchors", anchors_all(1.0, 1), ("pharl",)),
    ("cosine 1e-3, tau_p 0.1, physics anchors all, lambda_phys 2", "physics anchors", anchors_all(2.0, 1), ("pharl",)),
    ("cosine 1e-3, tau_p 0.1, physics anchors all, lambda_phys 10", "physics anchors", anchors_all(10.0, 1),
     ("pharl",)),
    ("cosine 1e-3, tau_p 0.1, physics anchors all, lambda_phys 4, no warm-up", "physics anchors",
     anchors_all(4.0), ("pharl",)),
    ("cosine 1e-3, tau_p 0.1, physics anchors all, lambda_phys 10, no warm-up", "physics anchors",
     anchors_all(10.0), ("pharl",)),
    ("cosine 1e-3, tau_p 0.1, physics anchors all, lambda_phys 25, no warm-up", "physics anchors", ANCHORS,
     ("pharl",)),
    ("cosine 1e-3, tau_p 0.1, L_physics alone, physics anchors all", "physics alone", anchors_all(100.0),
     ("pharl",)),
    # stage 6: the six baselines on the `cpu` profile's schedule (ANCHORS; no baseline reads its physics
    # settings), against the untrained encoder, and with a tenth of the lr, which keeps them nearer their
    # initial weights
    ("baselines: the cpu schedule (cosine 1e-3)", "baselines", ANCHORS, ("random",) + BASELINES),
    ("baselines: cosine 1e-4", "baselines", deep_merge(ANCHORS, {"train": {"lr": 1e-4}}), BASELINES),
    # the views: every method shares PHARL's posture-preserving views (train.augment = posture); the usual
    # random resized crop, and the strong preset self-supervised methods are usually trained with
    ("baselines: default augmentation (random resized crop)", "baselines",
     deep_merge(ANCHORS, {"train": {"augment": "default"}}), BASELINES),
    ("baselines: strong augmentation", "baselines", deep_merge(ANCHORS, {"train": {"augment": "strong"}}),
     BASELINES),
    # three times the steps (924): whether the baselines move towards their initial weights' score, or further off
    ("baselines: 6 epochs (3x the steps)", "baselines", deep_merge(ANCHORS, {"train": {"epochs": 6}}), BASELINES),
    # the same runs read out before the projection head (evaluation.features = "h"): re-scored, not retrained
    ("baselines: the cpu schedule, scored on the backbone features h", "baselines",
     deep_merge(ANCHORS, {"evaluation": {"features": "h"}}), ("random",) + BASELINES + ("pharl",)),
]
STAGES = {"augmentation": 4, "tau": 4, "bank": 4, "lambda_var": 4, "physics alone": 4, "physics anchors": 5,
          "baselines": 6}
# rows re-run with training seed 1, to see how far one seed's row can be trusted
SEED_ONE = {"start: lr 1e-4 constant, 2 epochs": ("random",), "lr 1e-3, 10% warm-up, cosine": BASELINE_ROWS,
            "cosine 1e-3, tau_p 0.1": BASELINE_ROWS, "cosine 1e-3, tau_p 0.1, strong augmentation": ("pharl",),
            "cosine 1e-3, tau_p 0.05": ("pharl",), "cosine 1e-3, tau_p 0.1, bank 4096": ("pharl",), "cosine 1e-3, tau_p 0.1, lambda_var 4": ("pharl",),
            "cosine 1e-3, tau_p 0.1, lambda_phys 4": ("pharl",),
            "cosine 1e-3, tau_p 0.1, physics anchors all": ("pharl",),
            "cosine 1e-3, tau_p 0.1, physics anchors all, lambda_phys 25, no warm-up": ("pharl",),
            "cosine 1e-3, tau_p 0.1, L_physics alone, physics anchors all": ("pharl",),
            "baselines: 6 epochs (3x the steps)": ("simsiam",)}
# rows run with training seed 2 too: lambda_phys 25 (the `cpu` profile) against 100, which the two seeds
# above leave level
SEED_TWO = {"cosine 1e-3, tau_p 0.1, physics anchors all, lambda_phys 25, no warm-up": ("pharl",),
            "cosine 1e-3, tau_p 0.1, L_physics alone, physics anchors all": ("pharl",)}

COLUMNS = ["stage", "lever", "variant", "method", "seed", "status", "rho", "rho_lo", "rho_hi", "rho_gt", "poa",
           "rho_final", "rho_gt_final", "best_epoch", "epochs", "phys_last", "phys_chance", "train_s", "reason"]


def row_config(overrides: dict, threads: int | None = None):
    """The `cpu` profile with :data:`STUDY_BASE`, the selection world and ``overrides`` (validated: a lever
    out of its range raises :class:`~pharl_lib.config.ConfigError` naming the field). ``threads`` sets torch's
    thread count (no key reads it)."""
    start = deep_merge(STUDY_BASE, {"eval_world": {"seed": SELECTION_WORLD_SEED,
                                                   "counts": copy.deepcopy(load_config("cpu").eval_world.counts)}})
    if threads:
        start = deep_merge(start, {"train": {"num_threads": int(threads)}})
    return load_config("cpu", deep_merge(start, overrides))


def _metric(m: dict, ckpt: str, target: str, key: str = "spearman_rho") -> float:
    return m.get(ckpt, {}).get(target, {}).get("world", {}).get("metrics", {}).get(key, float("nan"))


def summarise(m: dict) -> dict:
    """The study's columns from a run's ``metrics.json``."""
    u = m["best"]["union"]["world"]
    hist = m["train"].get("history", [])
    last = hist[-1] if hist else {}
    return {"rho": u["metrics"]["spearman_rho"], "rho_lo": u["ci"]["spearman_rho"]["lo"],
            "rho_hi": u["ci"]["spearman_rho"]["hi"], "rho_gt": _metric(m, "best", "gt_union"),
            "poa": u["metrics"]["poa_macro"], "rho_final": _metric(m, "final", "union"),
            "rho_gt_final": _metric(m, "final", "gt_union"), "best_epoch": m["train"].get("best_epoch", -1),
            "epochs": m["train"].get("epochs", 0), "phys_last": last.get("physics", np.nan) if "physics_chance"
            in last else np.nan, "phys_chance": last.get("physics_chance", np.nan),
            "train_s": pipeline.train_seconds(m)}


def _stage(lever: str, variant: str) -> int:
    if lever in ("start", "lr schedule"):
        return 1
    if lever in STAGES:
        return STAGES[lever]
    return 3 if "tau_p 0.1," in variant else 2


def jobs(only: str | None = None) -> list[tuple[int, str, str, dict, str, int]]:
    """``(stage, lever, variant, overrides, method, seed)`` of every row: the optimiser stage first, then
    one lever on the chosen optimiser, then the combinations, the further levers (stage 4) and the physics
    anchors (stage 5) and the baselines (stage 6), then the :data:`SEED_ONE` rows for seed 1 and the
    :data:`SEED_TWO` rows for seed 2."""
    out = [(_stage(lever, v), lever, v, ov, m, 0) for v, lever, ov, ms in ROWS for m in ms if not only or only in v]
    out = sorted(out, key=lambda j: j[0])
    return out + [(7, lv, v, ov, m, seed) for seed, rows in ((1, SEED_ONE), (2, SEED_TWO))
                  for _, lv, v, ov, m, _ in out if m in rows.get(v, ())]


def run_study(only: str | None = None, part: tuple[int, int] = (0, 1), threads: int | None = None,
              collect: bool = False, rows=None, progress: bool = False) -> pd.DataFrame:
    """Train and score every row (cached); one row per (variant, method), failed runs kept as ``failed``.

    ``part = (k, n)`` runs every n-th job from the k-th (n single-thread processes share the machine);
    ``collect`` trains nothing and marks unfinished rows ``not run``; ``rows`` replaces :func:`jobs`
    (``(stage, lever, variant, overrides, method, seed)`` tuples)."""
    out = []
    for j, (stage, lever, variant, overrides, method, seed) in enumerate(jobs(only) if rows is None else rows):
        if j % part[1] != part[0]:
            continue
        row = {"stage": stage, "lever": lever, "variant": variant, "method": method, "seed": seed}
        t0 = time.time()
        try:
            cfg = row_config(overrides, threads)
            if collect and not pipeline.is_evaluated(cfg, method, seed):
                out.append({**row, "status": "not run"})
                continue
            out.append({**row, "status": "done", **summarise(pipeline.train(cfg, method, seed, progress=progress))})
        except Exception as err:                  # a failed row is reported, the study goes on
            out.append({**row, "status": "failed", "reason": failure_reason(err)})
            traceback.print_exc()
        r = out[-1]
        print(f"{variant:46s} {method:11s} s{seed} {r['status']:7s} rho {r.get('rho', np.nan):+.3f} "
              f"gt {r.get('rho_gt', np.nan):+.3f} final {r.get('rho_final', np.nan):+.3f} "
              f"({time.time() - t0:.0f} s)", flush=True)
    return pd.DataFrame(out, columns=COLUMNS)


def keep_written(df: pd.DataFrame, written) -> pd.DataFrame:
    """``df`` with each ``not run`` row replaced by the same (variant, method, seed) row of the table at
    ``written``, when that row was done there: the rows measured in another artifacts root keep their
    numbers, and every row run here replaces its old one."""
    written = Path(written)
    if not written.exists():
        return df
    old = pd.read_csv(written)
    old = old[old.status == "done"].set_index(["variant", "method", "seed"])
    out = df.copy()
    for i, r in out.iterrows():
        key = (r["variant"], r["method"], int(r["seed"]))
        if r["status"] == "not run" and key in old.index:
            prev = old.loc[key]
            for c in COLUMNS:
                if c in prev.index:
                    out.at[i, c] = prev[c]
    return out


def main(argv=None) -> int:
    from ..evaluation.tables import write_table

    ap = argparse.ArgumentParser(prog="python -m pharl_lib.studies.learning", description=__doc__.splitlines()[0])
    job_arguments(ap, "rows")
    ap.add_argument("--keep-written", action="store_true",
                    help="fill rows not run here from the written table (rows measured in another artifacts root)")
    args = ap.parse_args(argv)
    k, n = args.part
    df = run_study(only=args.only, part=(k, n), threads=args.threads, collect=args.collect)
    if args.keep_written:
        df = keep_written(df, paths.figures_dir() / "03_learning_study.csv")
    missing = int((df.status == "not run").sum())
    if missing:          # a partial table (another artifacts root, a run missing) never replaces the written one
        print(f"{missing} of {len(df)} rows not run: figures/03_learning_study.* left as they are")
    elif args.only is None and n == 1:
        write_table(df.drop(columns=["stage"]), "03_learning_study",
                    best={"rho": "max", "rho_gt": "max", "poa": "max", "rho_final": "max"}, digits=3, groups=None)
    print(df.drop(columns=["reason"]).round(3).to_string(index=False))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
