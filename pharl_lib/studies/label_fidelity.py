"""Label fidelity on the built-in SimFall benchmark: pipeline window labels vs ground truth, per label mode
and split (union / window / continuation / trajectory macro-F1, accuracy, Cohen's kappa, confusion).

Runs (or reuses, cached by config hash) the benchmark, motion, contacts and labels stages of ``--profile``
under ``PHARL_ARTIFACTS``. Stage folders are keyed by config, not by code: after changing labeller code,
delete the ``motion``, ``contacts`` and ``labels`` stage folders first (or pass ``--fresh``, which labels
into a temporary copy of the benchmark instead).

    .venv/bin/python -m pharl_lib.studies.label_fidelity --profile cpu [--by split] [--threshold 0.0]
"""
from __future__ import annotations

import argparse
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path



def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--profile", default="cpu")
    ap.add_argument("--by", default="split", help="grouping column (split, dataset, ...); '' for none")
    ap.add_argument("--threshold", type=float, default=None,
                    help="relabel the cached contacts at this impulse threshold (N·s) instead of the config's")
    ap.add_argument("--fresh", action="store_true",
                    help="label into a temporary artifacts root (the benchmark stages are copied, not rerun)")
    args = ap.parse_args(argv)

    tmp = None
    if args.fresh:
        src = Path(os.environ.get("PHARL_ARTIFACTS", "artifacts"))
        tmp = Path(tempfile.mkdtemp(prefix="pharl_fid_"))
        for stage in ("simfall", "benchmark"):
            if (src / stage).exists():
                shutil.copytree(src / stage, tmp / stage)
        os.environ["PHARL_ARTIFACTS"] = str(tmp)

    import pandas as pd

    from .. import load_config, pipeline
    from ..outcomes import LABEL_MODES
    from ..physics.fidelity import fidelity_table

    cfg = load_config(args.profile)
    t = time.time()
    idx = pipeline.benchmark(cfg, progress=False)
    lab = pipeline.labels(cfg, idx, progress=False)
    if args.threshold is not None:
        from ..physics.labels import window_labels

        win = pipeline.windows(cfg, idx)
        cdir = pipeline.contacts(cfg, idx, win, progress=False)
        fall = dict(zip(idx.traj_id, idx.fall.astype(bool)))
        new = window_labels(win, pipeline.read_contacts(cdir, win.traj_id.unique()), fall,
                            threshold=args.threshold)
        for m in LABEL_MODES:
            lab[m] = new[m].to_numpy()
    wall = time.time() - t
    if not any(c.startswith("gt_") for c in lab.columns):
        print("no ground truth (gt_*) columns: label fidelity needs the SimFall benchmark", file=sys.stderr)
        return 1
    tab = fidelity_table(lab, by=args.by or None)
    pd.set_option("display.width", 250)
    pd.set_option("display.max_columns", 30)
    cols = ["mode", "group", "n", "accuracy", "macro_f1", "kappa"] + [c for c in tab.columns if c.startswith("cm_")]
    print(f"profile {args.profile}: {len(lab)} windows, {lab.traj_id.nunique()} trajectories, {wall:.1f} s")
    print(tab[cols].round(3).to_string(index=False))
    if tmp is not None:
        shutil.rmtree(tmp, ignore_errors=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
