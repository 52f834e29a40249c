"""The real label path (BlazePose -> grounding -> motion -> contacts -> labels) scored on SimFall (issue 23).

SimFall's labels come from its ground-truth joints degraded by the estimator-noise model
(:func:`pharl_lib.motion.noisy_motion_from_gt`); a real video's come from BlazePose on its frames. This module
runs the second path on SimFall trajectories, where the truth is known:

1. :func:`render_trajectory` re-simulates a generator task (the generator's own seeding,
   :func:`pharl_lib.simfall.tasks.sample_task`) and renders it at real-video resolution (default
   :data:`DEFAULT_WIDTH` px, with the generator's camera noise), then writes it as an mp4 so BlazePose
   decodes it like any real video;
2. BlazePose runs on the video (:func:`pharl_lib.pose.worker.run_jobs`: here or in ``.venv-pose``);
3. :func:`label_track` grounds the track (:func:`pharl_lib.pose.grounding.ground_track`), simulates the
   labeller's contacts on the grounded motion (:func:`pharl_lib.physics.labeller.label_trajectory_contacts`)
   with the trajectory's own windows, and labels them; a track without a person gives ``no_pose`` windows
   (Supported) and a report line.

:func:`run_check` caches per trajectory under ``artifacts/pose_simfall/<key>/`` (``<traj_id>.npz`` the pose
track, ``<traj_id>.json`` contacts, grounding diagnostics, the truth and the pose errors), the key
(:func:`check_dir`) hashing the SimFall world, the render width, the pose settings, the physics section and
the window boundaries. :func:`scored_windows` puts the BlazePose path's labels beside the cached noise-model
labels of the same windows; :func:`path_summary` and :func:`grounding_table` give the tables of notebook 02
and ``pharl_lib/studies/pose_simfall.py``.
"""
from __future__ import annotations

import json
import tempfile
from pathlib import Path

import numpy as np
import pandas as pd

from .. import paths, seeding
from ..keys import stage_key
from ..outcomes import HEAD, LABEL_MODES
from . import grounding as G
from .blazepose import PoseError, load_pose
from .report import first_contact
from .stage import MIN_WINDOW_POSE_SHARE, SETTINGS, settings_key
from .validate import pose_errors

DEFAULT_WIDTH = 640
FALL_SHARE = 0.6          # share of falls in a picked subset (the rest are daily activities)
CHUNK = 4                 # trajectories rendered, then estimated by one pose-worker start
LITERATURE_HEAD_RATE = (0.35, 0.37)   # head impact among falls (docs/physics.md §4: Komisar 2022, Schonnop 2013)


# ------------------------------------------------------------------------------------------ picking

def pick_subset(index: pd.DataFrame, n: int, seed: int) -> list[str]:
    """``n`` SimFall trajectories of ``index``: :data:`FALL_SHARE` falls, the rest daily activities, each
    class dealt round-robin over the domains (falls first, the daily activities continuing the cycle) and
    drawn at random within a domain (``seeding.rng(seed, "pose-check", domain, fall)``)."""
    sim = index[index.dataset == "simfall"]
    dom = sim.meta.map(lambda m: json.loads(m).get("domain", "") if isinstance(m, str) else "")
    domains = sorted(set(dom))
    if n <= 0 or not domains:
        return []
    pools = {}
    for d in domains:
        for fall in (True, False):
            ids = sorted(sim.traj_id[(dom == d) & (sim.fall.astype(bool) == fall)])
            pools[d, fall] = list(seeding.rng(seed, "pose-check", d, int(fall)).permutation(ids)) if ids else []
    n_fall = int(round(FALL_SHARE * n))
    out, k = [], 0
    for fall, m in ((True, n_fall), (False, n - n_fall)):
        taken = 0
        while taken < m and any(pools[d, fall] for d in domains):
            d = domains[k % len(domains)]
            k += 1
            if pools[d, fall]:
                out.append(str(pools[d, fall].pop(0)))
                taken += 1
    return sorted(out)


# ------------------------------------------------------------------------------------------ rendering

