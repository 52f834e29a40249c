"""MuJoCo simulation of retargeted motion -> contact descriptors on the video clock (paper §3.4; docs/design.md §7).

This module is the front door; reference motion preparation lives in :mod:`pharl_lib.physics.reference_motion` and the
rollout core (settings, models, batched rollouts, divergence checks) in :mod:`pharl_lib.physics.rollout`.

For one trajectory, :func:`label_trajectory_contacts`:

1. cleans the motion (``motion.prepare_motion``: short gaps interpolated, long gaps and implausible bones
   reported) and retargets it (``retarget.retarget``: stature, IK, floor);
2. **tracking simulation** of the whole trajectory: PD position actuators track the retargeted hinge
   angles (linearly interpolated between frames, lightly smoothed, led by the PD lag kv/kp); the root is
   unactuated except while the reference is upright (:func:`upright_frames`), when the humanoid's soft
   mocap weld ``support`` follows the reference root pose (``root_assist`` = its solref time constant,
   default 0.04 s; ``None`` = never assisted) - standing needs balance, a fall is left to physics. On the
   built-in limp falls (backward / forward / sideways) head and trunk onsets came within 0-60 ms of the
   ground truth and impulses within about 30 %; unassisted tracking was 100-700 ms late.
   ``SimParams.weak_assist`` adds a second, weak *posture* weld (0.15 s) while the reference is not upright
   but settled (root slower than ``weak_max_speed`` = 0.5 m/s: lying, kneeling, on hands and knees), its
   target root lowered so the lowest geom is ``weak_floor`` = 10 cm below the floor (the floor, not the
   noisy estimated root height, decides the height; the weld only holds the posture an unbalanced PD body
   cannot hold). Descents and impacts stay unassisted. Off in ``SimParams()``, on by default in
   :func:`label_trajectory_contacts` (``weak_assist=None`` turns it off): on the cpu SimFall benchmark it
   removed most Trunk labels the unassisted body invented by collapsing out of protective postures
   (pharl_lib/studies/label_fidelity.py; union macro-F1 0.79 -> 0.84).
   Contacts -> records with ``source = "window"`` (times on the video clock);
3. **continuations**: from every window boundary ``t1`` (frame) the reference state (lifted out of the floor
   if it penetrates) is simulated for ``horizon_s`` with targets frozen and no assist; boundary velocity
   ``"zero"`` (the paper's choice) or ``"finite-difference"`` (``mj_differentiatePos`` on the smoothed
   reference, central differences). Records carry ``source = "continuation"`` and ``boundary_frame = t1``;
   ``meta["boundary_frames"]`` lists every simulated boundary (also those without contact);
4. optional **K perturbed runs** (``perturbations``; mass x U(0.85, 1.15), friction U(0.5, 1.0) x the
   nominal, solref time constant U(0.01, 0.03), PD gains x log-U(0.5, 2)); records then carry ``run``
   (0 = nominal) and ``labels.window_labels`` combines the runs by majority.

With ``physics.head_clearance_m`` > 0 every head record gets ``ref_head_z``: the lowest head-joint height
(m) of the labeller's input motion (gap-filled, retarget's floor shift applied) over the frames within
:data:`HEAD_CLEARANCE_TOL_S` of the record's interval (NaN past the video's end);
``labels.window_labels(head_clearance=...)`` drops head records whose input head stayed higher
(:func:`annotate_head_clearance`). Off by default: the records are then exactly as before.

All simulation runs through ``mujoco.rollout`` (no per-step Python work; continuations are batched over
boundaries and threads). **Divergence** (NaN, |qvel| > 500, an automatic reset after a bad acceleration,
MuJoCo bad-state or buffer-full warnings, the root leaving the scene) is retried once at half the timestep; if it still fails the tracking run or
the boundary is listed in ``flags`` (``{"reason"}`` or ``{"boundary_frame", "reason"}``) and
``labels.window_labels`` marks the affected windows - nothing is labelled silently.
"""
from __future__ import annotations

import time
from dataclasses import asdict, replace

import numpy as np

from .. import motion as motion_mod
from . import retarget as RT
from .rollout import WEAK_ASSIST, WEAK_FLOOR, WEAK_MAX_SPEED, SettingRun, SimParams, params_from_cfg, perturbed_params


