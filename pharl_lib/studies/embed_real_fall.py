"""A trained encoder on one real fall video: ``figures/embed_real_fall.{csv,pdf,png}``.

Runs ``python -m pharl_lib embed`` (:func:`pharl_lib.embed.embed_videos`) on a GMDCSA-24 fall with a
training run's current evaluation and copies its per-window table and score plot into ``figures/``.
The run folder must hold a finished, evaluated run (``python -m pharl_lib train`` writes one).

    python -m pharl_lib.studies.embed_real_fall --run artifacts/runs/<key>/pharl/0 \
        [--video "$PHARL_DATA_GMDCSA24/Subject 4/Fall/01.mp4"]
"""
from __future__ import annotations

import argparse
import os
import shutil
import sys
import tempfile
from pathlib import Path

from .. import paths
from ..embed import embed_videos
from ..errors import PharlError

NAME = "embed_real_fall"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--run", required=True, help="a training run folder (artifacts/runs/<key>/<method>/<seed>)")
    ap.add_argument("--video", default=None,
                    help="a fall video (default: Subject 4/Fall/01.mp4 under PHARL_DATA_GMDCSA24)")
    args = ap.parse_args()
    video = args.video
    if video is None:
        root = os.environ.get("PHARL_DATA_GMDCSA24")
        if not root:
            print("error: give --video or set PHARL_DATA_GMDCSA24 to the GMDCSA-24 root", file=sys.stderr)
            return 2
        video = str(Path(root) / "Subject 4" / "Fall" / "01.mp4")
    with tempfile.TemporaryDirectory() as tmp:
        try:
            rep = embed_videos([video], args.run, tmp, plot=True)
        except PharlError as exc:
            print(f"error: {exc}", file=sys.stderr)
            return 2
        if not (rep.status == "ok").all():
            print(f"error: {rep.reason.iloc[0]}", file=sys.stderr)
            return 1
        stem = Path(video).stem
        out = paths.figures_dir()
        shutil.copyfile(Path(tmp) / f"{stem}_windows.csv", out / "embed_real_fall.csv")
        for ext in ("pdf", "png"):
            shutil.copyfile(Path(tmp) / f"{stem}_score.{ext}", out / f"embed_real_fall.{ext}")
    a = rep.attrs
    print(f"run {a['run_dir']}, evaluation {a['eval_key']}: {rep.n_windows.iloc[0]} windows of "
          f"{Path(video).name} -> {paths.relpath(out / NAME)}.{{csv,pdf,png}}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