def camera_truth(pos, target, fovy_deg: float, width: int, height: int) -> dict:
    """SimFall's camera in the terms grounding estimates: height (m), tilt below the horizon (deg),
    horizontal field of view (deg) and the world's up in BlazePose camera coordinates (x right, y down,
    z forward), shape (3,)."""
    from ..physics.render import look_at

    pos, target = np.asarray(pos, float), np.asarray(target, float)
    x, y = look_at(pos, target)                     # MuJoCo camera axes: x right, y image-up, looks along -z
    fwd = (target - pos) / np.linalg.norm(target - pos)
    z = np.array([0.0, 0.0, 1.0])
    up_cam = np.array([z @ x, -(z @ y), z @ fwd])
    hfov = float(np.degrees(2 * np.arctan(np.tan(np.radians(fovy_deg) / 2) * width / height)))
    return {"camera_height_m": float(pos[2]), "tilt_deg": float(np.degrees(np.arccos(np.clip(-up_cam[1], -1, 1)))),
            "hfov_deg": hfov, "up_cam": up_cam.tolist()}


def _task_of(cfg, traj_id: str) -> dict:
    from ..simfall import generate as gen

    for t in gen.plan_tasks(cfg):
        if t["traj_id"] == traj_id:
            return t
    raise KeyError(f"{traj_id}: not a task of this SimFall configuration")


def render_trajectory(task: dict, cfg, width: int = DEFAULT_WIDTH) -> dict:
    """Re-simulate one generator task exactly as the generator does (same seeds, retries) and render it at
    ``width`` px with the generator's camera noise.

    Returns ``frames`` uint8 (T, H, W, 3), ``joints`` (T, 17, 3) of the re-simulation, ``fps``, ``records``
    (its contacts), ``stature`` (m), ``kind`` and ``camera`` (:func:`camera_truth` at this size).
    """
    from ..simfall import generate as gen
    from ..simfall.camera_noise import add_camera_noise

    s = cfg.simfall
    scene, scen, res, attempt, report, _ = gen.simulate_task(task, s.seed, width, s.duration_s, s.sim_dt,
                                                             s.max_retries)
    if res is None:
        raise RuntimeError(f"{task['traj_id']}: every simulation attempt failed ({report[-1]['reason']})")
    frames, _, _ = gen.render_task(res, scene)
    frames = add_camera_noise(frames, seeding.rng(s.seed, task["domain"], task["index"], attempt, "noise"),
                              scene.camera_noise, night=scene.lighting == "night")
    cam = scene.meta["camera"]
    return {"frames": frames, "joints": np.asarray(res.joints, float), "fps": float(scene.fps),
            "records": list(res.contacts), "stature": float(getattr(scen, "stature", np.nan)),
            "kind": str(getattr(scen, "kind", "")),
            "camera": camera_truth(cam["pos"], cam["target"], float(cam["fovy"]), scene.width, scene.height)}


# ------------------------------------------------------------------------------------------ labelling

def _scalars(diag: dict) -> dict:
    return {k: v for k, v in diag.items() if not isinstance(v, np.ndarray)}


def label_track(track, win: pd.DataFrame, cfg, name: str, hfov_deg: float = G.DEFAULT_HFOV_DEG) -> dict:
    """Ground a :class:`~pharl_lib.pose.blazepose.PoseTrack`, simulate the labeller on it with the windows'
    boundaries and return ``{"contacts" (docs/design.md §7 file content), "diag" (grounding scalars),
    "joints" (T, 17, 3) grounded and gap-filled, or None, "report" [lines]}``.

    A track without a person gives no contacts (every window Supported and flagged ``no_pose`` by
    :func:`scored_windows`) and a report line; a failed simulation is in ``contacts["flags"]``.
    """
    from ..motion import prepare_motion
    from ..physics.labeller import label_trajectory_contacts

    bounds = [(int(a), int(b)) for a, b in zip(win.t0, win.t1)]
    if not track.detected.any():
        why = "no person found in any frame (no_pose)"
        meta = {"traj_id": name, "boundary_frames": sorted({b for _, b in bounds})}
        return {"contacts": {"records": [], "meta": meta, "flags": [{"reason": why}]},
                "diag": {"pose_share": 0.0, "flags": ["no_pose"]}, "joints": None,
                "report": [{"traj_id": name, "stage": "pose", "reason": why, "action": "flagged"}]}
    motion, diag = G.ground_track(track, hfov_deg, SETTINGS["smooth_frames"], name=name)
    report = [{"traj_id": name, "stage": "grounding", "reason": G.sanity_reason(f, diag), "action": "flagged"}
              for f in diag["flags"] if f in G.SANITY_FLAGS]
    contacts = label_trajectory_contacts(motion, bounds, cfg, traj_id=name)
    clean, _ = prepare_motion(motion)
    return {"contacts": contacts, "diag": _scalars(diag), "joints": clean.joints, "report": report}


