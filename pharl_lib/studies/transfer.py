"""The transfer study: what makes encoders trained on SimFall order real falls the right way (docs/transfer.md).

Every row starts from the `cpu` profile, moves one lever of the input or of SimFall's look (the levers a row
keeps are carried into the next stage's rows), trains on that SimFall training world, and is scored twice,
on selection sets only (never on the evaluation world, never on real clips outside the selection set):

- on the SimFall *selection world* (:data:`~.selection.SELECTION_WORLD_SEED`): Spearman rho against the
  pipeline's ``union`` labels and against SimFall's ``gt_union``;
- on the *real selection clips* (``PHARL_DATA_GMDCSA24`` = the GMDCSA-24 selection root,
  :data:`~.selection.REAL_SELECTION_CLIPS`): the sim-to-real scorecard
  (:mod:`pharl_lib.evaluation.sim_to_real`) against the clips' own physics labels, with the run's own
  SimFall axis and with an axis refitted leaving one subject out.

A row's ``real`` overrides change only how the real clips are cut (the SimFall runs are the same). A failed
row is kept as ``failed`` with its reason; the others go on.

``python -m pharl_lib.studies.transfer`` runs the missing rows (cached like every run) and writes
``figures/07_transfer_study.{csv,md,tex}``; ``--before`` scores the profile before the study on the real
selection clips (``figures/07_scorecard_before``); ``--seeds`` runs stage 3, the kept renders and each of
their neighbours at PHARL's chosen cell, 3 seeds each (``figures/07_transfer_seeds`` and its ``_summary``).
Notebook 07 shows them.
"""
from __future__ import annotations

import argparse
import copy
import os
import time
import traceback

import numpy as np
import pandas as pd

from .. import paths, pipeline
from ..config import load_config
from ..evaluation import sim_to_real as S
from ..pipeline import sim_to_real as R
from .selection import REAL_SELECTION_CLIPS, SELECTION_WORLD_SEED, deep_merge, failure_reason, job_arguments

METHODS = ("pharl", "supervised", "random")
CROP = {"clips": {"person_source": "pose"}}              # real clips cut around BlazePose's landmarks
INSIDE = {"clips": {"crop_fit": "inside"}}               # no crop larger than its frame, in either domain
CAMERA = {"simfall": {"camera": "matched"}}
PEOPLE = {"simfall": {"people": "everyday"}}
TEXTURES = {"simfall": {"textures": "patterned"}}
LIGHTING = {"simfall": {"lighting": "varied"}}
DEGRADE = {"simfall": {"degrade": "video"}}
WIDTH = {"simfall": {"width": 256}}
VIEWS = {"train": {"augment": "posture-colour"}}

# (stage, lever, variant, overrides, real-only overrides, methods)
ROWS: list[tuple[int, str, str, dict, dict, tuple[str, ...]]] = [
    (1, "start", "cpu profile", {}, {}, METHODS),
    (1, "crop parity", "real crops from BlazePose's landmarks", {}, CROP, METHODS),
    (1, "crop parity", "landmark crops, crops inside the frame", INSIDE, CROP, METHODS),
    (2, "renders", "+ camera matched", deep_merge(INSIDE, CAMERA), CROP, METHODS),
    (2, "renders", "+ camera, people", deep_merge(deep_merge(INSIDE, CAMERA), PEOPLE), CROP, METHODS),
    (2, "renders", "+ camera, people, textures",
     deep_merge(deep_merge(deep_merge(INSIDE, CAMERA), PEOPLE), TEXTURES), CROP, METHODS),
    (2, "renders", "+ camera, people, textures, lighting",
     deep_merge(deep_merge(deep_merge(deep_merge(INSIDE, CAMERA), PEOPLE), TEXTURES), LIGHTING), CROP, METHODS),
    (2, "renders", "+ camera, people, textures, lighting, degrade",
     deep_merge(deep_merge(deep_merge(deep_merge(deep_merge(INSIDE, CAMERA), PEOPLE), TEXTURES), LIGHTING), DEGRADE),
     CROP, METHODS),
]