def _as_motion(motion) -> motion_mod.Motion:
    if isinstance(motion, motion_mod.Motion):
        return motion
    if isinstance(motion, dict):
        return motion_mod.validate_motion(motion["joints"], motion.get("conf", np.ones(np.shape(motion["joints"])[:2])),
                                          motion["fps"], motion.get("source", ""), motion.get("name", "motion"))
    raise TypeError("motion must be a motion.Motion or a dict with joints/conf/fps")


HEAD_CLEARANCE_TOL_S = 0.1     # s either side of a head record searched for the input motion's lowest head


def annotate_head_clearance(records: list[dict], joints: np.ndarray, fps: float, floor_shift: float = 0.0,
                            tol_s: float = HEAD_CLEARANCE_TOL_S) -> list[dict]:
    """Set ``ref_head_z`` on every head record (in place; returns ``records``): the minimum over the frames
    ``[t_start - tol_s, t_end + tol_s]`` of the input motion's head-joint height ``joints`` (T, 17, 3) less
    ``floor_shift`` (what :func:`pharl_lib.physics.retarget.retarget` subtracted from the root height); NaN
    where no such frame has a head (the interval lies past the video's end)."""
    z = np.asarray(joints, float)[:, motion_mod.J["head"], 2] - float(floor_shift)   # (T,)
    T = len(z)
    for r in records:
        if r.get("group") != "head":
            continue
        a = max(0, int(np.floor((float(r["t_start"]) - tol_s) * fps)))
        b = min(T, int(np.ceil((float(r["t_end"]) + tol_s) * fps)) + 1)
        seg = z[a:b][np.isfinite(z[a:b])] if a < b else z[:0]
        r["ref_head_z"] = float(seg.min()) if len(seg) else float("nan")
    return records


def boundary_frames_of(window_bounds_frames) -> list[int]:
    """Sorted unique window-end frames from ``[(t0, t1), ...]`` (or a DataFrame with t0/t1)."""
    if hasattr(window_bounds_frames, "columns"):
        ends = window_bounds_frames["t1"].tolist()
    else:
        ends = [int(t1) for _, t1 in window_bounds_frames]
    return sorted({int(e) for e in ends})


