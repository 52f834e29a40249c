"""SimFall throughput: rendering and simulation against their bare bounds, and where generation time goes.

    .venv/bin/python -m benchmarks.bench_simfall                    # rendering + simulation (every domain)
    .venv/bin/python -m benchmarks.bench_simfall --profile smoke    # + generate the smoke benchmark, timed
    .venv/bin/python -m benchmarks.bench_simfall --profile cpu --per-domain 2   # measured subset -> estimate

Rendering: the scene of each domain plus the humanoid (pharl_lib.physics.humanoid; a capsule stand-in
if it is missing), a moving pose, median frames/s over ``--repeats`` runs of ``--frames`` frames, and
beside it, in the same run, the bare bound: ``mjr_render`` + ``mjr_readPixels`` of the same scene into
the same context at the same size (no scene update, no kinematics, no copy); the ratio of the CPU time
per frame is printed (target >= 0.8).

Simulation: ``--sim-tasks`` scenarios per domain (the cpu profile's first falls and daily activities,
seeded as the generator seeds them) through ``pharl_lib.simfall.episode.simulate``, timed in CPU
seconds, against the CPU time spent inside ``mj_step`` in a second run of the same scenario (same model,
same states; measured by timing each ``mj_step`` call): the ratio is the share of the simulation that is
physics rather than Python control (target >= 0.9).
Generation runs in a fresh artifacts folder (``--out``, default a temporary one) so nothing is reused.
With ``--per-domain N`` only N falls + N daily activities per domain are generated and the profile's
total is extrapolated from the measured seconds per frame (reported as an estimate).
"""
from __future__ import annotations

import argparse
import os
import statistics
import tempfile
import time

import numpy as np

import pharl_lib  # noqa: F401
import mujoco
from pharl_lib.physics.render import FrameRenderer, visual_xml
from pharl_lib.simfall.scene import DOMAINS, sample_scene
from pharl_lib.seeding import rng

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


def bare_render(fr: FrameRenderer, frames: int) -> None:
    """The bound of :meth:`FrameRenderer.render_trajectory`: render + read back the already-updated scene."""
    for _ in range(frames):
        fr.draw_scene()


def bench_render(width: int, frames: int, repeats: int) -> float:
    rates, ratios = {}, {}
    for domain in sorted(DOMAINS):
        sc, m, body = scene_model(domain, width, 0)
        d = mujoco.MjData(m)
        q = np.repeat(m.qpos0[None], frames, 0)
        q[:, 0] += sc.area[0] + np.linspace(0, 1.0, frames)     # walk through the room
        q[:, 1] += sc.area[1]
        runs, ours_cpu, bare_cpu = [], [], []
        with FrameRenderer(m, sc.width, sc.height, headlight=sc.meta["headlight"]) as fr:
            fr.render_trajectory(d, q[:5])                        # warm-up
            bare_render(fr, 5)
            for r in range(repeats):                              # alternate the order to cancel drift
                for which in ((0, 1) if r % 2 == 0 else (1, 0)):
                    t, c = time.perf_counter(), time.process_time()
                    if which == 0:
                        fr.render_trajectory(d, q)
                        runs.append(frames / (time.perf_counter() - t))
                        ours_cpu.append(time.process_time() - c)
                    else:
                        bare_render(fr, frames)
                        bare_cpu.append(time.process_time() - c)
        rates[domain] = statistics.median(runs)
        ratios[domain] = statistics.median(b / o for b, o in zip(bare_cpu, ours_cpu))
        print(f"render {domain:10s} {sc.width}x{sc.height} ({body}, {m.ngeom} geoms): "
              f"median {rates[domain]:.0f} frames/s over {repeats} x {frames} frames "
              f"(min {min(runs):.0f}, max {max(runs):.0f}); CPU per frame: ours {1e3 * statistics.median(ours_cpu) / frames:.2f} ms, "
              f"bare mjr_render + readback {1e3 * statistics.median(bare_cpu) / frames:.2f} ms, "
              f"ratio bare/ours {ratios[domain]:.2f}")
    allm = statistics.median(rates.values())
    print(f"render median over domains: {allm:.0f} frames/s (target >= 100); "
          f"bare mjr_render + readback / ours {statistics.median(ratios.values()):.2f} (median of the paired "
          f"ratios; target >= 0.8)")
    return allm


def _steps_cpu(fn) -> float:
    """CPU seconds spent inside ``mujoco.mj_step`` while ``fn()`` runs (each call timed)."""
    orig, clock, acc = mujoco.mj_step, time.process_time, [0.0]

    def step(m, d):
        t = clock()
        orig(m, d)
        acc[0] += clock() - t

    mujoco.mj_step = step
    try:
        fn()
    finally:
        mujoco.mj_step = orig
    return acc[0]


def bench_simulate(per_domain: int, repeats: int) -> float:
    """The generator's simulation against the time inside its ``mj_step`` calls, same scenarios."""
    from pharl_lib import load_config
    from pharl_lib.simfall import backend
    from pharl_lib.simfall import generate as gen

    cfg = load_config("cpu")
    s = cfg.simfall
    ratios = {}
    for domain in sorted(s.counts):
        n_fall, _ = s.counts[domain]
        tasks = [t for t in gen.plan_tasks(cfg) if t["domain"] == domain]
        pick = tasks[:per_domain] + tasks[n_fall:n_fall + per_domain]      # falls and daily activities
        scen = [gen.sample_task(t, s.seed, s.width, s.duration_s, 0) for t in pick]
        ours, bare, steps = [], [], 0
        for r in range(repeats):
            tot, inside = 0.0, 0.0
            for scene, scenario in scen:
                def sim():
                    return backend.simulate(scenario, scene, sim_dt=s.sim_dt)
                try:
                    c = time.process_time()
                    res = sim()
                    tot += time.process_time() - c
                    inside += _steps_cpu(sim)
                    steps += res.n_steps if r == 0 else 0
                except backend.SimulationUnstable:
                    continue
            ours.append(tot)
            bare.append(inside)
        ratios[domain] = statistics.median(b / o for b, o in zip(bare, ours))
        print(f"simulate {domain:10s} {len(scen)} scenarios, {steps} steps: {steps / statistics.median(ours):.0f} steps "
              f"per CPU-s, bare mj_step {steps / statistics.median(bare):.0f}; ratio {ratios[domain]:.2f}")
    allm = statistics.median(ratios.values())
    print(f"simulate median over domains: simulation / bare mj_step {allm:.2f} (target >= 0.9)")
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
    ap.add_argument("--sim-tasks", type=int, default=2, help="falls and daily activities per domain simulated "
                    "against bare mj_step (0: skip)")
    a = ap.parse_args(argv)
    if not a.no_render:
        bench_render(a.width, a.frames, a.repeats)
    if a.sim_tasks:
        bench_simulate(a.sim_tasks, max(1, a.repeats // 2))
    if a.profile:
        bench_generate(a.profile, a.per_domain, a.workers, a.out)


if __name__ == "__main__":
    main()