# stage 3: the kept renders and each of their neighbours alone, at 3 seeds (one seed's real score moved with the
# thread count as much as between seeds, so stage 2's single seed cannot pick between them), PHARL at its chosen
# cell of the tuning grid (figures/04_tuning_chosen.csv, chosen on the SimFall selection world alone) and, for
# the kept renders, at the shared schedule too
KEPT = deep_merge(deep_merge(deep_merge(deep_merge(INSIDE, CAMERA), PEOPLE), TEXTURES), CROP)   # = the cpu profile
CONFIRM_SEEDS = (0, 1, 2)
CONFIRM = [("kept renders, shared schedule", KEPT, False), ("kept renders", KEPT, True),
           ("+ lighting", deep_merge(KEPT, LIGHTING), True), ("+ degrade", deep_merge(KEPT, DEGRADE), True),
           ("+ views posture-colour", deep_merge(KEPT, VIEWS), True)]


# stage 3's rows that meet the real clips leaving one subject out (FINETUNE_LEVERS below), from the kept renders at
# PHARL's cell: (variant, lever, the fine-tuning schedule's overrides of pipeline.sim_to_real.FINETUNE)
FINETUNE_CONFIRM = [("kept renders, real only", "real only", {}),
                    ("kept renders, then real", "SimFall, then real", {}),
                    ("kept renders, then real at lr 1e-5", "SimFall, then real", {"lr": 1e-5}),
                    ("kept renders, then real at lr 3e-5", "SimFall, then real", {"lr": 3e-5}),
                    ("kept renders, then real for 3 epochs", "SimFall, then real", {"epochs": 3})]
FINETUNE_SETTINGS = {v: ov for v, _, ov in FINETUNE_CONFIRM}


def pharl_cell() -> dict:
    """PHARL's chosen cell of the tuning grid for the `cpu` profile, as overrides (``{"train": {...}}``)."""
    from ..pipeline.schedules import chosen_overrides

    chosen = chosen_overrides(profile="cpu")
    if "pharl" not in chosen:
        raise RuntimeError("figures/04_tuning_chosen.csv has no cpu cell for pharl: run `make tuning` first")
    return chosen["pharl"]


def confirm_rows() -> list[tuple[int, str, str, dict, dict, tuple[str, ...]]]:
    """Stage 3's rows (:data:`CONFIRM`), each trained at every seed of :data:`CONFIRM_SEEDS`."""
    cell = pharl_cell()
    where = f", at PHARL's cell (lr {cell['train']['lr']:g}, {cell['train']['epochs']} epochs)"
    return ([(3, "3 seeds", variant + (where if at_cell else ""), deep_merge(ov, cell) if at_cell else ov, CROP,
              ("pharl",)) for variant, ov, at_cell in CONFIRM]
            + [(3, lever, variant, deep_merge(KEPT, cell), CROP, ("pharl",)) for variant, lever, _ in FINETUNE_CONFIRM])


# rows whose lever is how the encoder meets the real clips (leave one subject out): "real only" trains on the
# other subjects' real windows from the seed's initial weights, "SimFall, then real" fine-tunes the row's
# SimFall run on them (pipeline.sim_to_real.finetune_scores); their SimFall columns are the SimFall run's, left
# empty for "real only", whose encoder never saw SimFall
FINETUNE_LEVERS = {"real only": "scratch", "SimFall, then real": "simfall"}

COLUMNS = ["stage", "lever", "variant", "method", "seed", "status", "sim_rho", "sim_rho_gt",
           *[f"real_{m}" for m in S.METRICS], "real_rho_own_lo", "real_rho_own_hi", "real_windows", "train_s",
           "reason"]


# the study's starting point: the `cpu` profile as it was before the study, every transfer lever at its old
# value (the profile now holds the kept levers; pinned here, the rows keep their meaning and their cache keys)
START = {"simfall": {"camera": "v1", "people": "v1", "textures": "v1", "lighting": "v1", "degrade": "none"},
         "clips": {"person_source": "background", "crop_fit": "pad"}}


def row_config(overrides: dict, threads: int | None = None):
    """The `cpu` profile at the study's :data:`START`, scored on the selection world, with ``overrides``
    (validated)."""
    start = deep_merge(START, {"eval_world": {"seed": SELECTION_WORLD_SEED,
                                              "counts": copy.deepcopy(load_config("cpu").eval_world.counts)}})
    if threads:
        start = deep_merge(start, {"train": {"num_threads": int(threads)}})
    return load_config("cpu", deep_merge(start, overrides))


def check_selection_root(lab: pd.DataFrame) -> None:
    """Refuse real windows from clips outside the real selection set (held-out clips check the result;
    no setting may be chosen on them)."""
    extra = sorted(set(lab.traj_id.astype(str)) - set(REAL_SELECTION_CLIPS))
    if extra:
        raise RuntimeError(f"PHARL_DATA_GMDCSA24 holds clips outside the real selection set ({', '.join(extra[:4])}"
                           f"{' ...' if len(extra) > 4 else ''}): point it at the selection root")