def label_trajectory_contacts(motion, window_bounds_frames, cfg, traj_id: str | None = None,
                              boundary_velocity: str | None = None, horizon_s: float | None = None,
                              root_assist: float | None = 0.04, smooth_s: float = 0.033,
                              retargeted: RT.RetargetResult | None = None, params: SimParams | None = None,
                              weak_assist="config", weak_floor="config", weak_max_speed="config") -> dict:
    """One trajectory's contact descriptors: ``{"records": [...], "meta": {...}, "flags": [...]}``.

    ``motion``: a :class:`pharl_lib.motion.Motion` (or dict with joints/conf/fps). ``window_bounds_frames``:
    ``[(t0, t1), ...]`` on the motion's frame clock. ``cfg``: a :class:`~pharl_lib.config.Config` or its
    ``physics`` section (``sim_dt, horizon_s, boundary_velocity, friction, solref_timeconst,
    perturbations, workers, seed``). ``boundary_velocity`` / ``horizon_s`` override the config (sensitivity
    analysis); ``params`` overrides the nominal physical setting; ``retargeted`` skips cleaning and IK.
    ``weak_assist`` / ``weak_floor``: the posture weld of the tracking run while the reference is not upright
    (:class:`SimParams`; default on: 0.15 s, only while the reference root is slower than 0.5 m/s, target
    10 cm below the floor; ``weak_assist=None`` = the original unassisted run). Ignored when ``params`` is
    given. Left at ``"config"``, they come from ``physics.posture_hold`` (0 = off), ``posture_floor`` and
    ``posture_max_speed`` (defaults :data:`WEAK_ASSIST`, :data:`WEAK_FLOOR`, :data:`WEAK_MAX_SPEED`).
    """
    phys = getattr(cfg, "physics", cfg)
    if weak_assist == "config":
        weak_assist = getattr(phys, "posture_hold", WEAK_ASSIST) or None
    if weak_floor == "config":
        weak_floor = getattr(phys, "posture_floor", WEAK_FLOOR)
    if weak_max_speed == "config":
        weak_max_speed = getattr(phys, "posture_max_speed", WEAK_MAX_SPEED)
    c0 = time.process_time()
    mot = _as_motion(motion)
    name = traj_id or mot.name or "motion"
    vel_mode = boundary_velocity or phys.boundary_velocity
    if vel_mode not in ("zero", "finite-difference"):
        raise ValueError(f"boundary_velocity must be 'zero' or 'finite-difference', got {vel_mode!r}")
    horizon = float(phys.horizon_s if horizon_s is None else horizon_s)
    boundaries = boundary_frames_of(window_bounds_frames)
    flags: list[dict] = []
    input_report: list[dict] = []
    cleaned = None
    if retargeted is None:
        cleaned, input_report = motion_mod.prepare_motion(replace_name(mot, name))
        try:
            retargeted = RT.retarget(cleaned.joints, cleaned.conf, cleaned.fps, name=name,
                                     iters=int(getattr(phys, "ik_iters", 12)),
                                     iters_first=int(getattr(phys, "ik_iters_first", 60)))
        except ValueError as e:
            return {"records": [], "flags": [{"reason": f"retargeting failed: {e}"}],
                    "meta": {"traj_id": name, "boundary_frames": boundaries, "input_report": input_report}}
        input_report += retargeted.report
    fit = float(np.nanmean(retargeted.fit_error)) if np.isfinite(retargeted.fit_error).any() else float("nan")
    if not fit < 0.15:
        flags.append({"reason": f"retargeting error too large (mean {fit:.3f} m)"})
    base = params or replace(params_from_cfg(phys), root_assist=root_assist, weak_assist=weak_assist,
                             weak_floor=weak_floor, weak_max_speed=weak_max_speed)
    K = int(phys.perturbations)
    settings = [base] + [perturbed_params(base, k, phys.seed, name) for k in range(1, K + 1)]
    records: list[dict] = []
    runs_meta = []
    warnings = 0
    steps = 0
    wall = 0.0
    for k, p in enumerate(settings):
        run = SettingRun(retargeted, p, phys.workers, smooth_s)
        win, tinfo = run.track()
        cont, cflags, cinfo = run.continuations(boundaries, horizon, vel_mode)
        warnings += run.warnings
        steps += tinfo.get("steps", 0) + cinfo.get("steps", 0)
        wall += tinfo.get("wall_s", 0.0) + cinfo.get("wall_s", 0.0)
        if "failure" in tinfo:
            flags.append({"reason": f"tracking simulation diverged twice: {tinfo['failure']}", "run": k})
        for f in cflags:
            f["run"] = k
        flags += cflags
        for r in win + cont:
            if K:
                r["run"] = k
            records.append(r)
        runs_meta.append(dict(asdict(p), run=k))
    clearance = float(getattr(phys, "head_clearance_m", 0.0) or 0.0)
    if clearance > 0:
        if cleaned is None:
            cleaned, _ = motion_mod.prepare_motion(replace_name(mot, name))
        annotate_head_clearance(records, cleaned.joints, mot.fps, retargeted.floor_shift)
    if K:
        # a divergence in a perturbed run only removes that run's vote; flag only nominal failures
        flags = [f for f in flags if f.get("run", 0) == 0]
    for f in flags:
        f.pop("run", None)
    meta = {
        "traj_id": name, "source": mot.source, "fps": mot.fps, "n_frames": mot.n_frames,
        "humanoid": {"model": "de Leva 16-body", "stature": retargeted.stature, "mass": retargeted.mass,
                     "sex": retargeted.sex},
        "timestep": base.dt, "friction": base.friction, "solref_timeconst": base.solref_timeconst,
        "root_assist": base.root_assist, "weak_assist": base.weak_assist, "weak_floor": base.weak_floor,
        "weak_max_speed": base.weak_max_speed,
        "boundary_velocity": vel_mode, "horizon_s": horizon,
        **({"head_clearance_m": clearance} if clearance > 0 else {}),
        "boundary_frames": boundaries, "perturbations": K, "runs": runs_meta, "seed": int(phys.seed),
        "solver_warnings": warnings, "fit_error_mean_m": fit, "floor_shift_m": retargeted.floor_shift,
        "input_report": input_report, "sim_steps": steps, "sim_wall_s": wall,
        "cpu_s": time.process_time() - c0,
    }
    return {"records": records, "meta": meta, "flags": flags}


def replace_name(m: motion_mod.Motion, name: str) -> motion_mod.Motion:
    return motion_mod.Motion(m.joints, m.conf, m.fps, m.source, name)
