"""Copy the best-transferring `cpu` PHARL run into ``checkpoints/pharl-cpu/``, so a fresh clone can embed video
without training (``python -m pharl_lib embed VIDEO --run checkpoints/pharl-cpu``).

The run shipped is the profile's PHARL run with the highest own-axis rho on real video in the committed
sim-to-real scorecards of notebook 07: ``figures/07_scorecard.csv`` (the shared schedule, one row per seed) and
``figures/07_scorecard_best.csv`` (each method at its chosen cell of the tuning grid); seed 0 of the shared
schedule when there is neither. Its folder holds
``best.pt``, ``run.json``, its evaluation's ``eval/<key>/metrics.json``, ``shipped.json`` (which evaluation, and
where it came from) and ``SHA256SUMS`` (checked by ``tests/test_shipped_checkpoint.py``). ``make paper`` runs this
after the notebooks; nothing else is copied (no embeddings, no training checkpoint).

    python tools/ship_checkpoint.py [--profile cpu] [--method pharl] [--out checkpoints/pharl-cpu]
"""
from __future__ import annotations

import argparse
import hashlib
import shutil
from pathlib import Path

import pandas as pd

ROOT = Path(__file__).resolve().parents[1]

FILES = ("best.pt", "run.json")


SCORECARDS = {"shared": "07_scorecard.csv", "best": "07_scorecard_best.csv"}


def best_run(method: str, figures: Path) -> tuple[str, int]:
    """(schedule, seed) of ``method``'s run with the highest own-axis real rho in the scorecards under
    ``figures`` (:data:`SCORECARDS`); ``("shared", 0)`` when neither scores it."""
    rows = []
    for schedule, name in SCORECARDS.items():
        if (figures / name).exists():
            card = pd.read_csv(figures / name)
            card = card[(card.method == method) & card.rho_own.notna()]
            rows += [(float(r.rho_own), schedule, int(r.seed)) for r in card.itertuples()]
    if not rows:
        return "shared", 0
    _, schedule, seed = max(rows, key=lambda r: r[0])
    return schedule, seed


def sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def ship(profile: str, method: str, out: Path) -> Path:
    from pharl_lib import paths, pipeline
    from pharl_lib.config import load_config
    from pharl_lib.pipeline.schedules import schedule_config

    base = load_config(profile)
    schedule, seed = best_run(method, paths.figures_dir())
    cfg = schedule_config(base, method, schedule) or base      # None: its cell is the shared schedule
    if not pipeline.is_evaluated(cfg, method, seed):        # ship the run that was scored, never a new one
        raise SystemExit(f"ship_checkpoint: no evaluated {method} seed {seed} run ({schedule} schedule) of profile "
                         f"{profile} under this config (run it with the PHARL_DATA_* settings of the make paper "
                         "that scored it)")
    edir = pipeline.eval_dir(cfg, method, seed)
    rdir = edir.parent.parent
    tmp = out.with_name(out.name + ".partial")
    shutil.rmtree(tmp, ignore_errors=True)
    (tmp / "eval" / edir.name).mkdir(parents=True)
    for f in FILES:
        shutil.copyfile(rdir / f, tmp / f)
    shutil.copyfile(edir / "metrics.json", tmp / "eval" / edir.name / "metrics.json")
    paths.write_json(tmp / "shipped.json", {"eval_key": edir.name, "profile": profile, "method": method,
                                             "seed": seed, "schedule": schedule,
                                             "lr": cfg.train.lr, "epochs": cfg.train.epochs,
                                             "run": f"runs/{rdir.parent.parent.name}/{method}/{seed}",
                                             "chosen_by": f"figures/{SCORECARDS[schedule]}: highest own-axis rho "
                                                          "on real video"})
    files = sorted(p for p in tmp.rglob("*") if p.is_file() and p.name != "SHA256SUMS")
    (tmp / "SHA256SUMS").write_text("".join(f"{sha256(p)}  {p.relative_to(tmp).as_posix()}\n" for p in files))
    shutil.rmtree(out, ignore_errors=True)
    tmp.rename(out)
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--profile", default="cpu")
    ap.add_argument("--method", default="pharl")
    ap.add_argument("--out", default=str(ROOT / "checkpoints" / "pharl-cpu"))
    args = ap.parse_args(argv)
    out = ship(args.profile, args.method, Path(args.out))
    print(f"shipped {out.relative_to(ROOT) if out.is_relative_to(ROOT) else out}: "
          f"{(out / 'shipped.json').read_text().strip()}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