def _sim_metrics(m: dict) -> dict:
    def rho(target):
        return m.get("best", {}).get(target, {}).get("world", {}).get("metrics", {}).get("spearman_rho", np.nan)
    return {"sim_rho": rho("union"), "sim_rho_gt": rho("gt_union"), "train_s": pipeline.train_seconds(m)}


def jobs(only: str | None = None, stages=(1, 2)) -> list[tuple]:
    """(stage, lever, variant, overrides, real overrides, method, seed) for the rows of ``stages``: stages 1-2
    from :data:`ROWS` (seed 0), stage 3 from :func:`confirm_rows` (every seed of :data:`CONFIRM_SEEDS`,
    seed-major)."""
    first = [(st, lv, v, ov, real, m, 0) for st, lv, v, ov, real, ms in ROWS for m in ms if st in stages]
    third = ([(st, lv, v, ov, real, m, s) for s in CONFIRM_SEEDS for st, lv, v, ov, real, ms in confirm_rows()
              for m in ms] if 3 in stages else [])
    return [j for j in first + third if not only or only in j[2]]


def run_study(only: str | None = None, part: tuple[int, int] = (0, 1), threads: int | None = None,
              collect: bool = False, n_boot: int = 1000, stages=(1, 2), scores: dict | None = None) -> pd.DataFrame:
    """Train and score every row of ``stages`` (cached); ``part = (k, n)`` runs every n-th job from the k-th.
    ``scores``, when given, collects each scored row's real-clip scores by ``(variant, method)`` (for
    :func:`seed_summary`)."""
    if not os.environ.get("PHARL_DATA_GMDCSA24"):
        raise SystemExit("set PHARL_DATA_GMDCSA24 to the GMDCSA-24 real selection root")
    out, worlds = [], {}
    for j, (stage, lever, variant, overrides, real, method, seed) in enumerate(jobs(only, stages)):
        if j % part[1] != part[0]:
            continue
        row = {"stage": stage, "lever": lever, "variant": variant, "method": method, "seed": seed}
        t0 = time.time()
        try:
            cfg = row_config(overrides, threads)
            if collect and not pipeline.is_evaluated(cfg, method, seed):
                out.append({**row, "status": "not run"})
                continue
            m = pipeline.train(cfg, method, seed, progress=False)
            rcfg = row_config(deep_merge(overrides, real), threads)
            key = R.real_config(rcfg, ["gmdcsa24"]).section_hash(*("data", "windows", "clips", "motion", "physics"))
            if key not in worlds:
                worlds[key] = R.real_world(rcfg, ["gmdcsa24"])
                check_selection_root(worlds[key][1])
            _, lab, arr = worlds[key]
            if lever in FINETUNE_LEVERS:
                rs = R.finetune_scores(cfg, method, seed, lab, arr, start=FINETUNE_LEVERS[lever],
                                       train_overrides=FINETUNE_SETTINGS.get(variant))
            else:
                rs, _ = R.run_real_scores(cfg, method, seed, lab, arr)
            card = S.scorecard(rs, n_boot, cfg.evaluation.seed)
            if scores is not None:
                scores.setdefault((variant, method), []).append(rs)
            sim = _sim_metrics(m)
            if FINETUNE_LEVERS.get(lever) == "scratch":
                sim.update(sim_rho=np.nan, sim_rho_gt=np.nan)
            out.append({**row, "status": "done", **sim,
                        **{f"real_{k}": card[k]["value"] for k in S.METRICS},
                        "real_rho_own_lo": card["rho_own"]["lo"], "real_rho_own_hi": card["rho_own"]["hi"],
                        "real_windows": card["n_windows"]})
        except Exception as err:                  # a failed row is reported, the study goes on
            out.append({**row, "status": "failed", "reason": failure_reason(err)})
            traceback.print_exc()
        r = out[-1]
        print(f"{variant:52s} {method:10s} {r['status']:7s} sim {r.get('sim_rho', np.nan):+.3f} "
              f"real own {r.get('real_rho_own', np.nan):+.3f} loso {r.get('real_rho_loso', np.nan):+.3f} "
              f"clip AUC {r.get('real_clip_fall_auc_own', np.nan):.3f} ({time.time() - t0:.0f} s)", flush=True)
    return pd.DataFrame(out, columns=COLUMNS)


