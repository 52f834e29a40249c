"""Validate the pose stage against SimFall ground truth (issue 12, deliverable 3).

A subset of the `cpu` profile's SimFall tasks (the generator's own seeding, ``generate.sample_task``)
is simulated and rendered again at ``--width`` px (default 640; the benchmark's 128 px is far below
BlazePose's input size), with the generator's camera noise. BlazePose runs on every frame; the track is
grounded twice, with the default field of view (:data:`pharl_lib.pose.grounding.DEFAULT_HFOV_DEG`) and
with the scene's true one. Prints per trajectory and overall: detection rate, frames/s of BlazePose,
MPJPE (pelvis-aligned and yaw-aligned world), root-height error, and the peak downward pelvis / head
speed against ground truth (:mod:`pharl_lib.pose.validate`). Writes ``figures/pose_simfall.csv`` and,
with ``--figure``, ``figures/pose_simfall_example.{pdf,png}`` (pelvis and head height of one fall).

    nice -n 19 .venv/bin/python -m pharl_lib.studies.pose_simfall --per-domain 2 --width 640
    nice -n 19 .venv/bin/python -m pharl_lib.studies.pose_simfall --label-path 40    # notebook 02's label-path tables
"""
from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np
import pandas as pd

from .. import paths
from ..config import load_config
from ..simfall import generate as gen
from ..motion import J, prepare_motion
from ..pose.blazepose import load_pose
from ..pose.worker import run_jobs
from ..pose.grounding import DEFAULT_HFOV_DEG, ground_track
from ..pose import simfall_check as SC
from ..pose.validate import pose_errors


def rerender(task, cfg, width):
    """(frames, joints, fps, true horizontal field of view, scenario kind, contacts) of one re-rendered task
    (:func:`pharl_lib.pose.simfall_check.render_trajectory`, shared with notebook 02)."""
    r = SC.render_trajectory(task, cfg, width)
    return r["frames"], r["joints"], r["fps"], r["camera"]["hfov_deg"], r["kind"], r["records"]


def first_impact(records) -> tuple[float, float, str]:
    """(t_start, approach_speed, group) of the first trunk or head contact among window records."""
    hits = [r for r in records if r.get("source", "window") == "window" and r.get("group") in ("trunk", "head")]
    if not hits:
        return float("nan"), float("nan"), ""
    r = min(hits, key=lambda r: r["t_start"])
    return float(r["t_start"]), float(r.get("approach_speed", np.nan)), r["group"]


def simulated_contacts(motion, n_frames, fps, cfg):
    """The labeller's contacts of a motion, with the run's window boundaries."""
    from ..data.windows import make_windows
    from ..physics.labeller import label_trajectory_contacts

    row = {"traj_id": motion.name, "dataset": "simfall", "fps": fps, "n_frames": n_frames, "fall": True,
           "fall_start": None, "fall_end": None, "split": "", "meta": "{}"}
    win = make_windows(pd.DataFrame([row]), cfg.windows)
    bounds = [(int(a), int(b)) for a, b in zip(win.t0, win.t1)]
    return label_trajectory_contacts(motion, bounds, cfg, traj_id=motion.name)["records"]


def summarize(df: pd.DataFrame) -> None:
    """Print the per-trajectory table and the means over trajectories."""
    cols = [c for c in ["detection_rate", "mpjpe_root_m", "mpjpe_root_upright_m", "mpjpe_root_down_m",
                        "mpjpe_world_m", "root_height_err_m",
                        "impact_speed_pelvis_err", "impact_speed_head_err", "approach_speed_err",
                        "first_contact_err_s"] if c in df]
    print("\nper trajectory (default field of view):")
    show = ["traj_id", "kind", "detection_rate", "mpjpe_root_upright_m", "mpjpe_root_down_m", "mpjpe_world_m",
            "root_height_err_m",
            "impact_speed_pelvis_est", "impact_speed_pelvis_gt", "impact_speed_head_est", "impact_speed_head_gt",
            "first_group_est", "first_group_gt", "approach_speed_est", "approach_speed_gt", "first_contact_err_s"]
    print(df[df.fov == "default_fov"][[c for c in show if c in df]].round(3).to_string(index=False))
    print("\nmeans over trajectories (impact-speed errors: mean |err|):")
    agg = df.groupby("fov")[cols].agg(lambda x: np.nanmean(np.abs(x)) if "err" in x.name else np.nanmean(x))
    print(agg.round(3).to_string())
    print(f"\nBlazePose frames/s over all frames: {df[df.fov == 'default_fov'].frames.sum() / (df[df.fov == 'default_fov'].frames / df[df.fov == 'default_fov'].pose_fps).sum():.1f}")