# ------------------------------------------------------------------------------------------ the stage

def check_dir(cfg, width: int = DEFAULT_WIDTH) -> Path:
    """``artifacts/pose_simfall/<key>``: the rendered trajectories' pose tracks ``<traj_id>.npz`` and truths
    ``<traj_id>.truth.json``; the key hashes the SimFall world, the render width and the pose model."""
    return paths.stage_dir("pose_simfall", stage_key("pose_simfall", cfg.section_hash("simfall"), int(width),
                                                     SETTINGS["model"]))


def labels_dir(cfg, width: int = DEFAULT_WIDTH) -> Path:
    """``<check_dir>/labels/<key>``: per trajectory ``<traj_id>.json`` (contacts, grounding diagnostics, pose
    errors); the key hashes the grounding settings (:func:`pharl_lib.pose.stage.settings_key`), the physics
    and the windows sections, so a grounding change re-simulates without re-running BlazePose."""
    return check_dir(cfg, width) / "labels" / stage_key(settings_key(), cfg.section_hash("physics"),
                                                         cfg.section_hash("windows"))


def _gt(cfg, traj_id: str) -> tuple[np.ndarray, list]:
    from ..simfall.generate import simfall_root

    root = simfall_root(cfg)
    joints = np.load(root / "joints" / f"{traj_id}.npz")["joints"]
    return joints, paths.read_json(root / "contacts" / f"{traj_id}.json")["records"]


def _render_and_estimate(cfg, chunk, tracks: Path, width: int, tmp: Path) -> None:
    """Render ``chunk`` (trajectory ids), write their truths and run BlazePose on their videos (one worker
    start); a trajectory BlazePose fails on gets a truth file with ``failed`` and no track."""
    from ..video import write_video
    from .worker import run_jobs

    jobs, truths = [], {}
    for tid in chunk:
        r = render_trajectory(_task_of(cfg, tid), cfg, width)
        gt_joints, _ = _gt(cfg, tid)
        dev = float(np.abs(r["joints"] - gt_joints).max()) if r["joints"].shape == gt_joints.shape else float("inf")
        truths[tid] = {"traj_id": tid, **r["camera"], "stature_m": r["stature"], "kind": r["kind"],
                       "fps": r["fps"], "resim_max_dev_m": dev}
        video = tmp / f"{tid}.mp4"
        write_video(video, r["frames"], r["fps"])
        jobs.append({"id": tid, "video": video, "out": tracks / f"{tid}.npz"})
    for res in run_jobs(jobs, progress=False):
        t = truths[res["id"]]
        if res["status"] != "ok":
            t["failed"] = f"{res['status']}: {res['reason']}"
        paths.write_json(tracks / f"{res['id']}.truth.json", t)


def _labelled(tid: str, tracks: Path, win: pd.DataFrame, cfg) -> dict:
    """One trajectory's cached result from its pose track (or its failure)."""
    truth = paths.read_json(tracks / f"{tid}.truth.json")
    try:
        track = load_pose(tracks / f"{tid}.npz")
    except PoseError as exc:
        why = truth.get("failed") or str(exc)
        return {"traj_id": tid, "truth": truth, "failed": why,
                "report": [{"traj_id": tid, "stage": "pose", "reason": why, "action": "skipped"}]}
    gt_joints, _ = _gt(cfg, tid)
    lab = label_track(track, win, cfg, tid)
    errs = pose_errors(lab["joints"], gt_joints, track.fps) if lab["joints"] is not None \
        and lab["joints"].shape == gt_joints.shape else {}
    return {"traj_id": tid, "truth": truth,
            "pose": {"n_frames": track.n_frames, "n_pose": int(track.detected.sum()), "seconds": track.seconds,
                     "width": track.width, "height": track.height},
            "diag": lab["diag"], "errors": errs, "contacts": lab["contacts"], "report": lab["report"]}


