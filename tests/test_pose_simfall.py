"""The BlazePose label path on SimFall (pharl_lib/pose/simfall_check.py), grounding sanity flags, and what a
missing or broken pose environment and a video without a person give."""
import json
import subprocess
import sys

import numpy as np
import pandas as pd
import pytest

from pharl_lib import paths
from pharl_lib.config import load_config
from pharl_lib.pose import blazepose as BP
from pharl_lib.pose import grounding as G
from pharl_lib.pose import simfall_check as SC
from test_pose import synthetic_track


def test_sanity_flags_bounds():
    assert G.sanity_flags(1.6, 1.7) == []
    assert G.sanity_flags(0.27, 1.7) == ["camera_height_implausible"]
    assert G.sanity_flags(4.5, 1.7) == ["camera_height_implausible"]
    assert G.sanity_flags(2.0, 1.0) == ["standing_height_implausible"]
    assert G.sanity_flags(2.0, 2.4) == ["standing_height_implausible"]
    assert G.sanity_flags(float("nan"), float("nan")) == []       # unknown is not implausible


def test_grounding_flags_a_low_camera_and_a_short_person():
    tr, _, _ = synthetic_track(cam_h=1.6)
    _, d = G.ground_track(tr, smooth_frames=1)
    assert 1.5 < d["standing_height_m"] < 1.9 and not set(d["flags"]) & set(G.SANITY_FLAGS)
    low, _, _ = synthetic_track(cam_h=0.3, pitch_deg=0.0)
    _, d = G.ground_track(low, smooth_frames=1)
    assert abs(d["camera_height_m"] - 0.3) < 0.08 and "camera_height_implausible" in d["flags"]
    small, _, _ = synthetic_track(cam_h=1.6)
    small.world *= 0.6                                              # a 1 m "person": BlazePose's scale off
    _, d = G.ground_track(small, smooth_frames=1)
    assert d["standing_height_m"] < G.STANDING_HEIGHT_RANGE_M[0] and "standing_height_implausible" in d["flags"]


def test_pose_report_lists_implausible_grounding(tmp_path, monkeypatch):
    """The pose stage's report.csv names a video whose grounded camera is implausible."""
    from pharl_lib.pose import stage as ST

    low, _, _ = synthetic_track(cam_h=0.3, pitch_deg=0.0)
    out = tmp_path / "pose"
    BP.save_pose(out / "low.npz", low)
    monkeypatch.setattr("pharl_lib.pose.worker.run_jobs", lambda jobs, progress=True: [])
    ST.run_videos([("low", tmp_path / "low.mp4", low.n_frames, "x")], out, progress=False)
    rep = pd.read_csv(out / "report.csv")
    assert rep.traj_id.tolist() == ["low"] and "camera_height_implausible" in rep.reason.iloc[0]
    assert rep.action.iloc[0] == "flagged"


def _index(n_per_cell=5):
    rows = []
    for dom in ("caucafall", "gmdcsa24", "le2i", "urfd"):
        for fall in (True, False):
            for k in range(n_per_cell):
                rows.append({"traj_id": f"simfall-{dom}-{int(not fall)}{k:03d}", "dataset": "simfall", "fall": fall,
                             "meta": json.dumps({"domain": dom})})
    return pd.DataFrame(rows)


def test_pick_subset_covers_domains_and_classes():
    idx = _index()
    ids = SC.pick_subset(idx, 10, seed=0)
    assert len(ids) == len(set(ids)) == 10 and ids == SC.pick_subset(idx, 10, seed=0)
    pick = idx.set_index("traj_id").loc[ids]
    assert pick.fall.sum() == round(SC.FALL_SHARE * 10)
    doms = pick.meta.map(lambda m: json.loads(m)["domain"])
    assert set(doms) == {"caucafall", "gmdcsa24", "le2i", "urfd"}
    assert set(doms[~pick.fall]) and set(doms[pick.fall])
    assert SC.pick_subset(idx, 10, seed=1) != ids
    assert len(SC.pick_subset(idx, 100, seed=0)) == len(idx)       # never more than there is


