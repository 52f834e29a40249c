"""Physics-labelling speed: seconds of video labelled per CPU-second (target >= 25) and the simulation
step rates against bare ``mj_step`` loops on the same models (target ratio >= 0.9). Medians over repeats.

Test motion: :func:`pharl_lib.physics.synthetic_fall.synthetic_fall` (the de Leva humanoid standing, pushed,
falling nearly limp, plus one that keeps standing), its site positions passed through the estimator-noise
model - so the numbers do not need the SimFall generator.

Measured side by side in each repeat: the whole labeller (``label_trajectory_contacts``: cleaning,
retargeting, tracking, continuations), split into retargeting and simulation; the tracking rollout
(``mujoco.rollout`` of the tracking controls) against a bare Python ``mj_step`` loop of the tracking
model for as many steps; and the continuations (``SettingRun.continuations``: states, batched rollout, contact
records) against a bare ``mj_step`` loop over the same boundary states with the same frozen targets -
the same physics, step for step. ``--workers`` (default 1, as each contacts process runs) sets the
rollout threads; CPU time counts all of them.

    .venv/bin/python -m benchmarks.bench_labels [--duration 6] [--repeats 3] [--profile cpu] [--workers 1]
"""
from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

import pharl_lib  # noqa: F401  (MUJOCO_GL before mujoco)
import mujoco

from pharl_lib import load_config
from pharl_lib import motion as M
from pharl_lib.physics import retarget as RT
from pharl_lib.physics import reference_motion as REF
from pharl_lib.physics import rollout as R
from pharl_lib.physics import labeller as S
from pharl_lib.physics.synthetic_fall import synthetic_fall


def windows(T: int, fps: float, length_s: float, stride_s: float):
    L, st = int(round(length_s * fps)), int(round(stride_s * fps))
    return [(t0, t0 + L) for t0 in range(0, T - L + 1, st)]


def bare_step_rate(model, qpos, qvel, ctrl, nstep: int) -> float:
    """Steps per CPU-second of a plain Python ``mj_step`` loop (no control updates, no recording)."""
    d = mujoco.MjData(model)
    d.qpos[:] = qpos
    d.qvel[:] = qvel
    d.ctrl[:] = ctrl
    t = time.process_time()
    for _ in range(nstep):
        mujoco.mj_step(model, d)
    return nstep / (time.process_time() - t)