def run_check(cfg, lab: pd.DataFrame, traj_ids, width: int = DEFAULT_WIDTH, progress: bool = True) -> Path:
    """Render, estimate, ground, simulate and cache every trajectory of ``traj_ids`` (its windows from
    ``lab``, the pipeline's ``windows.csv``); finished work is skipped. Returns :func:`labels_dir`.

    Raises :class:`~pharl_lib.pose.blazepose.PoseUnavailable` (naming ``make pose-env``) when BlazePose
    can neither run here nor in its environment; a video BlazePose fails on is reported in its JSON.
    """
    from tqdm.auto import tqdm

    tracks, out = check_dir(cfg, width), labels_dir(cfg, width)
    out.mkdir(parents=True, exist_ok=True)
    todo = [t for t in traj_ids if not (out / f"{t}.json").exists()]
    render = [t for t in todo if not (tracks / f"{t}.truth.json").exists()]
    bar = tqdm(total=len(todo), desc="pose on SimFall", unit="traj", disable=not progress or not todo)
    with tempfile.TemporaryDirectory(prefix="pharl-pose-simfall-") as tmp:
        for c in range(0, max(len(todo), 1), CHUNK):
            chunk = todo[c:c + CHUNK]
            _render_and_estimate(cfg, [t for t in chunk if t in render], tracks, width, Path(tmp))
            for tid in chunk:
                paths.write_json(out / f"{tid}.json", _labelled(tid, tracks, lab[lab.traj_id == tid], cfg))
                bar.update()
    bar.close()
    return out


def load_results(folder: Path, traj_ids) -> dict:
    """``{traj_id: cached result}`` of the trajectories whose result exists."""
    folder = Path(folder)
    return {t: paths.read_json(folder / f"{t}.json") for t in traj_ids if (folder / f"{t}.json").exists()}


def report_lines(results: dict) -> pd.DataFrame:
    """Every report line of the cached results: BlazePose failures (``skipped``), no person in any frame
    and implausible groundings (``flagged``, :func:`pharl_lib.pose.grounding.sanity_reason`)."""
    from .stage import REPORT_COLUMNS

    rows = []
    for tid, res in results.items():
        for r in res.get("report", []):
            if r["stage"] == "grounding":      # the reason from the diagnostics, with the measured values
                flag = r["reason"].split(":")[0]
                r = dict(r, reason=G.sanity_reason(flag, res["diag"])) if flag in G.SANITY_FLAGS else r
            rows.append(r)
    return pd.DataFrame(rows, columns=REPORT_COLUMNS)


# ------------------------------------------------------------------------------------------ scoring

def scored_windows(lab: pd.DataFrame, results: dict, tracks: Path, cfg) -> pd.DataFrame:
    """The windows of the checked trajectories with ``union`` (the pipeline's noise-model labels),
    ``pose_union`` (the BlazePose path's), ``gt_union``, ``pose_share`` and ``pose_flag`` (``no_pose`` where
    fewer than :data:`MIN_WINDOW_POSE_SHARE` of the window's frames have a pose). A trajectory BlazePose
    failed on keeps its windows, Supported and flagged."""
    from ..physics.labels import window_labels
    from .stage import window_pose_share

    win = lab[lab.traj_id.isin(list(results))].copy()
    contacts = {t: r["contacts"] for t, r in results.items() if "contacts" in r}
    fall = dict(zip(win.traj_id, win.fall.astype(bool)))
    pl = window_labels(win.drop(columns=[c for c in (*LABEL_MODES, "label_flag") if c in win]), contacts, fall, threshold=cfg.physics.impulse_threshold,
                      head_clearance=cfg.physics.head_clearance_m or None)
    win["pose_union"] = pl["union"].to_numpy()
    win["pose_share"] = window_pose_share(win, tracks)
    low = ~(np.nan_to_num(win.pose_share.to_numpy(), nan=-1.0) >= MIN_WINDOW_POSE_SHARE)
    win["pose_flag"] = np.where(low, "no_pose", "")
    return win


def _head_pr(y_true, y_pred) -> tuple[float, float]:
    tp = float(((y_true == HEAD) & (y_pred == HEAD)).sum())
    return (tp / max(1, int((y_pred == HEAD).sum())), tp / max(1, int((y_true == HEAD).sum())))


def first_contact_errors(results: dict, noise_contacts: dict, cfg, falls) -> pd.DataFrame:
    """Per fall: the first trunk/head window contact (s) of the ground truth, the noise-model path and the
    BlazePose path (:func:`pharl_lib.pose.report.first_contact`), and the two errors."""
    rows = []
    for tid in sorted(falls):
        if tid not in results or "contacts" not in results[tid]:
            continue
        t_gt, g_gt = first_contact(_gt(cfg, tid)[1])
        t_n, _ = first_contact((noise_contacts.get(tid) or {}).get("records"))
        t_p, _ = first_contact(results[tid]["contacts"]["records"])
        rows.append({"traj_id": tid, "gt_s": t_gt, "gt_group": g_gt, "noise_s": t_n, "pose_s": t_p,
                     "noise_err_s": t_n - t_gt, "pose_err_s": t_p - t_gt})
    return pd.DataFrame(rows, columns=["traj_id", "gt_s", "gt_group", "noise_s", "pose_s", "noise_err_s",
                                       "pose_err_s"])


