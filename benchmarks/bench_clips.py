"""Clip-cache throughput: decode-and-cache frames/s against a bare OpenCV decode loop on the same files.

    .venv/bin/python -m benchmarks.bench_clips                      # generated videos + real GMDCSA-24 clips
    .venv/bin/python -m benchmarks.bench_clips --repeats 5 --videos 6 --seconds 10 --profile paper

Two sets of files: videos generated with ``pharl_lib.video.write_video`` (``--videos`` × ``--seconds``
at ``--fps``, ``--size`` WxH, textured moving content so decoding is not trivial), and the real GMDCSA-24
clips under ``$PHARL_DATA_GMDCSA24`` when it is set (H.264, VFR). For each set and repeat, side by side in
one run: (a) bare loop = ``cv2.VideoCapture`` + ``read()`` until the end, over every file; (b) the
clip cache = ``make_windows`` + ``build_clip_cache`` into a fresh folder, once with ``clips.crop =
"full"`` (decode once, resize at decode, scatter into the memory-mapped array) and once with the
profile's crop (``"person"`` in every profile: decode the whole video, track the person by background
subtraction, cut and resize each window's crop). Reported per set and crop: median frames/s of each
(frames = decoded frames of the files), their ratio (target >= 0.8 for the full-frame cache, whose
bound is the decode; also the median of the per-repeat paired ratios, steadier on a shared machine) and
the cache's size on disk. The person crop's ratio shows what the person track costs beyond decoding.
"""
from __future__ import annotations

import argparse
import os
import shutil
import statistics
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np
import pandas as pd

from pharl_lib.config import load_config
from pharl_lib.data.clips import build_clip_cache
from pharl_lib.data.readers.common import scan_video, video_row
from pharl_lib.video import write_video
from pharl_lib.data.windows import make_windows
from pharl_lib.seeding import rng

REAL = Path(os.environ.get("PHARL_DATA_GMDCSA24") or "/nonexistent")   # the dataset root, as for make paper


def generate(folder: Path, n: int, seconds: float, fps: float, w: int, h: int) -> list[Path]:
    out = []
    T = int(round(seconds * fps))
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
    for v in range(n):
        g = rng(0, "bench_clips", v)
        tex = g.integers(0, 60, (h, w, 3)).astype(np.float32)
        frames = np.empty((T, h, w, 3), np.uint8)
        for t in range(T):
            cx, cy = (w * (0.2 + 0.6 * t / T)), h * 0.5 + 0.2 * h * np.sin(t / 7 + v)
            blob = 150 * np.exp(-(((xx - cx) / (0.12 * w)) ** 2 + ((yy - cy) / (0.25 * h)) ** 2))
            base = 60 + 40 * np.sin(xx / 17 + t / 5 + v)[..., None]
            frames[t] = np.clip(base + blob[..., None] + np.roll(tex, t, axis=1), 0, 255).astype(np.uint8)
        p = folder / f"gen_{v:02d}.mp4"
        write_video(p, frames, fps)
        out.append(p)
    return out


def bare_loop(files: list[Path]) -> int:
    n = 0
    for f in files:
        cap = cv2.VideoCapture(str(f))
        while True:
            ok, _ = cap.read()
            if not ok:
                break
            n += 1
        cap.release()
    return n


def run_set(name: str, files: list[Path], cfg, repeats: int, work: Path) -> dict:
    rows = [video_row(traj_id=f"{name}-{i}", dataset=name, subject="", video=str(f), scan=scan_video(f), fall=False)
            for i, f in enumerate(files)]
    index = pd.DataFrame(rows)
    windows = make_windows(index, cfg.windows)
    t_bare, t_cache, size = [], [], 0
    n_frames = bare_loop(files)                                   # warm-up (file cache, decoder init)

    def cache(r):
        out = work / f"{name}_{r}"
        t = time.perf_counter()
        p = build_clip_cache(windows, index, cfg, out, lambda row: Path(row["video"]))
        dt = time.perf_counter() - t
        nonlocal size
        size = p.stat().st_size
        shutil.rmtree(out)
        return dt

    for r in range(repeats):                                      # alternate the order to cancel drift
        if r % 2:
            t_cache.append(cache(r))
        t = time.perf_counter()
        bare_loop(files)
        t_bare.append(time.perf_counter() - t)
        if not r % 2:
            t_cache.append(cache(r))
    fb = n_frames / statistics.median(t_bare)
    fc = n_frames / statistics.median(t_cache)
    paired = statistics.median(b / c for b, c in zip(t_bare, t_cache))
    return {"set": name, "files": len(files), "frames": n_frames,
            "size": f"{int(index.width.iloc[0])}x{int(index.height.iloc[0])}", "windows": len(windows),
            "bare_fps": round(fb, 1), "cache_fps": round(fc, 1), "ratio": round(fc / fb, 3),
            "paired_ratio": round(paired, 3), "cache_MiB": round(size / 2**20, 2)}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--profile", default="cpu")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--videos", type=int, default=6)
    ap.add_argument("--seconds", type=float, default=10.0)
    ap.add_argument("--fps", type=float, default=25.0)
    ap.add_argument("--size", default="320x240")
    ap.add_argument("--no-real", action="store_true", help="skip the real GMDCSA-24 clips")
    args = ap.parse_args(argv)
    cfg = load_config(args.profile)
    w, h = (int(v) for v in args.size.split("x"))
    results = []
    crops = ["full"] + ([cfg.clips.crop] if cfg.clips.crop != "full" else [])
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        gen = generate(tmp / "videos", args.videos, args.seconds, args.fps, w, h)
        real = sorted(REAL.glob("Subject */*/*.mp4")) if REAL.is_dir() and not args.no_real else []
        for name, files in (("generated", gen), ("gmdcsa24-real", real)):
            for crop in crops if files else []:
                ccfg = load_config(args.profile, overrides={"clips": {"crop": crop}})
                results.append({"crop": crop, **run_set(name, files, ccfg, args.repeats, tmp)})
    print(f"clip cache vs bare cv2 read loop  (profile {cfg.profile}: windows {cfg.windows.length_s}s/"
          f"{cfg.windows.stride_s}s @ {cfg.windows.fps} fps, clips {cfg.clips.width}x{cfg.clips.height}; "
          f"median of {args.repeats})")
    print(pd.DataFrame(results).to_string(index=False))
    worst = min(r["ratio"] for r in results if r["crop"] == "full")
    print(f"min ratio of the full-frame cache {worst:.3f} (target >= 0.8): {'OK' if worst >= 0.8 else 'BELOW TARGET'}")
    for r in results:
        if r["crop"] != "full":
            print(f"{r['set']}: {r['crop']} crop at {r['ratio']:.3f} of the bare decode (decode, person track, crop)")


if __name__ == "__main__":
    main()
