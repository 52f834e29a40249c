"""Pose stage: world grounding on synthetic BlazePose tracks (exact projections of a known skeleton),
no_pose flags, pose files, and (when mediapipe and the real clips are present) BlazePose itself."""
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from pharl_lib.motion import J, prepare_motion
from pharl_lib.pose import blazepose as BP
from pharl_lib.pose import grounding as G
from pharl_lib.pose import stage as ST
from pharl_lib.pose.skeletons import BLAZEPOSE33_JOINTS
from pharl_lib.pose.worker import backend_available

REAL = Path(__file__).resolve().parents[1] / ".." / "shared" / "data" / "gmdcsa24"
B = {n: i for i, n in enumerate(BLAZEPOSE33_JOINTS)}


def skeleton33(pelvis_z: float = 0.95, lying: float = 0.0) -> np.ndarray:
    """A BlazePose-33 body (33, 3), world z up, facing -y, pelvis at (0, 0, pelvis_z); ``lying`` in [0, 1]
    rotates the body about the x axis towards the floor."""
    p = {}
    for side, sx in (("l", 0.1), ("r", -0.1)):
        p[f"{side}_hip"] = (sx, 0, 0)
        p[f"{side}_knee"] = (sx, 0, -0.45)
        p[f"{side}_ankle"] = (sx, 0, -0.87)
        p[f"{side}_heel"] = (sx, 0.05, -0.94)
        p[f"{side}_foot_index"] = (sx, -0.15, -0.94)
        p[f"{side}_shoulder"] = (2 * sx, 0, 0.52)
        p[f"{side}_elbow"] = (2.3 * sx, 0, 0.25)
        p[f"{side}_wrist"] = (2.4 * sx, 0, 0.0)
        for k, dz in (("pinky", -0.08), ("index", -0.09), ("thumb", -0.06)):
            p[f"{side}_{k}"] = (2.4 * sx, -0.02, dz)
        p[f"{side}_ear"] = (0.8 * sx, 0, 0.70)
        for k, f in (("eye_inner", 0.2), ("eye", 0.35), ("eye_outer", 0.5)):
            p[f"{side}_{k}"] = (f * sx, -0.08, 0.73)
    p["nose"] = (0, -0.1, 0.68)
    p["mouth_l"], p["mouth_r"] = (0.03, -0.09, 0.63), (-0.03, -0.09, 0.63)
    X = np.array([p[n] for n in BLAZEPOSE33_JOINTS], float)
    a = lying * np.pi / 2
    R = np.array([[1, 0, 0], [0, np.cos(a), -np.sin(a)], [0, np.sin(a), np.cos(a)]])
    X = X @ R.T
    X[:, 2] += pelvis_z
    return X


def synthetic_track(T: int = 90, fall_at: int | None = 45, cam_h: float = 1.6, pitch_deg: float = 15.0,
                    hfov: float = 60.0, W: int = 640, H: int = 480, walk: float = 1.0):
    """World skeletons, the camera looking along +y pitched down, and the PoseTrack they give."""
    frames, pelvis = [], []
    for t in range(T):
        s = 0.0 if fall_at is None or t < fall_at else min(1.0, (t - fall_at) / 12)
        X = skeleton33(0.95 - 0.8 * s, lying=s)
        X[:, 0] += walk * (t / T - 0.5)                    # walks across the view
        X[:, 1] += 4.0 + 0.6 * np.sin(t / T * np.pi)       # and a little towards and away
        X[:, 2] -= (X[:, 2].min() - 0.0) * 0 if s == 0 else 0
        frames.append(X)
        pelvis.append(X[[B["l_hip"], B["r_hip"]]].mean(0))
    Xw = np.stack(frames)
    a = np.radians(pitch_deg)
    # camera frame: x right, y down, z forward; forward = (0, cos a, -sin a) in the world
    fwd = np.array([0, np.cos(a), -np.sin(a)])
    right = np.array([1.0, 0, 0])
    down = np.cross(fwd, right)
    Rcw = np.stack([right, down, fwd])                      # world -> camera rows
    Pc = (Xw - np.array([0, 0, cam_h])) @ Rcw.T
    K = G.intrinsics(W, H, hfov)
    uv = Pc[..., :2] / Pc[..., 2:3] * K[0, 0] + K[:2, 2]
    hip = Pc[:, [B["l_hip"], B["r_hip"]]].mean(1, keepdims=True)
    tr = BP.PoseTrack(uv.astype(np.float32), (Pc - hip).astype(np.float32), np.ones((T, 33), np.float32),
                      np.ones(T, bool), np.arange(T) / 30.0, W, H)
    return tr, Xw, np.stack(pelvis)


def test_translation_solve_exact():
    tr, _, _ = synthetic_track(T=5, fall_at=None)
    K = G.intrinsics(tr.width, tr.height)
    t = G.solve_translation(tr.world[2], tr.image[2], tr.visibility[2], K)
    uv = (tr.world[2] + t)[:, :2] / (tr.world[2] + t)[:, 2:3] * K[0, 0] + K[:2, 2]
    assert np.abs(uv - tr.image[2]).max() < 1e-3
    assert np.isnan(G.solve_translation(tr.world[2], tr.image[2], np.zeros(33), K)).all()


