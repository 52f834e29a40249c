"""How well the video-only person track finds SimFall's person: IoU against ground-truth boxes per
domain, and the tracker's speed.

    .venv/bin/python -m benchmarks.person_box_iou [--profile cpu] [--world]

Reads the clip stage's ``boxes/`` of a person-crop clip cache (building it if missing).
"""
import argparse
import time

import numpy as np

from pharl_lib import paths, pipeline
from pharl_lib.config import load_config
from pharl_lib.data.person_box import track_person
from pharl_lib.simfall.generate import simfall_root
from pharl_lib.data.person_box import track_iou_table
from pharl_lib.video import read_video


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--profile", default="cpu")
    ap.add_argument("--world", action="store_true", help="the evaluation world instead of the training world")
    ap.add_argument("--speed-videos", type=int, default=10)
    a = ap.parse_args()
    cfg = load_config(a.profile, {"clips": {"crop": "person"}})
    if a.world:
        cfg = pipeline.eval_world_config(cfg)
    index = pipeline.benchmark(cfg, progress=False)
    pipeline.clips(cfg, index, pipeline.windows(cfg, index))
    cdir = paths.stage_dir("clips", pipeline.clips_key(cfg, index))
    root = simfall_root(cfg)
    df = track_iou_table(index, cdir / "boxes", root / "joints")
    print(f"{len(df)} trajectories; IoU with ground-truth boxes (median over frames, then over trajectories):")
    print(df.groupby("domain")[["iou_median", "iou_q10", "found"]].median().round(3).to_string())
    print(f"all: median {df.iou_median.median():.3f}, share of trajectories with median IoU >= 0.5: "
          f"{(df.iou_median >= 0.5).mean():.2f}, frames found {df.found.mean():.3f}")
    times, frames = [], 0
    for r in index.head(a.speed_videos).itertuples(index=False):
        f, _ = read_video(pipeline.video_path_fn(cfg)(r._asdict()))
        t = time.perf_counter()
        track_person(f)
        times.append((time.perf_counter() - t) / len(f))
        frames += len(f)
    print(f"tracker: median {1 / np.median(times):.0f} frames/s over {len(times)} videos ({frames} frames, "
          f"{index.width.iloc[0]}x{index.height.iloc[0]} px)")


if __name__ == "__main__":
    main()
