"""The tuning grid: every Table 2 method at its best on an equal budget, chosen on the selection world.

Each method of :data:`METHODS` (the six baselines, ``vanilla-var``, PHARL's ``cpu`` variant and the paper's
``pharl-paper``, ``supervised``) trains at every cell of lr {1e-4 (the paper's), 1e-3} x epochs {2, 6}
(:data:`LRS`, :data:`EPOCHS`), once per seed (``--seeds``, default 0 and 1), from the `cpu` profile with the
*selection world* as its evaluation world (:data:`~.selection.SELECTION_WORLD_SEED`; never the evaluation
world, ``eval_world.seed``). A cell overrides ``train.lr`` and ``train.epochs`` only. Barlow Twins also
trains :data:`BT_VARIANTS`, a small extra grid on its own settings (projector dimension D, batch size B,
lambda; one moved at a time, ``learning/baselines/bt.py``), at the 2-epoch cells (:data:`BT_VARIANT_EPOCHS`).
Measured per cell: Spearman rho against ``union`` (with its bootstrap interval) and ``gt_union`` on the
selection world, the best epoch, the training seconds. A cell whose run fails is kept as ``failed`` with its
reason; the others go on. The untrained encoder (:data:`REFERENCE`) is scored beside the grid, per seed.

Each method's chosen cell (:func:`choose`) has the highest mean selection-world rho against ``union`` over
the seeds, among the cells whose every seed is done; means equal to :data:`TIE_DIGITS` decimals are a tie,
broken towards the paper's lr 1e-4, then fewer epochs, then the method's own settings (for Barlow Twins).
:func:`pharl_lib.pipeline.schedules.chosen_overrides` returns them as config overrides: what Table 2's
"each method at its best" rows train with (notebook 04; ``python -m pharl_lib train --at-best``).

``python -m pharl_lib.studies.tuning`` runs the missing cells (cached like every run) and writes
``figures/04_tuning_grid.{csv,md,tex}`` (every cell) and ``figures/04_tuning_chosen.{csv,md,tex}`` (each
method's cell). Run in parallel as ``--part 0/2`` and ``--part 1/2``, then ``--collect`` writes the tables.
"""
from __future__ import annotations

import argparse
import json
import time
import traceback
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from .. import pipeline
from ..config import load_config
from ..pipeline.schedules import CHOSEN_COLUMNS
from .selection import SELECTION_WORLD_SEED, deep_merge, failure_reason, job_arguments

METHODS = ("vanilla", "hnm", "bt", "simsiam", "cd", "mgc", "vanilla-var", "pharl", "pharl-paper", "supervised")
LRS = (1e-4, 1e-3)
EPOCHS = (2, 6)
SEEDS = (0, 1)
PAPER_LR = 1e-4
TIE_DIGITS = 3
BASE_VARIANT = "own settings"
# Barlow Twins' extra grid: D, B and lambda, each moved from what they are derived from (D = embed_dim 128,
# B = batch_size 32, lambda = 1/D): 4x the projector width, 2x the batch, the original's lambda (tuned at D 8192)
BT_VARIANTS = (("D 512", {"train": {"bt_dim": 512}}), ("B 64", {"train": {"bt_batch_size": 64}}),
               ("lambda 5e-3", {"train": {"bt_lambda": 5e-3}}))
# the epochs Barlow Twins' variants train at: the 2-epoch cells only, so the grid fits one working session on
# two cores (the 6-epoch half is three quarters of its cost)
BT_VARIANT_EPOCHS = (2,)

# the untrained encoder, scored once per seed beside the grid (no cell: it trains nothing): the initial
# weights every method starts from, on the same selection world
REFERENCE = "random"
GRID_COLUMNS = ["method", "variant", "lr", "epochs", "seed", "status", "rho", "rho_lo", "rho_hi", "rho_gt",
                "best_epoch", "train_s", "reason"]


@dataclass(frozen=True)
class Cell:
    """One run of the grid: a method at (lr, epochs), one seed, with a variant's extra overrides."""

    method: str
    lr: float
    epochs: int
    seed: int
    variant: str = BASE_VARIANT
    extra: dict = field(default_factory=dict, hash=False)

    @property
    def label(self) -> str:
        return f"{self.method} {self.variant} lr {self.lr:g} epochs {self.epochs}"

    def overrides(self) -> dict:
        """The cell's overrides of the profile: ``train.lr``, ``train.epochs`` and the variant's settings."""
        return deep_merge({"train": {"lr": float(self.lr), "epochs": int(self.epochs)}}, self.extra)


