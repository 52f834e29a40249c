"""Real GMDCSA-24 clips through pose -> motion -> contacts -> labels (issue 12, deliverable 4).

Runs the pipeline on the dataset at ``$PHARL_DATA_GMDCSA24`` (default: the GMDCSA-24 sample
beside the repository), then prints the pose stage's speed and detection rate and the per-clip table
(pose share, annotated fall onset, first trunk/head contact of the labeller's simulation, window labels),
and writes ``figures/pose_real_clips.csv`` / ``.md`` and ``figures/pose_real_end_to_end.{pdf,png}``
(one real fall end to end).

    PHARL_ARTIFACTS=artifacts/pose nice -n 19 .venv/bin/python -m pharl_lib.studies.pose_real_clips --profile cpu
"""
from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

import numpy as np
import pandas as pd

from .. import paths, pipeline
from ..config import load_config

DEFAULT_ROOT = paths.REPO.parent / "shared" / "data" / "gmdcsa24"


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--profile", default="cpu")
    ap.add_argument("--clip", default=None, help="traj_id of the fall to draw (default: the first fall)")
    args = ap.parse_args()
    root = os.environ.setdefault("PHARL_DATA_GMDCSA24", str(DEFAULT_ROOT))
    if not Path(root).is_dir():
        raise SystemExit(f"error: {root}: GMDCSA-24 root not found (set PHARL_DATA_GMDCSA24)")
    cfg = load_config(args.profile, {"data": {"datasets": ["gmdcsa24"]}})
    from ..data.benchmark import load_timestamps, video_path
    from ..pose import report as R
    from ..pose.blazepose import load_pose
    from ..pose.stage import motion_from_pose, pose_dir

    index = pipeline.benchmark(cfg, progress=False)
    t0 = time.perf_counter()
    lab = pipeline.labels(cfg, index, progress=False)
    print(f"pose -> motion -> contacts -> labels: {time.perf_counter() - t0:.0f} s "
          f"(cached stages are reused; delete {paths.artifacts_root()} to time from scratch)")
    pdir, cdir = pose_dir(cfg, index), pipeline.contacts_dir(cfg, index)
    ts = load_timestamps(index.attrs["benchmark_dir"])
    summ = pd.read_csv(pdir / "pose.csv")
    rep = pd.read_csv(pdir / "report.csv")
    table = R.onset_table(index, lab, pdir, cdir, ts)
    s = R.summary_json(table, summ)
    print(f"\nBlazePose: {s['frames_with_pose']} of {s['frames']} frames with a pose "
          f"({s['frames_with_pose'] / s['frames']:.1%}); {s['pose_frames_per_s']:.1f} frames/s on this machine")
    print(summ.round(3).to_string(index=False))
    if len(rep):
        print("\npose report:\n" + rep.to_string(index=False))
    print("\nper clip:")
    print(table.round(2).to_string(index=False))
    out = paths.figures_dir()
    paths.write_csv(out / "pose_real_clips.csv", table.round(3))
    t = table.round(2).map(lambda v: "" if pd.isna(v) else str(v))
    md = ["| " + " | ".join(t.columns) + " |", "|" + "---|" * len(t.columns)]
    md += ["| " + " | ".join(r) + " |" for r in t.itertuples(index=False)]
    (out / "pose_real_clips.md").write_text("\n".join(md) + "\n")
    falls = table[table.fall & table.has_contacts]
    pick = args.clip or (falls.traj_id.iloc[0] if len(falls) else None)
    if pick is None:
        print("no fall clip with contacts: no end-to-end figure")
        return
    row = index[index.traj_id == pick].iloc[0]
    track = load_pose(pdir / f"{pick}.npz")
    motion, diag = motion_from_pose(pdir / f"{pick}.npz", pick)
    print(f"\n{pick}: grounding {json.dumps({k: v for k, v in diag.items() if not hasattr(v, 'shape')})}")
    recs = paths.read_json(cdir / f"{pick}.json")["records"]
    onset = float(table.set_index("traj_id").loc[pick, "onset_s"])
    fig = R.plot_real_fall(video_path(row, cfg), track, motion, diag, recs, lab[lab.traj_id == pick], onset,
                           title=f"GMDCSA-24 {row.video}: BlazePose landmarks, retargeted humanoid, simulated "
                                 "contacts")
    for ext in ("pdf", "png"):
        fig.savefig(out / f"pose_real_end_to_end.{ext}", dpi=150)
    print(f"wrote {out / 'pose_real_end_to_end.pdf'}")


if __name__ == "__main__":
    main()