def path_summary(win: pd.DataFrame, timing: pd.DataFrame) -> pd.DataFrame:
    """One row per label path (noise model, BlazePose) on the same windows: window count, union macro-F1,
    accuracy and kappa against ``gt_union``, Head precision and recall, the share of falls with a Head
    window (and the ground truth's), the first trunk/head contact's median absolute timing error and the
    falls it is measured on (both the path and the truth have one). ``timing``: :func:`first_contact_errors`."""
    from ..physics.fidelity import agreement

    falls = win[win.fall.astype(bool)].groupby("traj_id")
    gt_rate = float((falls.gt_union.max() == HEAD).mean()) if len(falls) else float("nan")
    rows = []
    for path, col, err in (("noise model", "union", "noise_err_s"), ("BlazePose", "pose_union", "pose_err_s")):
        a = agreement(win.gt_union, win[col])
        p, r = _head_pr(win.gt_union.to_numpy(), win[col].to_numpy())
        e = timing[err].abs().dropna() if len(timing) else pd.Series(dtype=float)
        rows.append({"path": path, "windows": a["n"], "macro_f1": a["macro_f1"], "accuracy": a["accuracy"],
                     "kappa": a["kappa"], "head_precision": p, "head_recall": r,
                     "falls": int(len(falls)), "head_rate_falls": float((falls[col].max() == HEAD).mean())
                     if len(falls) else float("nan"), "head_rate_falls_gt": gt_rate,
                     "first_contact_abs_err_s": float(e.median()) if len(e) else float("nan"),
                     "first_contact_n": int(len(e))})
    return pd.DataFrame(rows)


def confusions(win: pd.DataFrame) -> dict:
    """``{"noise model": 3x3, "BlazePose": 3x3}`` confusion matrices against ``gt_union`` (rows = truth)."""
    from ..physics.fidelity import agreement

    return {"noise model": agreement(win.gt_union, win.union)["confusion"],
            "BlazePose": agreement(win.gt_union, win.pose_union)["confusion"]}


def grounding_rows(results: dict) -> pd.DataFrame:
    """Per trajectory the grounded camera and body against the truth: camera height (m), tilt (deg), the
    angle between the estimated and the true up (deg, the floor plane's error), root-height error (m),
    pelvis-relative MPJPE (m), pose share, the grounding flags (``grounding_flags``) and the standing height (m)."""
    rows = []
    for tid, r in sorted(results.items()):
        if "diag" not in r:
            continue
        d, t, e = r["diag"], r["truth"], r.get("errors", {})
        up = np.asarray(d.get("up_cam", [np.nan] * 3), float)
        ang = float(np.degrees(np.arccos(np.clip(up @ np.asarray(t["up_cam"]), -1, 1)))) if np.isfinite(up).all() \
            else float("nan")
        share = r["pose"]["n_pose"] / max(1, r["pose"]["n_frames"])
        rows.append({"traj_id": tid, "kind": t.get("kind", ""), "pose_share": share,
                     "camera_height_m": d.get("camera_height_m", np.nan), "camera_height_gt_m": t["camera_height_m"],
                     "tilt_deg": d.get("camera_tilt_deg", np.nan), "tilt_gt_deg": t["tilt_deg"], "up_err_deg": ang,
                     "standing_height_m": d.get("standing_height_m", np.nan),
                     "stature_gt_m": t.get("stature_m", np.nan),
                     "root_height_err_m": e.get("root_height_err_m", np.nan),
                     "mpjpe_root_m": e.get("mpjpe_root_m", np.nan), "up_source": d.get("up_source", ""),
                     "grounding_flags": ";".join(d.get("flags", []))})
    df = pd.DataFrame(rows)
    if len(df):
        df["camera_height_err_m"] = df.camera_height_m - df.camera_height_gt_m
    return df


