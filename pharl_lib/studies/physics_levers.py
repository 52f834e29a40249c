"""The labeller's model as its cost: what the tracking humanoid is made of, and what each cheaper setting
would buy in speed and cost in label fidelity - measured, not adopted (no default changes here).

    MUJOCO_GL=egl .venv/bin/python -m pharl_lib.studies.physics_levers                  # 5 falls + 5 ADLs per domain
    .venv/bin/python -m pharl_lib.studies.physics_levers --per-domain 3,2 --out artifacts/levers

Builds (or reuses, in ``--out``) a small SimFall world of the profile (``simfall.counts`` cut to
``--per-domain FALLS,ADLS``) up to its motion stage, then for every trajectory runs the contacts stage's
``label_trajectory_contacts`` once per setting below, one process and one thread (as each contacts worker
runs), the settings in rotating order per trajectory so the machine's drift hits them alike:

* the model: geoms and which pairs can collide (contype / conaffinity), contacts and constraint rows per
  step, solver iterations per step (a Python ``mj_step`` replay of the tracking rollouts), timestep,
  solver settings, IK iterations;
* per setting: CPU-s per trajectory of retargeting (IK, and its mean fit error) and of the simulation
  (tracking + continuations), the stage's speed-up over the defaults, the windows' union labels against
  the defaults' (agreement, Cohen's kappa, windows whose label changed, by class), flagged windows, and
  against SimFall's ground truth (union macro-F1). A reference row redraws the estimator noise (motion seed
  1 instead of 0) with every setting at its default: how much the labels move for no change of the model.

A model setting is applied to every model the labeller compiles (``rollout.build_model``, also the
half-timestep retry); the timestep through ``physics.sim_dt``; IK settings through ``retarget.fit_joints``.
Non-IK settings reuse the defaults' retargeting, so their IK time is the defaults'.
"""
from __future__ import annotations

import argparse
import contextlib
import dataclasses
import json
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

import mujoco
import numpy as np

# (name, kind, value): kind "opt" sets MjModel.opt fields, "dt" physics.sim_dt, "ik" fit_joints keywords
LEVERS = [
    ("defaults", "opt", {}),
    ("solver iterations 100 -> 10", "opt", {"iterations": 10}),
    ("solver iterations 100 -> 3", "opt", {"iterations": 3}),
    ("solver tolerance 1e-8 -> 1e-5", "opt", {"tolerance": 1e-5}),
    ("line-search iterations 50 -> 10", "opt", {"ls_iterations": 10}),
    ("solver Newton -> CG", "opt", {"solver": int(mujoco.mjtSolver.mjSOL_CG)}),
    ("solver Newton -> PGS", "opt", {"solver": int(mujoco.mjtSolver.mjSOL_PGS)}),
    ("integrator implicitfast -> Euler", "opt", {"integrator": int(mujoco.mjtIntegrator.mjINT_EULER)}),
    ("timestep 2 ms -> 4 ms", "dt", 0.004),
    ("timestep 2 ms -> 5 ms", "dt", 0.005),
    ("IK iterations 12 -> 6 (first frame 60 -> 30)", "ik", {"iters": 6, "iters_first": 30}),
    ("IK iterations 12 -> 3 (first frame 60 -> 30)", "ik", {"iters": 3, "iters_first": 30}),
    ("IK tolerance 2 mm -> 30 mm", "ik", {"tol": 0.03}),
    ("timestep 4 ms + IK 6 + solver iterations 10", "combo", {"dt": 0.004, "ik": {"iters": 6, "iters_first": 30},
                                                            "opt": {"iterations": 10}}),
    ("reference: estimator noise redrawn (motion.seed 0 -> 1)", "noise", 1),
]


def _parts(kind: str, value) -> tuple[dict, float | None, dict]:
    if kind in ("opt", "noise"):
        return ({} if kind == "noise" else value), None, {}
    if kind == "opt":
        return value, None, {}
    if kind == "dt":
        return {}, value, {}
    if kind == "ik":
        return {}, None, value
    return value.get("opt", {}), value.get("dt"), value.get("ik", {})