def test_grounding_recovers_height_tilt_and_fall():
    tr, Xw, pelvis = synthetic_track()
    m, d = G.ground_track(tr, hfov_deg=60.0, smooth_frames=1)
    assert m.joints.shape == (90, 17, 3) and d["up_source"] in ("foot_plane", "body_axis")
    assert abs(d["camera_height_m"] - (1.6 - 0.0)) < 0.08          # floor = heel/toe level (z = 0.01)
    assert abs(d["camera_tilt_deg"] - 15.0) < 2.0
    z = m.joints[:, J["pelvis"], 2]
    assert np.abs(z - pelvis[:, 2]).max() < 0.08
    assert z[:40].mean() > 0.85 and z[-10:].mean() < 0.3           # standing, then on the floor
    assert d["n_standing"] >= 40


def test_grounding_gaps_and_no_standing():
    tr, _, _ = synthetic_track()
    tr.detected[20:23] = False                                      # a short loss: filled by prepare_motion
    tr.detected[60:80] = False                                      # a long one: flagged
    for a in (tr.image, tr.world):
        a[~tr.detected] = np.nan
    tr.visibility[~tr.detected] = 0
    m, _ = G.ground_track(tr)
    assert np.isnan(m.joints[21]).all() and (m.conf[21] == 0).all()
    cleaned, rep = prepare_motion(m)
    kinds = {r["kind"] for r in rep}
    assert np.isfinite(cleaned.joints[21]).all() and "long_gap" in kinds
    lying, _, _ = synthetic_track(fall_at=0)
    lying.visibility[:12] = 0.0                                    # never seen standing
    _, d = G.ground_track(lying)
    assert d["up_source"] == "level_camera" and "no_standing_frames" in d["flags"]


def test_pose_file_roundtrip_and_errors(tmp_path):
    tr, _, _ = synthetic_track(T=10)
    p = BP.save_pose(tmp_path / "a.npz", tr)
    back = BP.load_pose(p)
    assert back.n_frames == 10 and np.allclose(back.image, tr.image) and back.width == 640
    (tmp_path / "bad.npz").write_bytes(b"not a zip")
    with pytest.raises(BP.PoseError, match="bad.npz: unreadable"):
        BP.load_pose(tmp_path / "bad.npz")
    BP.save_pose(tmp_path / "none.npz", BP.empty_track(np.arange(8) / 30, 64, 48))
    with pytest.raises(BP.PoseError, match="no person"):
        ST.motion_from_pose(tmp_path / "none.npz", "none")


def test_window_pose_share_and_no_pose_flag(tmp_path):
    tr, _, _ = synthetic_track(T=60)
    tr.detected[30:] = False
    BP.save_pose(tmp_path / "vid.npz", tr)
    BP.save_pose(tmp_path / "empty.npz", BP.empty_track(np.arange(60) / 30, 64, 48))
    win = pd.DataFrame({"traj_id": ["vid", "vid", "empty", "gone", "sim"], "t0": [0, 30, 0, 0, 0],
                        "t1": [30, 60, 30, 30, 30], "dataset": ["x", "x", "x", "x", "simfall"],
                        "label_flag": ["", "", "no_contacts", "no_contacts", ""]})
    share = ST.window_pose_share(win, tmp_path)
    assert share[:3].tolist() == [1.0, 0.0, 0.0] and np.isnan(share[3:]).all()
    lab = ST.flag_no_pose(win, share, (win.dataset != "simfall").to_numpy())
    assert lab.label_flag.tolist() == ["", "no_pose", "no_contacts;no_pose", "no_contacts;no_pose", ""]


NO_POSE_ENV = "BlazePose unavailable: no mediapipe here and no pose environment (make pose-env)"


@pytest.mark.skipif(not backend_available(), reason=NO_POSE_ENV)
def test_blazepose_no_person_and_unreadable(tmp_path):
    from pharl_lib.video import write_video

    write_video(tmp_path / "blank.mp4", np.full((6, 96, 128, 3), 90, np.uint8), 10.0)
    (tmp_path / "broken.mp4").write_bytes(b"\x00" * 100)
    summ = ST.run_videos([("blank", tmp_path / "blank.mp4", 6, "x"), ("broken", tmp_path / "broken.mp4", 0, "x")],
                         tmp_path / "out", progress=False)
    rep = pd.read_csv(tmp_path / "out" / "report.csv")
    assert summ.traj_id.tolist() == ["blank"] and summ.pose_share.iloc[0] == 0.0
    assert {"blank": "flagged", "broken": "skipped"} == dict(zip(rep.traj_id, rep.action))
    assert "no person" in rep.reason[rep.traj_id == "blank"].iloc[0]
    assert "broken.mp4" in rep.reason[rep.traj_id == "broken"].iloc[0]