def test_camera_truth_tilt_and_up():
    a = np.radians(30)
    t = SC.camera_truth([0, 0, 2.0], [0, 2.0 * np.cos(a) / np.sin(a), 0.0], 60.0, 640, 480)
    assert abs(t["camera_height_m"] - 2.0) < 1e-9 and abs(t["tilt_deg"] - 30.0) < 1e-6
    assert np.allclose(t["up_cam"], [0, -np.cos(a), -np.sin(a)], atol=1e-9)
    assert t["hfov_deg"] > 60.0                                     # 4:3: wider horizontally


def _windows(tid, n_frames=60, fps=30.0):
    t0 = np.arange(0, n_frames - 29, 15)
    return pd.DataFrame({"window_id": [f"{tid}-w{i}" for i in range(len(t0))], "traj_id": tid, "t0": t0,
                         "t1": t0 + 30, "start_s": t0 / fps, "end_s": (t0 + 30) / fps, "split": "test",
                         "fall": True, "dataset": "simfall", "union": 2, "gt_union": 1})


def test_a_video_without_a_person_gives_no_pose_windows(tmp_path):
    cfg = load_config("smoke")
    win = _windows("nobody")
    empty = BP.empty_track(np.arange(60) / 30.0, 640, 480)
    res = SC.label_track(empty, win, cfg, "nobody")
    assert res["contacts"]["records"] == [] and res["joints"] is None
    assert res["report"][0]["reason"].endswith("(no_pose)") and res["report"][0]["action"] == "flagged"
    BP.save_pose(tmp_path / "nobody.npz", empty)
    scored = SC.scored_windows(win, {"nobody": res}, tmp_path, cfg)
    assert (scored.pose_union == 0).all() and (scored.pose_flag == "no_pose").all()
    assert (scored.union == 2).all()                                # the noise-model labels are kept beside
    assert SC.report_lines({"nobody": res}).reason.str.contains("no person").all()


def test_label_track_simulates_a_grounded_fall():
    cfg = load_config("smoke", {"physics": {"workers": 1}})
    tr, _, _ = synthetic_track(T=90, fall_at=45)
    res = SC.label_track(tr, _windows("fall", 90), cfg, "fall")
    assert res["joints"].shape == (90, 17, 3) and res["report"] == []
    assert res["diag"]["up_source"] in ("foot_plane", "body_axis") and "root_cam" not in res["diag"]
    win = _windows("fall", 90)
    assert res["contacts"]["meta"]["boundary_frames"] == sorted(win.t1.tolist())
    recs = res["contacts"]["records"]
    assert {r["source"] for r in recs} == {"window", "continuation"}   # tracked and continued on the floor
    assert all(0 <= r["t_start"] < r["t_end"] for r in recs)


def test_summary_scores_both_paths_against_ground_truth():
    win = pd.concat([_windows("a"), _windows("b")], ignore_index=True)
    win["gt_union"] = [2, 2, 0, 1, 1, 0]
    win["union"] = [2, 2, 2, 1, 2, 2]                               # over-calls Head
    win["pose_union"] = [2, 1, 0, 1, 1, 0]
    timing = pd.DataFrame({"noise_err_s": [0.1, -0.3], "pose_err_s": [0.5, np.nan]})
    s = SC.path_summary(win, timing).set_index("path")
    assert s.loc["noise model", "head_precision"] == pytest.approx(2 / 5)
    assert s.loc["BlazePose", "head_precision"] == 1.0 and s.loc["BlazePose", "head_recall"] == 0.5
    assert s.loc["noise model", "head_rate_falls"] == 1.0 and s.loc["BlazePose", "head_rate_falls"] == 0.5
    assert s.head_rate_falls_gt.tolist() == [0.5, 0.5]
    assert s.loc["noise model", "first_contact_abs_err_s"] == pytest.approx(0.2)
    assert s.loc["BlazePose", "first_contact_n"] == 1
    cm = SC.confusions(win)
    assert cm["BlazePose"][2, 1] == 1 and cm["noise model"][1, 2] == 1 and cm["noise model"].sum() == 6