def plot_example(tid, pred, gt, fps, width) -> None:
    """Pelvis and head height of one fall, ground truth against the grounded BlazePose estimate."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = np.arange(len(gt)) / fps
    fig, ax = plt.subplots(figsize=(6, 2.8))
    for j, c in (("pelvis", "C0"), ("head", "C3")):
        ax.plot(t, gt[:, J[j], 2], c=c, lw=1.5, label=f"{j} ground truth")
        ax.plot(t, pred[:, J[j], 2], c=c, ls="--", lw=1.2, label=f"{j} BlazePose, grounded")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("height above floor (m)")
    ax.set_title(f"{tid} rendered at {width} px, default field of view", fontsize=9)
    ax.legend(fontsize=7)
    fig.tight_layout()
    for ext in ("pdf", "png"):
        fig.savefig(paths.figures_dir() / f"pose_simfall_example.{ext}", dpi=130)


def resummarize(folder: Path, width: int) -> pd.DataFrame:
    """Recompute the pose errors of a previous (possibly interrupted) run from its folder: the grounded joints
    and ground truth ``<traj>_<fov>.npz`` and the pose files ``<traj>.npz``. The contact columns need the
    simulation and are left out. Rewrites ``figures/pose_simfall.csv`` and prints the summary."""
    rows = []
    for f in sorted(folder.glob("*_*_fov.npz")):
        tid, fov = f.stem.rsplit("_", 2)[0], "_".join(f.stem.rsplit("_", 2)[1:])
        z = np.load(f)
        tr = load_pose(folder / f"{tid}.npz")
        rows.append({"traj_id": tid, "domain": tid.split("-")[1], "fov": fov, "kind": "",
                     "height_px": tr.height, "detection_rate": tr.pose_share, "pose_fps": tr.n_frames / tr.seconds,
                     **pose_errors(z["pred"], z["gt"], float(z["fps"]))})
    df = pd.DataFrame(rows)
    paths.write_csv(paths.figures_dir() / "pose_simfall.csv", df.round(4))
    summarize(df)
    ok = df[(df.fov == "default_fov") & (df.detection_rate > 0.9)]
    if len(ok):
        tid = ok.traj_id.iloc[0]
        z = np.load(folder / f"{tid}_default_fov.npz")
        plot_example(tid, z["pred"], z["gt"], float(z["fps"]), width)
    return df


def label_path(cfg, n: int, width: int) -> None:
    """Notebook 02's BlazePose-path tables for ``n`` trajectories, plus the field-of-view study."""
    from .. import pipeline

    index = pipeline.benchmark(cfg, progress=False)
    lab = pipeline.labels(cfg, index, progress=False)
    ids = SC.pick_subset(index, n, cfg.physics.seed)
    res = SC.load_results(SC.run_check(cfg, lab, ids, width), ids)
    win = SC.scored_windows(lab, res, SC.check_dir(cfg, width), cfg)
    timing = SC.first_contact_errors(res, pipeline.read_contacts(pipeline.contacts_dir(cfg, index), ids), cfg,
                                     win.traj_id[win.fall.astype(bool)].unique())
    summ = SC.path_summary(win, timing)
    print(summ.round(3).to_string(index=False))
    print(SC.head_rate_line(summ))
    for path, cm in SC.confusions(win).items():
        print(f"\n{path}: confusion against gt_union (rows truth, columns label; Supported, Trunk, Head)\n{cm}")
    print("\ngrounding:\n" + SC.grounding_summary(SC.grounding_rows(res)).round(3).to_string(index=False))
    print("\nfield of view:\n" + SC.fov_summary(SC.fov_study(cfg, ids, width)).round(3).to_string(index=False))
    rep = SC.report_lines(res)
    if len(rep):
        print("\nreport:\n" + rep.to_string(index=False))


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--profile", default="cpu")
    ap.add_argument("--per-domain", type=int, default=2, help="falls per domain")
    ap.add_argument("--adl", type=int, default=0, help="daily activities per domain")
    ap.add_argument("--width", type=int, default=640)
    ap.add_argument("--figure", action="store_true")
    ap.add_argument("--summarize", default=None, help="recompute the errors from a previous run's folder of joints")
    ap.add_argument("--label-path", type=int, default=0, metavar="N",
                    help="score the BlazePose label path on N training-world trajectories against the noise model "
                         "(notebook 02's section; cached under artifacts/pose_simfall/)")
    args = ap.parse_args()
    if args.summarize:
        resummarize(Path(args.summarize), args.width)
        return
    if args.label_path:
        label_path(load_config(args.profile), args.label_path, args.width)
        return
    cfg = load_config(args.profile)
    tasks = gen.plan_tasks(cfg)
    pick = []
    for dom in sorted({t["domain"] for t in tasks}):
        falls = [t for t in tasks if t["domain"] == dom and t["fall"]][: args.per_domain]
        adls = [t for t in tasks if t["domain"] == dom and not t["fall"]][: args.adl]
        pick += falls + adls
    rows, example = [], None
    tmp = Path(tempfile.mkdtemp(prefix="pose-simfall-"))
    for task in pick:
        t0 = time.perf_counter()
        frames, gt, fps, hfov_true, kind, res_contacts = rerender(task, cfg, args.width)
        t_render = time.perf_counter() - t0
        np.save(tmp / "frames.npy", frames)
        res = run_jobs([{"id": task["traj_id"], "frames": tmp / "frames.npy", "fps": fps,
                         "out": tmp / f"{task['traj_id']}.npz"}], progress=False)[0]
        if res["status"] != "ok":
            print(f"{task['traj_id']}: pose failed: {res['reason']}")
            continue
        tr = load_pose(tmp / f"{task['traj_id']}.npz")
        for label, hfov in (("default_fov", DEFAULT_HFOV_DEG), ("true_fov", hfov_true)):
            m, d = ground_track(tr, hfov, name=task["traj_id"])
            clean, _ = prepare_motion(m)
            np.savez_compressed(tmp / f"{task['traj_id']}_{label}.npz", pred=clean.joints, gt=gt, fps=fps)
            e = pose_errors(clean.joints, gt, fps)
            if task["fall"]:
                t_est, v_est, g_est = first_impact(simulated_contacts(m, len(gt), fps, cfg))
                t_gt, v_gt, g_gt = first_impact(res_contacts)
                e.update({"first_contact_est_s": t_est, "first_contact_gt_s": t_gt, "first_group_est": g_est,
                          "first_group_gt": g_gt, "approach_speed_est": v_est, "approach_speed_gt": v_gt,
                          "approach_speed_err": v_est - v_gt, "first_contact_err_s": t_est - t_gt})
            rows.append({"traj_id": task["traj_id"], "domain": task["domain"], "fall": task["fall"],
                         "kind": kind, "fov": label, "hfov_deg": round(hfov, 1),
                         "height_px": frames.shape[1], "detection_rate": tr.pose_share,
                         "pose_fps": tr.n_frames / tr.seconds, "render_s": t_render,
                         "up_source": d["up_source"], **e})
            if args.figure and example is None and task["fall"] and label == "default_fov" and tr.pose_share > 0.8:
                example = (task["traj_id"], clean.joints, gt, fps)
        r = rows[-2]
        print(f"{task['traj_id']}: {frames.shape[2]}x{frames.shape[1]}, pose in {tr.pose_share:.0%} of "
              f"{tr.n_frames} frames at {r['pose_fps']:.1f} frames/s; MPJPE root {r['mpjpe_root_m']:.3f} m, "
              f"world {r['mpjpe_world_m']:.3f} m; root height err {r['root_height_err_m']:.3f} m", flush=True)
    df = pd.DataFrame(rows)
    paths.write_csv(paths.figures_dir() / "pose_simfall.csv", df.round(4))
    print(f"grounded joints and ground truth per trajectory: {tmp}")
    summarize(df)
    if example is not None:
        plot_example(*example, args.width)


if __name__ == "__main__":
    main()
