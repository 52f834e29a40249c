"""Copy the best-transferring `cpu` PHARL run into ``checkpoints/pharl-cpu/``, so a fresh clone can embed video
without training (``python -m pharl_lib embed VIDEO --run checkpoints/pharl-cpu``).

The run shipped is the profile's PHARL seed with the highest own-axis rho on real video in the committed
sim-to-real scorecard (``figures/07_scorecard.csv``, notebook 07; seed 0 when there is none). Its folder holds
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


def best_seed(method: str, seeds, scorecard: Path) -> int:
    """The seed of ``method`` with the highest own-axis real rho in ``scorecard`` (the first seed without one)."""
    if scorecard.exists():
        card = pd.read_csv(scorecard)
        card = card[(card.method == method) & card.seed.isin(list(seeds))]
        if len(card) and card.rho_own.notna().any():
            return int(card.loc[card.rho_own.idxmax(), "seed"])
    return int(list(seeds)[0])


def sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def ship(profile: str, method: str, out: Path) -> Path:
    from pharl_lib import paths, pipeline
    from pharl_lib.config import load_config

    cfg = load_config(profile)
    seed = best_seed(method, cfg.train.seeds, ROOT / "figures" / "07_scorecard.csv")
    if not pipeline.is_evaluated(cfg, method, seed):        # ship the run that was scored, never a new one
        raise SystemExit(f"ship_checkpoint: no evaluated {method} seed {seed} run of profile {profile} under this "
                         "config (run it with the PHARL_DATA_* settings of the make paper that scored it)")
    edir = pipeline.eval_dir(cfg, method, seed)
    rdir = edir.parent.parent
    tmp = out.with_name(out.name + ".partial")
    shutil.rmtree(tmp, ignore_errors=True)
    (tmp / "eval" / edir.name).mkdir(parents=True)
    for f in FILES:
        shutil.copyfile(rdir / f, tmp / f)
    shutil.copyfile(edir / "metrics.json", tmp / "eval" / edir.name / "metrics.json")
    paths.write_json(tmp / "shipped.json", {"eval_key": edir.name, "profile": profile, "method": method,
                                             "seed": seed, "run": f"runs/{rdir.parent.parent.name}/{method}/{seed}",
                                             "chosen_by": "figures/07_scorecard.csv: highest own-axis rho on real video"})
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