def cells(methods=METHODS, seeds=SEEDS, only: str | None = None) -> list[Cell]:
    """Every cell: the 2-epoch cells first (the cheap half), then the 6-epoch ones; within them lr, method,
    Barlow Twins' variants after its own settings, seed. ``only``: cells whose label contains the text."""
    out = []
    for epochs in EPOCHS:
        for lr in LRS:
            for m in methods:
                variants = ((BASE_VARIANT, {}),) + (BT_VARIANTS if m == "bt" and epochs in BT_VARIANT_EPOCHS else ())
                out += [Cell(m, lr, epochs, int(s), v, ov) for v, ov in variants for s in seeds]
    return [c for c in out if not only or only in c.label]


def cell_config(overrides: dict, profile: str = "cpu", threads: int | None = None):
    """``profile`` (the `cpu` profile) with the selection world as its evaluation world and ``overrides``
    (validated: a value out of range raises :class:`~pharl_lib.config.ConfigError` naming the field).
    ``threads`` sets torch's thread count (no key reads it)."""
    start = {"eval_world": {"seed": SELECTION_WORLD_SEED}}
    if threads:
        start = deep_merge(start, {"train": {"num_threads": int(threads)}})
    return load_config(profile, deep_merge(start, overrides))


def summarise(m: dict) -> dict:
    """A cell's columns from its run's ``metrics.json``: the best checkpoint on the selection world."""
    u = m["best"]["union"]["world"]
    gt = m["best"].get("gt_union", {}).get("world", {}).get("metrics", {})
    return {"rho": u["metrics"]["spearman_rho"], "rho_lo": u["ci"]["spearman_rho"]["lo"],
            "rho_hi": u["ci"]["spearman_rho"]["hi"], "rho_gt": gt.get("spearman_rho", np.nan),
            "best_epoch": m["train"].get("best_epoch", -1), "train_s": round(pipeline.train_seconds(m), 1)}


def run_study(grid: list[Cell] | None = None, part: tuple[int, int] = (0, 1), threads: int | None = None,
              collect: bool = False, profile: str = "cpu", progress: bool = False) -> pd.DataFrame:
    """Train and score every cell of ``grid`` (default :func:`cells`; cached), one row per cell; a failed
    cell is kept as ``failed`` with its reason and the others go on.

    ``part = (k, n)`` runs every n-th cell from the k-th (n processes share the machine); ``collect`` trains
    nothing and marks unfinished cells ``not run``."""
    out = []
    for j, c in enumerate(cells() if grid is None else grid):
        if j % part[1] != part[0]:
            continue
        row = {"method": c.method, "variant": c.variant, "lr": float(c.lr), "epochs": int(c.epochs), "seed": c.seed}
        t0 = time.time()
        out.append(_scored(row, c.overrides(), profile, threads, collect, progress))
        r = out[-1]
        print(f"{c.label:44s} s{c.seed} {r['status']:7s} rho {r.get('rho', np.nan):+.3f} "
              f"gt {r.get('rho_gt', np.nan):+.3f} ({time.time() - t0:.0f} s)", flush=True)
    return pd.DataFrame(out, columns=GRID_COLUMNS)


def reference_rows(seeds=SEEDS, profile: str = "cpu", threads: int | None = None) -> pd.DataFrame:
    """:data:`REFERENCE` (the untrained encoder) on the selection world, one row per seed (lr empty and
    epochs 0: nothing is trained, so ``--collect`` scores it too)."""
    rows = [_scored({"method": REFERENCE, "variant": "untrained", "lr": np.nan, "epochs": 0, "seed": int(s)},
                    {}, profile, threads) for s in seeds]
    return pd.DataFrame(rows, columns=GRID_COLUMNS)


def _scored(row: dict, overrides: dict, profile: str, threads: int | None, collect: bool = False,
            progress: bool = False) -> dict:
    """``row`` (method, seed, ...) with its run's columns on the selection world under ``overrides`` (trained
    when missing; with ``collect``, ``not run`` instead), or ``failed`` with its reason."""
    try:
        cfg = cell_config(overrides, profile, threads)
        if collect and not pipeline.is_evaluated(cfg, row["method"], row["seed"]):
            return {**row, "status": "not run"}
        return {**row, "status": "done", **summarise(pipeline.train(cfg, row["method"], row["seed"], progress=progress))}
    except Exception as err:                  # a failed cell is reported, the grid goes on
        traceback.print_exc()
        return {**row, "status": "failed", "reason": failure_reason(err)}