@contextlib.contextmanager
def model_options(opt: dict):
    """Every model ``rollout.build_model`` compiles gets ``opt`` set on ``model.opt``."""
    from ..physics import rollout as R

    orig = R.build_model

    def build(*a, **kw):
        spec, m = orig(*a, **kw)
        for k, v in opt.items():
            setattr(m.opt, k, v)
        return spec, m

    R.build_model = build
    try:
        yield
    finally:
        R.build_model = orig


def retarget(mot, ik: dict):
    """What ``label_trajectory_contacts`` does before simulating: clean, then retarget (IK keywords ``ik``)."""
    from .. import motion as M
    from ..physics import retarget as RT
    from ..physics.labeller import replace_name

    cleaned, _ = M.prepare_motion(replace_name(mot, mot.name))
    return RT.retarget(cleaned.joints, cleaned.conf, cleaned.fps, name=mot.name, **ik)


def model_facts(cfg, runs) -> list[str]:
    """The tracking model's make-up, and contacts / constraint rows / solver iterations per step over the
    tracking rollouts of ``runs`` (``SettingRun`` objects), replayed step by step."""
    from ..physics import humanoid as H
    from ..physics import rollout as R
    from ..physics import retarget as RT

    m = runs[0].m_track
    hum = RT.body_geoms(m)
    world = [g for g in range(m.ngeom) if g not in set(hum.tolist())]

    def can(a, b):
        return bool((m.geom_contype[a] & m.geom_conaffinity[b]) or (m.geom_contype[b] & m.geom_conaffinity[a]))

    self_pairs = sum(can(a, b) for i, a in enumerate(hum) for b in hum[i + 1:])
    env_pairs = sum(can(a, b) for a in hum for b in world)
    ncon, nefc, niter, steps = [], [], [], 0
    for run in runs:
        mt = run.m_track
        d = mujoco.MjData(mt)
        q0 = R.lift_out_of_floor(mt, d, run.ref[0])
        s0 = R.make_state(mt, d, q0, run.vel[0])
        mujoco.mj_setState(mt, d, s0, R.STATE_SPEC)
        d.eq_active[:] = mt.eq_active0
        ctrl = run.track_controls(run.p.dt)
        for row in ctrl:
            mujoco.mj_setState(mt, d, row, R.TRACK_CTRL_SPEC)
            mujoco.mj_step(mt, d)
            ncon.append(d.ncon)
            nefc.append(d.nefc)
            niter.append(int(d.solver_niter[0]))
        steps += len(ctrl)
    o = m.opt
    solver = mujoco.mjtSolver(o.solver).name
    integ = mujoco.mjtIntegrator(o.integrator).name
    ncon, nefc, niter = np.array(ncon), np.array(nefc), np.array(niter)
    return [
        f"tracking model: {m.nbody} bodies, nv {m.nv}, {m.nu} PD actuators, {m.neq} welds, {m.nsensor} sensors "
        f"({m.nsensordata} values); {m.ngeom} geoms = {len(hum)} humanoid (capsules, a sphere, boxes) + "
        f"{len(world)} world (the floor plane)",
        f"collision filter: humanoid geoms contype {sorted(set(m.geom_contype[hum].tolist()))} / conaffinity "
        f"{sorted(set(m.geom_conaffinity[hum].tolist()))}: {self_pairs} humanoid-humanoid pairs can collide, "
        f"{env_pairs} humanoid-world pairs (self-collision already excluded)",
        f"per step over {len(runs)} tracking rollouts ({steps} steps): contacts mean {ncon.mean():.1f} (max {ncon.max()}), "
        f"constraint rows mean {nefc.mean():.1f} (max {nefc.max()}), solver iterations mean {niter.mean():.2f} "
        f"(max {niter.max()}, share of steps at 1: {np.mean(niter <= 1):.2f})",
        f"options: timestep {o.timestep * 1000:g} ms, integrator {integ}, cone {mujoco.mjtCone(o.cone).name}, solver "
        f"{solver}, iterations {o.iterations}, tolerance {o.tolerance:g}, line-search iterations {o.ls_iterations}",
        f"IK: fit_joints iters_first 60 (first frame, with up to 8 restarts), iters 12 per frame, tol 2 mm; "
        f"17 site Jacobians per iteration ({H.__name__.split('.')[-1]} sites)",
    ]