def grounding_summary(g: pd.DataFrame) -> pd.DataFrame:
    """Medians of the grounding errors over trajectories (absolute values for signed errors)."""
    if not len(g):
        return pd.DataFrame()
    return pd.DataFrame([{"trajectories": len(g), "pose_share": g.pose_share.median(),
                          "camera_height_abs_err_m": g.camera_height_err_m.abs().median(),
                          "camera_height_bias_m": g.camera_height_err_m.median(),
                          "up_err_deg": g.up_err_deg.median(), "root_height_err_m": g.root_height_err_m.median(),
                          "mpjpe_root_m": g.mpjpe_root_m.median(),
                          "flagged": int(g["grounding_flags"].str.contains("implausible").sum())}])


def fov_study(cfg, traj_ids, width: int = DEFAULT_WIDTH) -> pd.DataFrame:
    """Grounding errors of every cached track under each field-of-view choice: the default
    (:data:`~pharl_lib.pose.grounding.DEFAULT_HFOV_DEG`), the scene's true one, and the field of view from the
    standing height (:func:`~pharl_lib.pose.grounding.hfov_for_stature`) only where the default is flagged
    and always. Rows ``traj_id, fov, hfov_deg, camera_height_err_m, up_err_deg, root_height_err_m,
    standing_height_m, stature_gt_m, grounding_flags`` (the default grounding's flags)."""
    from ..motion import prepare_motion

    tracks, rows = check_dir(cfg, width), []
    for tid in traj_ids:
        if not (tracks / f"{tid}.npz").exists():
            continue
        truth = paths.read_json(tracks / f"{tid}.truth.json")
        track = load_pose(tracks / f"{tid}.npz")
        if not track.detected.any():
            continue
        gt_joints, _ = _gt(cfg, tid)
        for fov, h, mode in (("default", G.DEFAULT_HFOV_DEG, "off"), ("true", truth["hfov_deg"], "off"),
                             ("stature if flagged", G.DEFAULT_HFOV_DEG, "flagged"),
                             ("stature always", G.DEFAULT_HFOV_DEG, "always")):
            m, d = G.ground_track(track, h, SETTINGS["smooth_frames"], name=tid, fov_from_stature=mode)
            clean, _ = prepare_motion(m)
            e = pose_errors(clean.joints, gt_joints, track.fps)
            up = np.asarray(d["up_cam"], float)
            rows.append({"traj_id": tid, "fov": fov, "hfov_deg": d["hfov_deg"],
                         "camera_height_err_m": d["camera_height_m"] - truth["camera_height_m"],
                         "up_err_deg": float(np.degrees(np.arccos(np.clip(up @ np.asarray(truth["up_cam"]), -1, 1)))),
                         "root_height_err_m": e["root_height_err_m"], "standing_height_m": d["standing_height_m"],
                         "stature_gt_m": truth["stature_m"],
                         "grounding_flags": ";".join(d.get("flags_given", d["flags"]))})
    return pd.DataFrame(rows)


def fov_summary(study: pd.DataFrame) -> pd.DataFrame:
    """Per field-of-view choice, medians over trajectories of |camera-height error|, root-height error and
    the up error, and the number of trajectories the default flags."""
    if not len(study):
        return pd.DataFrame()
    g = study.assign(cam_abs=study.camera_height_err_m.abs()).groupby("fov", sort=False)
    return pd.DataFrame({"trajectories": g.size(), "hfov_deg": g.hfov_deg.median(),
                         "camera_height_abs_err_m": g.cam_abs.median(),
                         "camera_height_bias_m": g.camera_height_err_m.median(),
                         "root_height_err_m": g.root_height_err_m.median(), "up_err_deg": g.up_err_deg.median(),
                         "flagged_by_default": g["grounding_flags"].apply(
                             lambda f: int(f.str.contains("implausible").sum()))}
                        ).reset_index()


def head_rate_line(summary: pd.DataFrame) -> str:
    """One sentence: each path's Head rate among falls against the truth and the literature."""
    lo, hi = LITERATURE_HEAD_RATE
    parts = [f"{r.path} {r.head_rate_falls:.0%}" for r in summary.itertuples()]
    return (f"Head among falls: {', '.join(parts)}; ground truth {summary.head_rate_falls_gt.iloc[0]:.0%}; "
            f"literature {lo:.0%}-{hi:.0%} (docs/physics.md §4)")


__all__ = ["DEFAULT_WIDTH", "pick_subset", "camera_truth", "render_trajectory", "label_track", "check_dir",
           "run_check", "load_results", "report_lines", "scored_windows", "first_contact_errors", "path_summary",
           "confusions", "grounding_rows", "grounding_summary", "head_rate_line", "labels_dir", "fov_study",
           "fov_summary"]
