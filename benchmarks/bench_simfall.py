"""SimFall throughput: rendering frames/s, and where generation time goes for a profile.

    .venv/bin/python benchmarks/bench_simfall.py                    # rendering only (128x96, every domain)
    .venv/bin/python benchmarks/bench_simfall.py --profile smoke    # + generate the smoke benchmark, timed
    .venv/bin/python benchmarks/bench_simfall.py --profile cpu --per-domain 2   # measured subset -> estimate

Rendering: the scene of each domain plus the humanoid (pharl_lib.physics.humanoid; a capsule stand-in
if it is missing), a moving pose, median frames/s over ``--repeats`` runs of ``--frames`` frames.
Generation runs in a fresh artifacts folder (``--out``, default a temporary one) so nothing is reused.
With ``--per-domain N`` only N falls + N daily activities per domain are generated and the profile's
total is extrapolated from the measured seconds per frame (reported as an estimate).
"""
from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402

import pharl_lib  # noqa: E402,F401
import mujoco  # noqa: E402
from pharl_lib.physics.render import FrameRenderer, visual_xml  # noqa: E402
from pharl_lib.simfall.scene import DOMAINS, sample_scene  # noqa: E402
from pharl_lib.seeding import rng  # noqa: E402

STANDIN = ('<body name="person" pos="{x} {y} 1.0"><freejoint/>'
           '<geom type="capsule" size="0.12 0.3" rgba="0.8 0.5 0.4 1"/>'
           '<geom type="sphere" size="0.11" pos="0 0 0.5" rgba="0.9 0.7 0.6 1"/>'
           '<geom type="capsule" fromto="0 0 -0.3 0 0 -0.9" size="0.08" rgba="0.2 0.2 0.5 1"/></body>')


def scene_model(domain: str, width: int, seed: int):
    sc = sample_scene(domain, width, rng(seed, "bench", domain))
    try:
        from pharl_lib.physics import humanoid as hm
        spec = hm.build_humanoid(1.75, 75.0, "male")
        xml = hm.compose_model_xml(spec, sc.worldbody_xml, sc.asset_xml, visual_xml=visual_xml(sc.width, sc.height, sc))
        body = "humanoid"
    except ImportError:
        xml = (f'<mujoco>{visual_xml(sc.width, sc.height, sc)}<asset>{sc.asset_xml}</asset><worldbody>'
               f'{sc.worldbody_xml}{STANDIN.format(x=sc.area[0], y=sc.area[1])}</worldbody></mujoco>')
        body = "capsule stand-in"
    return sc, mujoco.MjModel.from_xml_string(xml), body


def bench_render(width: int, frames: int, repeats: int) -> float:
    rates = {}
    for domain in sorted(DOMAINS):
        sc, m, body = scene_model(domain, width, 0)
        d = mujoco.MjData(m)
        q = np.repeat(m.qpos0[None], frames, 0)
        q[:, 0] += sc.area[0] + np.linspace(0, 1.0, frames)     # walk through the room
        q[:, 1] += sc.area[1]
        runs = []
        with FrameRenderer(m, sc.width, sc.height, headlight=sc.meta["headlight"]) as fr:
            fr.render_trajectory(d, q[:5])                        # warm-up
            for _ in range(repeats):
                t = time.perf_counter()
                fr.render_trajectory(d, q)
                runs.append(frames / (time.perf_counter() - t))
        rates[domain] = statistics.median(runs)
        print(f"render {domain:10s} {sc.width}x{sc.height} ({body}, {m.ngeom} geoms): "
              f"median {rates[domain]:.0f} frames/s over {repeats} x {frames} frames "
              f"(min {min(runs):.0f}, max {max(runs):.0f})")
    allm = statistics.median(rates.values())
    print(f"render median over domains: {allm:.0f} frames/s (target >= 100)")
    return allm


def bench_generate(profile: str, per_domain: int | None, workers: int | None, out: str | None) -> None:
    import pandas as pd
    from pharl_lib import load_config
    from pharl_lib.simfall import generate as gen

    tmp = None
    if out is None:
        tmp = tempfile.TemporaryDirectory(prefix="bench_simfall_")
        out = tmp.name
    os.environ["PHARL_ARTIFACTS"] = out
    full = load_config(profile)
    overrides = {}
    if per_domain is not None:
        overrides["counts"] = {d: [min(per_domain, c[0]), min(per_domain, c[1])] for d, c in full.simfall.counts.items()}
    if workers is not None:
        overrides["workers"] = workers
    cfg = load_config(profile, overrides={"simfall": overrides} if overrides else None)
    n_full = sum(sum(c) for c in full.simfall.counts.values())
    n_run = sum(sum(c) for c in cfg.simfall.counts.values())
    t = time.perf_counter()
    index = gen.generate_simfall(cfg, progress=False)
    wall = time.perf_counter() - t
    root = gen.simfall_root(cfg)
    timing = pd.read_csv(root / "timing.csv")
    report = pd.read_csv(root / "report.csv")
    parts = {k: float(timing[k].sum()) for k in ("sim_s", "render_s", "noise_s", "encode_s", "write_s")}
    busy = sum(parts.values())
    print(f"generate profile={profile} trajectories={len(index)}/{n_run} frames={int(timing['n_frames'].sum())} "
          f"workers={cfg.simfall.workers} width={cfg.simfall.width}: wall {wall:.1f} s")
    print("  share of worker time: " + ", ".join(f"{k[:-2]} {100 * v / busy:.1f}% ({v:.1f} s)" for k, v in parts.items()))
    print(f"  per trajectory: {busy / max(len(timing), 1):.2f} s worker time; retries/failures recorded: {len(report)}")
    if n_run < n_full:
        # extrapolate with seconds per frame (trajectory lengths vary) and the measured parallel efficiency
        frames_per_traj = timing["n_frames"].mean()
        eff = busy / max(wall * cfg.simfall.workers, 1e-9)
        est = busy / timing["n_frames"].sum() * frames_per_traj * n_full / (cfg.simfall.workers * min(eff, 1.0))
        print(f"  ESTIMATE for the full {profile} profile ({n_full} trajectories): ~{est / 60:.1f} min wall "
              f"(from {n_run} measured; parallel efficiency {eff:.2f}, process start-up excluded)")
    if tmp is not None:
        tmp.cleanup()


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--profile", choices=["smoke", "cpu", "paper"], default=None)
    ap.add_argument("--width", type=int, default=128)
    ap.add_argument("--frames", type=int, default=150)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--per-domain", type=int, default=None, help="generate only N falls + N ADLs per domain")
    ap.add_argument("--workers", type=int, default=None)
    ap.add_argument("--out", default=None, help="artifacts root for the generation run (default: temporary)")
    ap.add_argument("--no-render", action="store_true")
    a = ap.parse_args(argv)
    if not a.no_render:
        bench_render(a.width, a.frames, a.repeats)
    if a.profile:
        bench_generate(a.profile, a.per_domain, a.workers, a.out)


if __name__ == "__main__":
    main()
