"""Training-step cost of a profile's encoder: FLOPs per step, the measured CPU FLOP rate, and GPU time
*estimated* from it (no GPU measured here unless ``--device cuda`` runs on one).

FLOPs are counted by ``torch.utils.flop_counter.FlopCounterMode`` on one forward + backward of the
encoder (convolutions and matmuls) at ``--measure-batch`` windows (2 views each) and scaled linearly to
the profile's batch; the CPU time of the same forward + backward (median of ``--repeats``) gives the
CPU FLOP rate. The GPU estimate divides the step's FLOPs by an assumed sustained rate
(``--gpu-tflops``, default 25 TFLOP/s: bf16 ResNet-18 training on an H100, a few per cent of its dense
peak, as small-image ResNets reach; an assumption, not a measurement), and gives windows/s and the
time for the profile's epochs over its SimFall training windows.

    .venv/bin/python -m benchmarks.bench_device --profile paper [--device cpu|cuda] [--gpu-tflops 25]
    .venv/bin/python -m benchmarks.bench_device --profile cpu --measure-batch 32 --set train.channels_last=false

The encoder runs as the trainer runs it on that device (``Placement``: layout, precision, and the CPU
settings of ``device.configure_host``); ``--set`` overrides config fields (e.g. the NCHW path above).
``--measure-batch`` 2 (the default) is far below the profile's batch on the CPU, where small batches run
at a fraction of the rate (the `cpu` encoder: 10 GFLOP/s at 2 windows, 54 at its batch of 32).
"""
from __future__ import annotations

import argparse
import statistics
import sys
import time

import pharl_lib  # noqa: F401  (first: OpenMP's passive wait policy, as the trainer's CLI sets it)
import torch
from torch.utils.flop_counter import FlopCounterMode

from pharl_lib.config import load_config
from pharl_lib.data.windows import n_clip_frames
from pharl_lib.learning.device import autocast, channels_last_frames, configure_host
from pharl_lib.learning.distributed import Placement
from pharl_lib.learning.model import PHARLEncoder


def step(model, x, dev, dtype):
    with autocast(dev, dtype):
        _, p, z = model.project(x)
    (z.float().sum() + p.float().pow(2).mean()).backward()


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--profile", default="paper")
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--measure-batch", type=int, default=2, help="windows per measured step (x2 views)")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--threads", type=int, default=0, help="CPU threads (0: torch's default)")
    ap.add_argument("--gpu-tflops", type=float, default=25.0, help="assumed sustained GPU rate for the estimate")
    ap.add_argument("--set", dest="sets", action="append", default=[], metavar="SECTION.FIELD=VALUE",
                    help="override one config field (repeatable)")
    args = ap.parse_args()
    cfg = load_config(args.profile, sets=args.sets)
    if args.threads:
        torch.set_num_threads(args.threads)
    t = cfg.train
    place = Placement.for_run(t, args.device)   # the trainer's layout and precision on that device
    dev, dtype = place.device, place.dtype
    configure_host(t)
    f, h, w = n_clip_frames(cfg.windows), cfg.clips.height, cfg.clips.width
    model = place.prepare(PHARLEncoder(t.width_mult, t.embed_dim)).train()
    x = torch.randn(2 * args.measure_batch, f, 3, h, w, device=dev)          # (2b, F, 3, H, W) two views
    if place.channels_last:
        x = channels_last_frames(x)
    with FlopCounterMode(display=False) as fc:
        step(model, x, dev, dtype)
    flops_meas = fc.get_total_flops()
    times = []
    for _ in range(args.repeats + 1):
        model.zero_grad(set_to_none=True)
        if dev.type == "cuda":
            torch.cuda.synchronize(dev)
        t0 = time.perf_counter()
        step(model, x, dev, dtype)
        if dev.type == "cuda":
            torch.cuda.synchronize(dev)
        times.append(time.perf_counter() - t0)
    sec = statistics.median(times[1:])                                      # first run warms up
    rate = flops_meas / sec
    scale = t.batch_size / args.measure_batch
    step_flops = flops_meas * scale
    # SimFall training windows of the profile: train share of trajectories x windows per trajectory
    n_traj = sum(sum(c) for c in cfg.simfall.counts.values())
    per_traj = int((cfg.simfall.duration_s - cfg.windows.length_s) / cfg.windows.stride_s) + 1
    train_windows = int(n_traj * cfg.data.split_fractions[0]) * per_traj
    steps_epoch = max(1, train_windows // t.batch_size)
    print(f"profile {args.profile}: ResNet-18 x{t.width_mult}, batch {t.batch_size} windows x 2 views x {f} frames "
          f"at {w}x{h}; ~{train_windows} training windows/epoch ({steps_epoch} steps), {t.epochs} epochs")
    print(f"FLOPs per training step (forward + backward, encoder): {step_flops / 1e12:.2f} TFLOP")
    print(f"measured on {dev} ({torch.get_num_threads()} threads, {'bf16' if dtype else 'fp32'}, "
          f"{'channels-last' if place.channels_last else 'NCHW'}): {sec:.3f} s per "
          f"{args.measure_batch}-window step -> {rate / 1e9:.1f} GFLOP/s")
    cpu_step = step_flops / rate
    print(f"{dev} at that rate: {cpu_step:.1f} s/step, {t.batch_size / cpu_step:.2f} windows/s, "
          f"{cpu_step * steps_epoch * t.epochs / 3600:.1f} h for {t.epochs} epochs (one seed)")
    gpu_step = step_flops / (args.gpu_tflops * 1e12)
    print(f"ESTIMATE for one GPU at an assumed {args.gpu_tflops:.0f} TFLOP/s sustained: {gpu_step * 1e3:.0f} ms/step, "
          f"{t.batch_size / gpu_step:.0f} windows/s, {gpu_step * steps_epoch * t.epochs / 60:.1f} min for "
          f"{t.epochs} epochs (encoder only; {rate and args.gpu_tflops * 1e12 / rate:.0f}x the measured CPU rate); "
          f"N GPUs with DDP: about 1/N of that while the per-GPU batch stays >= 16 windows")
    return 0


if __name__ == "__main__":
    sys.exit(main())