def seed_summary(df: pd.DataFrame, scores: dict, n_boot: int = 1000, seed: int = 0) -> pd.DataFrame:
    """One row per (variant, method) of ``df`` whose every seed was scored: the seed means of the SimFall
    selection-world rho and of each real-clip metric, the real metrics' intervals over the same clip resamples
    for every seed (:func:`~pharl_lib.evaluation.sim_to_real.seed_mean_bootstrap`), and the seeds' own rho."""
    rows = []
    done = df[df.status == "done"]
    for (variant, method), g in done.groupby(["variant", "method"], sort=False):
        rs = scores.get((variant, method), [])
        if len(rs) != len(g):
            continue
        b = S.seed_mean_bootstrap(rs, n_boot, seed)
        rows.append({"variant": variant, "method": method, "seeds": len(g), "sim_rho": g.sim_rho.mean(),
                     **{f"real_{k}": b[k]["value"] for k in S.METRICS},
                     "real_rho_own_lo": b["rho_own"]["lo"], "real_rho_own_hi": b["rho_own"]["hi"],
                     "real_rho_own_seeds": " ".join(f"{v:.3f}" for v in g.real_rho_own)})
    return pd.DataFrame(rows)


BEFORE_METHODS = ("pharl", "supervised", "random", "vanilla", "vanilla-var")


def before_scorecard(seeds=(0, 1, 2), n_boot: int = 1000) -> pd.DataFrame:
    """The scorecard of the `cpu` profile as it was before the study (:data:`START`: background-subtraction
    crops, SimFall's old looks), on the real selection clips: :data:`BEFORE_METHODS` x ``seeds``, trained
    where missing, with their own evaluation world (the runs notebook 07 compares with)."""
    if not os.environ.get("PHARL_DATA_GMDCSA24"):
        raise SystemExit("set PHARL_DATA_GMDCSA24 to the GMDCSA-24 real selection root")
    cfg = load_config("cpu", START)
    world = R.real_world(cfg, ["gmdcsa24"])
    check_selection_root(world[1])
    card, _ = R.scorecard_rows(cfg, BEFORE_METHODS, list(seeds), ["gmdcsa24"], n_boot=n_boot, world=world)
    return card


def main(argv=None) -> int:
    from ..evaluation.tables import write_table

    ap = argparse.ArgumentParser(prog="python -m pharl_lib.studies.transfer", description=__doc__.splitlines()[0])
    job_arguments(ap, "rows")
    ap.add_argument("--seeds", action="store_true",
                    help="stage 3: the kept renders and their neighbours at PHARL's chosen cell, 3 seeds each "
                         "(figures/07_transfer_seeds and its _summary)")
    ap.add_argument("--before", action="store_true",
                    help="score the profile before the study (3 seeds, five methods): figures/07_scorecard_before")
    args = ap.parse_args(argv)
    if args.before:
        card = before_scorecard()
        write_table(card, "07_scorecard_before", digits=3, best=None,
                    caption="Before the transfer study: the cpu profile's runs on the real selection clips.")
        print(card.groupby("method", sort=False)[list(S.METRICS)].mean().round(3).to_string())
        return 0
    k, n = args.part
    stages = (3,) if args.seeds else (1, 2)
    scores: dict = {}
    df = run_study(only=args.only, part=(k, n), threads=args.threads, collect=args.collect, stages=stages,
                   scores=scores)
    missing = int((df.status == "not run").sum())
    best = {"sim_rho": "max", "real_rho_own": "max", "real_rho_loso": "max", "real_clip_fall_auc_own": "max"}
    if missing:
        table = "07_transfer_seeds" if args.seeds else "07_transfer_study"
        print(f"{missing} of {len(df)} rows not run: figures/{table}.* left as they are")
    elif args.only is None and n == 1 and not args.seeds:
        write_table(df.drop(columns=["stage"]), "07_transfer_study", digits=3, groups=None, best=best)
    elif args.only is None and n == 1:
        write_table(df.drop(columns=["stage"]), "07_transfer_seeds", digits=3, groups=None, best=best)
        summary = seed_summary(df, scores)
        write_table(summary, "07_transfer_seeds_summary", digits=3, groups=None,
                    best={"sim_rho": "max", "real_rho_own": "max", "real_clip_fall_auc_own": "max"},
                    caption="Stage 3 of the transfer study: PHARL's mean over seeds on the SimFall selection "
                            "world and on the real selection clips (95% interval over clip resamples).")
        print(summary.round(3).to_string(index=False))
    print(df.drop(columns=["reason"]).round(3).to_string(index=False))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