def bare_continuations(run, boundaries, horizon_s: float, velocity: str) -> int:
    """Bare ``mj_step`` loop over the continuations' start states and frozen targets; returns the steps."""
    m, d = run.m_cont, mujoco.MjData(run.m_cont)
    T = len(run.ref)
    nstep = max(1, int(round(horizon_s / run.p.dt)))
    starts = []
    for b in boundaries:
        i = int(min(max(b, 0), T - 1))
        q = REF.lift_out_of_floor(m, d, run.ref[i])
        v = run.vel[i] if velocity == "finite-difference" else np.zeros(m.nv)
        starts.append((R.make_state(m, d, q, v), run.ctrl[i]))
    t = time.process_time()
    for s0, c in starts:
        mujoco.mj_setState(m, d, s0, R.STATE_SPEC)
        d.ctrl[:] = c
        for _ in range(nstep):
            mujoco.mj_step(m, d)
    return len(starts) * nstep, time.process_time() - t


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=6.0, help="seconds of video per trajectory")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--profile", default="cpu")
    ap.add_argument("--workers", type=int, default=1, help="rollout threads (physics.workers)")
    args = ap.parse_args()
    cfg = load_config(args.profile, overrides={"physics": {"workers": args.workers}})
    fps = 30.0
    cases = [("backward", True), ("forward", True), ("left", True), ("backward", False)]
    motions = []
    for k, (direction, fall) in enumerate(cases):
        sf = synthetic_fall(direction=direction, duration_s=args.duration, release_s=2.0, fps=fps, fall=fall,
                              seed=k)
        j, c = M.add_estimator_noise(sf["joints"], fps, sf["camera_pos"], cfg.motion.noise_level, cfg.motion.seed,
                                     (f"bench-{k}",))
        motions.append(M.validate_motion(j, c, fps, "synthetic+noise", name=f"bench-{k}"))
    wins = windows(len(motions[0].joints), fps, cfg.windows.length_s, cfg.windows.stride_s)

    speeds, ratios, cratios, ik_err, ik_share = [], [], [], [], []
    import pharl_lib.physics.labeller as S_mod

    for _ in range(args.repeats):
        video_s, cpu_s, ik_s = 0.0, 0.0, 0.0
        for mot in motions:
            orig = S_mod.RT.retarget
            acc = [0.0]

            def timed_retarget(*a, **kw):
                t0 = time.process_time()
                try:
                    return orig(*a, **kw)
                finally:
                    acc[0] += time.process_time() - t0

            S_mod.RT.retarget = timed_retarget
            try:
                t = time.process_time()
                out = S.label_trajectory_contacts(mot, wins, cfg)
                cpu_s += time.process_time() - t
            finally:
                S_mod.RT.retarget = orig
            ik_s += acc[0]
            video_s += mot.duration_s
            ik_err.append(out["meta"]["fit_error_mean_m"])
        speeds.append(video_s / cpu_s)
        ik_share.append(ik_s / cpu_s)
        # step rate: the tracking rollout vs a bare mj_step loop, same model and start
        mot = motions[0]
        rt = RT.retarget(mot.joints, mot.conf, mot.fps)
        run = R.SettingRun(rt, R.SimParams(dt=cfg.physics.sim_dt), cfg.physics.workers, 0.033)
        ctrl = run.track_controls(run.p.dt)
        d = mujoco.MjData(run.m_track)
        q0 = REF.lift_out_of_floor(run.m_track, d, run.ref[0])
        s0 = R.make_state(run.m_track, d, q0, run.vel[0])
        t = time.process_time()
        R.mj_rollout.rollout(run.m_track, d, s0, ctrl[None], control_spec=R.TRACK_CTRL_SPEC)
        ours = len(ctrl) / (time.process_time() - t)
        bare = bare_step_rate(run.m_track, q0, run.vel[0], run.ctrl[0], len(ctrl))
        ratios.append(ours / bare)
        # continuations: the stage's function vs a bare loop over the same states and targets
        bounds = sorted({b for _, b in wins})
        t = time.process_time()
        _, _, info = run.continuations(bounds, cfg.physics.horizon_s, cfg.physics.boundary_velocity)
        c_ours = info["steps"] / (time.process_time() - t)
        n_bare, t_bare = bare_continuations(run, bounds, cfg.physics.horizon_s, cfg.physics.boundary_velocity)
        cratios.append(c_ours / (n_bare / t_bare))
    print(f"trajectories: {len(motions)} x {args.duration:.1f} s at {fps:.0f} fps, {len(wins)} windows each, "
          f"horizon {cfg.physics.horizon_s} s, boundary velocity {cfg.physics.boundary_velocity}, "
          f"noise level {cfg.motion.noise_level}, workers {cfg.physics.workers}")
    print(f"labelling speed: {statistics.median(speeds):.1f} s of video per CPU-second "
          f"(median of {args.repeats}; runs {', '.join(f'{s:.1f}' for s in speeds)}; target >= 25); "
          f"retargeting {100 * statistics.median(ik_share):.0f} % of it")
    print(f"step rate, tracking rollout / bare mj_step loop: {statistics.median(ratios):.2f} "
          f"(median; runs {', '.join(f'{r:.2f}' for r in ratios)}; target >= 0.9)")
    print(f"step rate, continuations / bare mj_step loop (same states and targets): {statistics.median(cratios):.2f} "
          f"(median; runs {', '.join(f'{r:.2f}' for r in cratios)}; target >= 0.9)")
    print(f"IK fit error on noisy joints (mean per joint): {1000 * float(np.median(ik_err)):.1f} mm")


if __name__ == "__main__":
    main()