def _variant_overrides(method: str, variant: str) -> dict:
    return dict(BT_VARIANTS).get(variant, {}) if method == "bt" else {}


def choose(grid: pd.DataFrame, methods=None, profile: str = "cpu") -> pd.DataFrame:
    """Each method's chosen cell of a grid table (:data:`GRID_COLUMNS`) trained from ``profile``: the highest
    mean rho over seeds among cells whose every seed is done (the module docstring's tie rule), with its
    overrides as JSON. A method without a complete cell gets a ``no complete cell`` row; the reference row
    (:data:`REFERENCE`) is not a method and gets none."""
    methods = [m for m in dict.fromkeys(grid.method) if m != REFERENCE] if methods is None else list(methods)
    rows = []
    for m in methods:
        g = grid[grid.method == m]
        best = None
        for (variant, lr, epochs), c in g.groupby(["variant", "lr", "epochs"], sort=False):
            if len(c) == 0 or not (c.status == "done").all():
                continue
            key = (-round(float(c.rho.mean()), TIE_DIGITS), not np.isclose(lr, PAPER_LR), int(epochs),
                   variant != BASE_VARIANT, variant)
            if best is None or key < best[0]:
                best = (key, variant, float(lr), int(epochs), c)
        if best is None:
            rows.append({"method": m, "status": "no complete cell", "profile": profile})
            continue
        _, variant, lr, epochs, c = best
        ov = deep_merge({"train": {"lr": lr, "epochs": epochs}}, _variant_overrides(m, variant))
        rows.append({"method": m, "variant": variant, "lr": lr, "epochs": epochs, "seeds": len(c), "status": "chosen",
                     "rho": c.rho.mean(), "rho_std": c.rho.std(ddof=1), "rho_gt": c.rho_gt.mean(),
                     "rho_gt_std": c.rho_gt.std(ddof=1), "profile": profile,
                     "overrides": json.dumps(ov, sort_keys=True)})
    return pd.DataFrame(rows, columns=CHOSEN_COLUMNS)


def write_tables(grid: pd.DataFrame, out_dir=None, profile: str = "cpu") -> pd.DataFrame:
    """``figures/04_tuning_grid.*`` (every cell) and ``figures/04_tuning_chosen.*``; returns the chosen table."""
    from ..evaluation.tables import write_table

    chosen = choose(grid, profile=profile)
    write_table(grid, "04_tuning_grid", best={"rho": "max", "rho_gt": "max"}, groups=None, out_dir=out_dir)
    write_table(chosen, "04_tuning_chosen", best={"rho": "max", "rho_gt": "max"}, groups=None, out_dir=out_dir)
    return chosen


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m pharl_lib.studies.tuning", description=__doc__.splitlines()[0])
    job_arguments(ap, "cells", only_help="run only cells whose label ('METHOD VARIANT lr LR epochs E') contains this text")
    ap.add_argument("--methods", default=",".join(METHODS), help="comma-separated methods (default: all ten)")
    ap.add_argument("--seeds", default=",".join(map(str, SEEDS)), help="comma-separated training seeds")
    args = ap.parse_args(argv)
    k, n = args.part
    methods = [m for m in args.methods.split(",") if m]
    seeds = [int(s) for s in args.seeds.split(",") if s]
    df = run_study(cells(methods, seeds, args.only), part=(k, n), threads=args.threads, collect=args.collect)
    if args.only is None and k == 0:         # the untrained encoder beside the grid, in the first part
        df = pd.concat([df, reference_rows(seeds, threads=args.threads)], ignore_index=True)
    missing = int((df.status == "not run").sum())
    if missing:          # a partial table never replaces the written one
        print(f"{missing} of {len(df)} cells not run: figures/04_tuning_* left as they are")
    elif args.only is None and n == 1 and methods == list(METHODS):
        print(write_tables(df).drop(columns=["overrides"]).round(3).to_string(index=False))
    print(df.drop(columns=["reason"]).round(3).to_string(index=False))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