def test_check_folders_are_keyed(tmp_path, monkeypatch):
    monkeypatch.setenv("PHARL_ARTIFACTS", str(tmp_path))
    a = load_config("smoke")
    b = load_config("smoke", {"simfall": {"seed": 5}})
    c = load_config("smoke", {"physics": {"friction": 0.5}})
    assert SC.check_dir(a) != SC.check_dir(b) and SC.check_dir(a) != SC.check_dir(a, width=320)
    assert SC.check_dir(a) == SC.check_dir(c) and SC.labels_dir(a) != SC.labels_dir(c)   # no re-estimation
    assert SC.labels_dir(a).parent.parent == SC.check_dir(a)


def test_pose_worker_imports_without_pandas():
    """The pose environment has numpy, OpenCV and MediaPipe only: the worker's imports must not need pandas."""
    code = ("import sys\nclass Block:\n    def find_spec(self, name, *a):\n"
            "        if name.split('.')[0] in ('pandas', 'torch', 'mujoco', 'sklearn'):\n"
            "            raise ImportError('blocked: ' + name)\n"
            "sys.meta_path.insert(0, Block())\nimport pharl_lib.pose.worker\nprint('ok')\n")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=paths.REPO)
    assert res.returncode == 0 and res.stdout.strip() == "ok", res.stderr[-800:]


def test_a_missing_pose_environment_names_the_command(tmp_path, monkeypatch):
    from pharl_lib.pose import worker

    monkeypatch.setenv("PHARL_POSE_PYTHON", str(tmp_path / "no-such-python"))
    monkeypatch.setattr(worker, "available", lambda: False)
    with pytest.raises(BP.PoseUnavailable, match="make pose-env"):
        worker.run_jobs([{"id": "a", "video": tmp_path / "a.mp4", "out": tmp_path / "a.npz"}], progress=False)
    broken = tmp_path / "python"
    broken.write_text("#!/bin/sh\necho 'ModuleNotFoundError: No module named mediapipe' >&2\nexit 1\n")
    broken.chmod(0o755)
    monkeypatch.setenv("PHARL_POSE_PYTHON", str(broken))
    with pytest.raises(BP.PoseUnavailable, match=r"mediapipe.*make pose-env"):
        worker.run_jobs([{"id": "a", "video": tmp_path / "a.mp4", "out": tmp_path / "a.npz"}], progress=False)


def test_pose_worker_output_drops_mediapipe_start_up_lines(tmp_path, monkeypatch, capfd):
    """MediaPipe's start-up log lines are not forwarded; progress and errors are."""
    from pharl_lib.pose import worker

    fake = tmp_path / "python"
    fake.write_text("#!/bin/sh\n"
                    "echo 'W0000 00:00:17 inference_feedback_manager.cc:114] Feedback manager ...' >&2\n"
                    "echo 'INFO: Created TensorFlow Lite XNNPACK delegate for CPU.' >&2\n"
                    "printf 'pose a.mp4:  50%%\\r' >&2\n"
                    "echo 'RuntimeError: graph failed' >&2\nexit 3\n")
    fake.chmod(0o755)
    monkeypatch.setenv("PHARL_POSE_PYTHON", str(fake))
    monkeypatch.setattr(worker, "available", lambda: False)
    with pytest.raises(BP.PoseUnavailable, match="exit code 3: .*RuntimeError: graph failed"):
        worker.run_jobs([{"id": "a", "video": tmp_path / "a.mp4", "out": tmp_path / "a.npz"}], progress=False)
    err = capfd.readouterr().err
    assert "pose a.mp4:  50%" in err and "RuntimeError: graph failed" in err
    assert "W0000" not in err and "TensorFlow Lite" not in err