@pytest.mark.skipif(not backend_available() or not REAL.is_dir(), reason="needs BlazePose and the real GMDCSA-24 sample")
def test_blazepose_on_a_real_fall(tmp_path):
    from pharl_lib.video import read_video
    from pharl_lib.pose.worker import run_jobs

    frames, ts = read_video(REAL / "Subject 4" / "Fall" / "01.mp4")
    np.save(tmp_path / "f.npy", frames[::3])                          # every 3rd frame keeps the test fast
    res = run_jobs([{"id": "s4", "frames": tmp_path / "f.npy", "fps": 10.0, "out": tmp_path / "s4.npz"}], False)
    assert res[0]["status"] == "ok"
    tr = BP.load_pose(tmp_path / "s4.npz")
    assert tr.pose_share > 0.8 and tr.width == frames.shape[2]
    assert tr.world.shape == (tr.n_frames, 33, 3) and np.nanmax(np.abs(tr.world)) < 2.5   # metres, hip-centred
    m, d = G.ground_track(tr)
    ok = np.isfinite(m.joints[:, J["pelvis"], 2])
    assert ok.mean() > 0.8 and d["up_source"] != "level_camera"
    z = m.joints[ok, J["pelvis"], 2]
    assert 0.6 < np.median(z[: len(z) // 4]) < 1.3                 # standing at the start
    assert z[-len(z) // 5:].mean() < np.median(z[: len(z) // 4]) - 0.3   # lower after the fall


@pytest.mark.skipif(not backend_available(), reason=NO_POSE_ENV)
def test_pipeline_no_person_gives_no_pose_windows(tmp_path, monkeypatch):
    """A real-dataset clip without a person: pose -> motion -> contacts -> labels flags every window."""
    from fixtures_datasets import GMDCSA_HEADER, video

    from pharl_lib import pipeline
    from pharl_lib.config import load_config

    root = tmp_path / "gmdcsa24"
    s = root / "Subject 1"
    (s / "Fall").mkdir(parents=True)
    (s / "ADL").mkdir(parents=True)
    (s / "Fall.csv").write_text(GMDCSA_HEADER + "\n01.mp4,02,Day,Shirt,Falling, Falling (FW)[0.8 to 2]\n")
    (s / "ADL.csv").write_text(GMDCSA_HEADER + "\n")
    video(s / "Fall" / "01.mp4", 60, 30, w=64, h=48)                  # a brightness ramp, nobody in it
    monkeypatch.setenv("PHARL_ARTIFACTS", str(tmp_path / "art"))
    monkeypatch.setenv("PHARL_DATA_GMDCSA24", str(root))
    monkeypatch.delenv("PHARL_MOTION_GMDCSA24", raising=False)
    cfg = load_config("smoke", {"data": {"datasets": ["gmdcsa24"]}})
    lab = pipeline.labels(cfg, progress=False)
    assert len(lab) >= 2 and (lab["union"] == 0).all()
    assert lab.label_flag.str.contains("no_pose").all() and (lab.pose_share == 0).all()
    index = pipeline.benchmark(cfg, progress=False)
    rep = pd.read_csv(ST.pose_dir(cfg, index) / "report.csv")
    assert rep.reason.str.contains("no person").any()
    mrep = pd.read_csv(pipeline.motion_dir(cfg, index) / "report.csv")
    assert mrep.reason.str.contains("no_pose").any()


def test_validation_errors_ignore_heading_and_origin():
    from pharl_lib.pose.validate import pose_errors

    tr, Xw, _ = synthetic_track()
    m, _ = G.ground_track(tr, smooth_frames=1)
    from pharl_lib.pose.skeletons import blazepose33_to_h36m

    gt, _ = blazepose33_to_h36m(Xw)
    a = np.radians(70)
    R = np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]])
    gt_turned = gt @ R.T + np.array([2.0, -1.0, 0.0])              # another heading and origin
    e = pose_errors(m.joints, gt_turned, 30.0)
    assert e["mpjpe_root_m"] < 0.02 and e["mpjpe_world_m"] < 0.05 and e["root_height_err_m"] < 0.05
    assert abs(e["impact_speed_pelvis_err"]) < 0.1 and e["impact_speed_pelvis_gt"] > 1.0


def test_pose_worker_failure_says_why_and_drops_the_kernel_backend(tmp_path, monkeypatch):
    """A failing pose environment's last stderr lines reach the error; a Jupyter kernel's MPLBACKEND (an
    inline backend the pose environment lacks) is not passed on to it."""
    from pharl_lib.pose import worker
    from pharl_lib.pose.blazepose import PoseUnavailable

    fake = tmp_path / "python"
    fake.write_text('#!/bin/sh\necho "backend=[$MPLBACKEND]" >&2\necho "ImportError: no module named x" >&2\nexit 1\n')
    fake.chmod(0o755)
    monkeypatch.setenv("PHARL_POSE_PYTHON", str(fake))
    monkeypatch.setenv("MPLBACKEND", "module://matplotlib_inline.backend_inline")
    monkeypatch.setattr(worker, "available", lambda: False)
    with pytest.raises(PoseUnavailable, match=r"exit code 1: backend=\[\] \| ImportError: no module named x"):
        worker.run_jobs([{"id": "a", "video": tmp_path / "a.mp4", "out": tmp_path / "a.npz"}], progress=False)