def labels_of(win, contacts, fall, cfg):
    from ..physics.labels import window_labels

    return window_labels(win, contacts, fall, threshold=cfg.physics.impulse_threshold)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--profile", default="cpu")
    ap.add_argument("--per-domain", default="5,5", help="FALLS,ADLS per domain (default 5,5: 40 trajectories)")
    ap.add_argument("--out", default=None, help="artifacts folder for the small world (default: temporary)")
    ap.add_argument("--facts-trajectories", type=int, default=6, help="tracking rollouts replayed for the facts")
    args = ap.parse_args(argv)
    out = Path(args.out) if args.out else Path(tempfile.mkdtemp(prefix="levers_"))
    os.environ["PHARL_ARTIFACTS"] = str(out)

    from .. import load_config, pipeline
    from ..motion import load_motion, noisy_motion_from_gt
    from ..outcomes import CLASS_NAMES
    from ..physics import retarget as RT
    from ..physics import rollout as R
    from ..physics.fidelity import agreement
    from ..physics.labeller import label_trajectory_contacts

    falls, adls = (int(x) for x in args.per_domain.split(","))
    base = load_config(args.profile)
    counts = {d: [min(falls, c[0]), min(adls, c[1])] for d, c in base.simfall.counts.items()}
    cfg = load_config(args.profile, overrides={"simfall": {"counts": counts}, "physics": {"workers": 1}})
    index = pipeline.benchmark(cfg, progress=False)
    mdir = pipeline.motion(cfg, index)
    win = pipeline.windows(cfg, index)
    cdir = pipeline.contacts(cfg, index, win, progress=False)       # the stage itself, to check the defaults
    fall = dict(zip(index.traj_id, index.fall.astype(bool)))
    gt = pipeline.gt_labels(cfg, index, win)
    tids = [t for t in win.traj_id.unique() if (mdir / f"{t}.npz").exists()]
    bounds = {t: [(int(a), int(b)) for a, b in zip(w.t0, w.t1)] for t, w in win.groupby("traj_id", sort=False)}
    truth = pipeline.simfall_ground_truth(cfg, index, tids)

    cpu_ik = {name: [] for name, _, _ in LEVERS}
    fit_mm = {name: [] for name, _, _ in LEVERS}
    cpu_sim = {name: [] for name, _, _ in LEVERS}
    contacts = {name: {} for name, _, _ in LEVERS}
    facts_runs = []
    for k, tid in enumerate(tids):
        mot = load_motion(mdir / f"{tid}.npz")
        rts = {}
        order = LEVERS[k % len(LEVERS):] + LEVERS[:k % len(LEVERS)]
        mots = {"{}": mot}
        for name, kind, value in order:
            opt, dt, ik = _parts(kind, value)
            key = json.dumps(ik, sort_keys=True) if kind != "noise" else f"noise{value}"
            if kind == "noise":
                tr = truth[tid]
                mots[key] = noisy_motion_from_gt(tr["joints"], tr["fps"], tr["camera_pos"],
                                                 dataclasses.replace(cfg.motion, seed=int(value)), tid)
            if key not in rts:
                t = time.process_time()
                rts[key] = retarget(mots.get(key, mot), ik)
                rts[key + "cpu"] = time.process_time() - t
        for name, kind, value in order:
            opt, dt, ik = _parts(kind, value)
            key = json.dumps(ik, sort_keys=True) if kind != "noise" else f"noise{value}"
            c = cfg if dt is None else load_config(args.profile, overrides={
                "simfall": {"counts": counts}, "physics": {"workers": 1, "sim_dt": dt}})
            with model_options(opt):
                t = time.process_time()
                res = label_trajectory_contacts(mots.get(key, mot), bounds[tid], c, traj_id=tid, retargeted=rts[key])
                cpu_sim[name].append(time.process_time() - t)
            cpu_ik[name].append(rts[key + "cpu"])
            fit_mm[name].append(1000 * rts[key].mean_error)
            contacts[name][tid] = json.loads(json.dumps(res))          # the stage's JSON round trip
        if len(facts_runs) < args.facts_trajectories:
            facts_runs.append(R.SettingRun(rts["{}"], R.params_from_cfg(cfg.physics), 1, 0.033))
        print(f"\r{k + 1}/{len(tids)} trajectories", end="", file=sys.stderr, flush=True)
    print(file=sys.stderr)
    # the defaults must be what the contacts stage itself writes
    same = [tid for tid in tids if (cdir / f"{tid}.json").exists()
            and json.loads((cdir / f"{tid}.json").read_text())["records"] == contacts["defaults"][tid]["records"]]

    print(f"profile {cfg.profile}, simfall.counts {counts}: {len(tids)} trajectories, {len(win)} windows; "
          f"{time.strftime('%Y-%m-%d')}; one process, one thread")
    for line in model_facts(cfg, facts_runs):
        print("  " + line)
    w = win[win.traj_id.isin(tids)]
    lab = {name: labels_of(w, contacts[name], fall, cfg) for name, _, _ in LEVERS}
    ref = lab["defaults"]["union"].to_numpy()
    g = gt.loc[w.index, "gt_union"].to_numpy()
    n = len(tids)
    base_ik = sum(cpu_ik["defaults"]) / n
    base_sim = sum(cpu_sim["defaults"]) / n
    rows = []
    for name, _, _ in LEVERS:
        y = lab[name]["union"].to_numpy()
        ik, sim = sum(cpu_ik[name]) / n, sum(cpu_sim[name]) / n
        a = agreement(ref, y)
        cm = a["confusion"]
        moves = ", ".join(f"{CLASS_NAMES[i][0]}->{CLASS_NAMES[j][0]} {cm[i, j]}" for i in range(3) for j in range(3)
                          if i != j and cm[i, j])
        paired = statistics.median((bi + bs) / (li + ls) for bi, bs, li, ls in
                                   zip(cpu_ik["defaults"], cpu_sim["defaults"], cpu_ik[name], cpu_sim[name]))
        flagged = int((lab[name]["label_flag"].fillna("") != "").sum())
        rows.append((name, ik, float(np.mean(fit_mm[name])), sim, (base_ik + base_sim) / (ik + sim), paired,
                     a["accuracy"], a["kappa"], int((y != ref).sum()), moves or "-", flagged,
                     agreement(g, y)["macro_f1"], " / ".join(str(int((y == c).sum())) for c in range(3))))
    print("| setting | IK CPU-s/traj (fit error) | simulation CPU-s/traj | contacts speed-up (total; median paired) | "
          "union agreement with defaults (kappa) | windows changed: by class | flagged windows | "
          "union macro-F1 vs ground truth | S / T / H windows |")
    print("|---|---:|---:|---:|---:|---|---:|---:|---:|")
    for r in rows:
        print(f"| {r[0]} | {r[1]:.3f} ({r[2]:.1f} mm) | {r[3]:.3f} | {r[4]:.2f}x ({r[5]:.2f}x) | {r[6]:.3f} ({r[7]:.2f}) | "
              f"{r[8]}: {r[9]} | {r[10]} | {r[11]:.3f} | {r[12]} |")
    print(f"defaults equal the contacts stage's own records for {len(same)}/{len(tids)} trajectories "
          f"(artifacts {out})")


if __name__ == "__main__":
    main()
