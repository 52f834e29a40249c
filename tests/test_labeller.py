"""Simulation: impulse physics of a scripted drop, tracking + continuation records, divergence flags."""
import numpy as np
import pandas as pd
import pytest

import pharl_lib  # noqa: F401
import mujoco

from pharl_lib import load_config
from pharl_lib import motion as M
from pharl_lib.physics import humanoid as H
from pharl_lib.physics import labels as L
from pharl_lib.physics import reference_motion as REF
from pharl_lib.physics import rollout as R
from pharl_lib.physics import labeller as S
from synthetic_fall import synthetic_fall


@pytest.fixture(scope="module")
def fall():
    return synthetic_fall(direction="backward", duration_s=3.0)


@pytest.fixture(scope="module")
def cfg():
    return load_config("smoke")


def _windows(T, length=30, stride=15):
    return [(t0, t0 + length) for t0 in range(0, T - length + 1, stride)]


def test_scripted_head_first_drop_impulse_matches_momentum():
    p = R.SimParams(root_assist=None)
    spec, m = R.build_model(1.75, 72.5, "male", p, assist=False)
    d = mujoco.MjData(m)
    q = m.qpos0.copy()
    q[3:7] = [0, 1, 0, 0]                      # upside down (180 deg about x)
    q = REF.place_on_floor(m, d, q, clearance=0.001)
    v = np.zeros(m.nv)
    v[2] = -2.0                                # 2 m/s downward
    s0 = R.make_state(m, d, q, v)
    ctrl = np.zeros((1, 1, m.nu))
    states, sens = R.mj_rollout.rollout(m, d, s0, ctrl, control_spec=R.CONT_CTRL_SPEC, nstep=100)
    lay = H.sensor_layout(m)
    recs = R._descr(lay, sens[0], p.dt, 0.0, "continuation", 0)
    assert recs[0]["group"] == "head" and recs[0]["t_start"] < 0.01
    assert all(r["group"] == "head" for r in recs if r["t_start"] < 0.1)
    # momentum balance over the head's first 100 ms: J = dP + M g dt
    masses = np.array([m.body_mass[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, b)] for b in lay.bodies])
    Pz = (sens[0][:, lay.vel[:, 2]] * masses).sum(1)
    s = int(round(recs[0]["t_start"] / p.dt))
    n = 50
    expect = (Pz[s + n - 1] - Pz[s - 1 if s else 0]) + masses.sum() * 9.81 * n * p.dt
    head = sum(r["impact_impulse"] for r in recs if r["group"] == "head" and r["t_start"] < 0.1)
    assert head == pytest.approx(expect, rel=0.05)
    assert head > 72.5 * 2.0 * 0.5            # a good part of m * dv goes through the head


def test_tracking_and_continuation_records(fall, cfg):
    mot = M.validate_motion(fall["joints"], np.ones(fall["joints"].shape[:2]), fall["fps"], "test", "fall-0")
    wins = _windows(len(fall["joints"]))
    out = S.label_trajectory_contacts(mot, wins, cfg)
    assert out["flags"] == []
    meta = out["meta"]
    assert meta["boundary_frames"] == sorted({t1 for _, t1 in wins})
    assert meta["fit_error_mean_m"] < 0.01 and meta["humanoid"]["stature"] == pytest.approx(1.75, abs=0.01)
    srcs = {r["source"] for r in out["records"]}
    assert srcs == {"window", "continuation"}
    for r in out["records"]:
        assert set(L.IMPULSE_KEYS) <= set(r) and r["t_end"] > r["t_start"]
        if r["source"] == "continuation":
            b = r["boundary_frame"]
            assert b / fall["fps"] - 1e-9 <= r["t_start"] < b / fall["fps"] + cfg.physics.horizon_s
    # the tracked fall reproduces the ground truth's first head and trunk onsets within 0.1 s
    def onset(recs, g):
        return min(r["t_start"] for r in recs if r["group"] == g and r["source"] == "window")
    for g in ("head", "trunk"):
        assert abs(onset(out["records"], g) - onset(fall["records"], g)) < 0.1
    # labels from pipeline and ground truth agree on the window mode
    wdf = pd.DataFrame([{"window_id": i, "traj_id": "fall-0", "t0": a, "t1": b, "start_s": a / 30, "end_s": b / 30,
                         "fall": True} for i, (a, b) in enumerate(wins)])
    lab = L.window_labels(wdf, {"fall-0": out})
    gt = L.window_labels(wdf, {"fall-0": fall["records"]})
    assert (lab["window"] == gt["window"]).mean() >= 0.8
    assert lab["trajectory"].eq(2).all()


def test_deterministic(fall, cfg):
    j, c = M.add_estimator_noise(fall["joints"], 30, fall["camera_pos"], 1.0, seed=0, key="x")
    mot = M.validate_motion(j, c, 30, "test", "x")
    a = S.label_trajectory_contacts(mot, [(30, 60), (45, 75)], cfg)
    b = S.label_trajectory_contacts(mot, [(30, 60), (45, 75)], cfg)
    assert a["records"] == b["records"]


def test_zero_velocity_continuation_sees_less_mid_descent(fall, cfg):
    """At a boundary in mid-descent the finite-difference start reaches the floor sooner (docs/physics.md)."""
    mot = M.validate_motion(fall["joints"], np.ones(fall["joints"].shape[:2]), 30, "test", "f")
    head_gt = min(r["t_start"] for r in fall["records"] if r["group"] == "head")
    b = int(np.floor(head_gt * 30)) - 4                  # ~0.13 s before the head strike
    out = {}
    for mode in ("zero", "finite-difference"):
        res = S.label_trajectory_contacts(mot, [(b - 30, b)], cfg, boundary_velocity=mode, horizon_s=0.5)
        heads = [r["t_start"] for r in res["records"] if r["source"] == "continuation" and r["group"] == "head"]
        out[mode] = min(heads) if heads else np.inf
    assert out["finite-difference"] < out["zero"]
    assert out["finite-difference"] - head_gt < 0.1


def test_divergence_is_retried_then_flagged(fall, cfg, monkeypatch):
    monkeypatch.setattr(R, "MAX_QVEL", 1e-9)             # every run "explodes"
    mot = M.validate_motion(fall["joints"], np.ones(fall["joints"].shape[:2]), 30, "test", "f")
    out = S.label_trajectory_contacts(mot, [(0, 30), (15, 45)], cfg)
    reasons = [f["reason"] for f in out["flags"]]
    assert any("tracking simulation diverged twice" in r for r in reasons)
    assert {f.get("boundary_frame") for f in out["flags"]} >= {30, 45}
    assert out["records"] == []
    wdf = pd.DataFrame([{"window_id": 0, "traj_id": "f", "t0": 0, "t1": 30, "start_s": 0, "end_s": 1, "fall": True}])
    lab = L.window_labels(wdf, {"f": out})
    assert "sim_failed" in lab["label_flag"][0] and "continuation_failed:30" in lab["label_flag"][0]


def test_check_detects_nan_and_reset():
    _, m = R.build_model(1.75, 72.5, "male", R.SimParams(), assist=False)
    n = mujoco.mj_stateSize(m, R.STATE_SPEC)
    st = np.zeros((5, n))
    st[:, 0] = np.arange(5) * 0.002
    st[:, 3] = 0.9
    assert R._check(m, st, 0.0) == ""
    bad = st.copy(); bad[2, 5] = np.nan
    assert "NaN" in R._check(m, bad, 0.0)
    reset = st.copy(); reset[3, 0] = 0.0
    assert "reset" in R._check(m, reset, 0.0)


def test_perturbations_add_runs(fall):
    cfg = load_config("smoke", {"physics": {"perturbations": 2}})
    mot = M.validate_motion(fall["joints"], np.ones(fall["joints"].shape[:2]), 30, "test", "f")
    out = S.label_trajectory_contacts(mot, [(45, 75)], cfg)
    assert {r["run"] for r in out["records"]} == {0, 1, 2}
    assert len(out["meta"]["runs"]) == 3
    assert len({(r["mass_scale"], r["friction"]) for r in out["meta"]["runs"]}) == 3
    wdf = pd.DataFrame([{"window_id": 0, "traj_id": "f", "t0": 45, "t1": 75, "start_s": 1.5, "end_s": 2.5,
                         "fall": True}])
    lab = L.window_labels(wdf, {"f": out})
    assert lab["union"][0] in (1, 2)


def test_fidelity_sensitivity_on_a_subset(fall, cfg):
    from pharl_lib.physics import fidelity as F

    gt = {"f": {"joints": fall["joints"], "fps": 30.0, "camera_pos": fall["camera_pos"], "records": fall["records"],
                "fall": True}}
    wins = _windows(len(fall["joints"]))
    wdf = pd.DataFrame([{"window_id": i, "traj_id": "f", "t0": a, "t1": b, "start_s": a / 30, "end_s": b / 30,
                         "fall": True, "split": "train"} for i, (a, b) in enumerate(wins)])
    t = F.sensitivity(gt, wdf, cfg, "impulse_threshold", [0.0, 1e6], modes=("window",))
    assert list(t["value"]) == [0.0, 1e6] and (t["n"] == len(wins)).all()
    hi = t[t["value"] == 1e6].iloc[0]
    assert hi["cm_22"] == 0 and hi["cm_12"] == 0        # nothing survives a huge threshold
    t = F.sensitivity(gt, wdf, cfg, "boundary_velocity", ["zero", "finite-difference"], modes=("continuation",),
                      noise_level=0.0)
    assert set(t["value"]) == {"zero", "finite-difference"} and {"macro_f1", "kappa"} <= set(t.columns)


def test_weak_assist_target_is_floor_consistent(fall):
    """The posture weld (not-upright frames) pulls the root towards a pose whose lowest geom is at
    ``weak_floor``, never towards the (noisy) estimated root height; upright frames keep the reference."""
    from pharl_lib.physics import retarget as RT

    rt = RT.retarget(fall["joints"], np.ones(fall["joints"].shape[:2]), 30.0, name="f")
    p = R.SimParams(weak_assist=0.15, weak_floor=-0.05, weak_max_speed=None, lead_s=0.0)
    run = R.SettingRun(rt, p, 1, 0.033)
    assert run.m_track.neq == 2 and not run.upright.all() and run.upright.any()
    dt = 1.0 / 30.0                                    # one control step per frame
    c = run.track_controls(dt)
    nu = run.m_track.nu
    eq, pos = c[:, nu:nu + 2], c[:, nu + 2:nu + 5]
    n = min(len(c), len(run.ref))
    up = run.upright[:n]
    assert (eq[:n, 0] == up).all() and (eq[:n, 1] == ~up).all()      # exactly one weld active
    np.testing.assert_allclose(pos[:n][up], run.ref[:n][up, :3])
    q = run.ref[:n][~up].copy()
    q[:, :3] = pos[:n][~up]
    np.testing.assert_allclose(RT.lowest_points(run.m_track, q), -0.05, atol=1e-6)
    # default SimParams: no second weld, mocap follows the reference
    run0 = R.SettingRun(rt, R.SimParams(lead_s=0.0), 1, 0.033)
    c0 = run0.track_controls(dt)
    assert run0.m_track.neq == 1
    np.testing.assert_allclose(c0[:n, run0.m_track.nu + 1:run0.m_track.nu + 4], run0.ref[:n, :3])


def test_label_trajectory_contacts_weak_assist_default_and_off(fall, cfg):
    mot = M.validate_motion(fall["joints"], np.ones(fall["joints"].shape[:2]), 30, "test", "f")
    on = S.label_trajectory_contacts(mot, [(45, 75)], cfg)
    off = S.label_trajectory_contacts(mot, [(45, 75)], cfg, weak_assist=None)
    assert on["meta"]["weak_assist"] == R.WEAK_ASSIST and off["meta"]["weak_assist"] is None
    for out in (on, off):
        groups = {r["group"] for r in out["records"] if r["source"] == "window"}
        assert {"head", "trunk"} <= groups               # the limp fall still hits head and trunk


def test_weak_weld_leaves_descent_to_physics(fall):
    """With the default speed gate the posture weld is off while the reference root moves fast (the fall),
    so the limp fall's head and trunk onsets stay within 0.1 s of the ground truth."""
    from pharl_lib.physics import retarget as RT

    rt = RT.retarget(fall["joints"], np.ones(fall["joints"].shape[:2]), 30.0, name="f")
    run = R.SettingRun(rt, R.SimParams(weak_assist=R.WEAK_ASSIST), 1, 0.033)
    gate = run._weak_frames(len(run.ref), 1.0 / 30.0)
    fast = np.linalg.norm(run.vel[:, :3], axis=1) >= R.WEAK_MAX_SPEED
    assert fast.any() and not gate[fast].any() and gate[~fast].all()


def test_fidelity_cache_gives_the_same_table_without_simulating(fall, cfg, tmp_path, monkeypatch):
    from pharl_lib.physics import fidelity as F
    from pharl_lib.physics import labeller as S

    gt = {"f": {"joints": fall["joints"], "fps": 30.0, "camera_pos": fall["camera_pos"], "records": fall["records"],
                "fall": True}}
    wdf = pd.DataFrame([{"window_id": i, "traj_id": "f", "t0": a, "t1": b, "start_s": a / 30, "end_s": b / 30,
                         "fall": True, "split": "train"} for i, (a, b) in enumerate(_windows(len(fall["joints"])))])
    plain = F.sensitivity(gt, wdf, cfg, "friction", [1.0], noise_level=0.0)
    first = F.sensitivity(gt, wdf, cfg, "friction", [1.0], noise_level=0.0, cache=tmp_path)
    assert len(list(tmp_path.glob("f-*.json"))) == 1

    def no_sim(*a, **k):
        raise AssertionError("simulated although cached")

    monkeypatch.setattr(S, "label_trajectory_contacts", no_sim)
    again = F.sensitivity(gt, wdf, cfg, "friction", [1.0], noise_level=0.0, cache=tmp_path)
    pd.testing.assert_frame_equal(first, again)
    pd.testing.assert_frame_equal(plain, first)
    with pytest.raises(AssertionError, match="simulated"):   # another setting is another key
        F.sensitivity(gt, wdf, cfg, "friction", [0.5], noise_level=0.0, cache=tmp_path)


def test_fidelity_subset_in_two_processes_equals_one(fall, cfg):
    """The sweep's trajectories simulated in two spawned processes give the contacts of one process."""
    from pharl_lib.physics import fidelity as F

    rows, gt = [], {}
    for tid in ("a", "b"):
        gt[tid] = {"joints": fall["joints"], "fps": 30.0, "camera_pos": fall["camera_pos"],
                   "records": fall["records"], "fall": True}
        rows += [{"window_id": f"{tid}{i}", "traj_id": tid, "t0": a, "t1": b, "start_s": a / 30, "end_s": b / 30,
                  "fall": True, "split": "train"} for i, (a, b) in enumerate(_windows(len(fall["joints"])))]
    wdf = pd.DataFrame(rows)
    serial = F.simulate_subset(gt, wdf, cfg, noise_level=0.5, workers=1)[1]
    parallel = F.simulate_subset(gt, wdf, cfg, noise_level=0.5, workers=2)[1]
    assert list(parallel) == ["a", "b"]

    def timeless(c):   # the simulation's wall and CPU seconds differ from run to run
        return {**c, "meta": {k: v for k, v in c["meta"].items() if k not in ("sim_wall_s", "cpu_s")}}

    assert all(timeless(serial[t]) == timeless(parallel[t]) for t in serial)
    assert serial["a"]["records"] != serial["b"]["records"]     # each trajectory draws its own noise


def test_warning_counts_read_and_reset_as_arrays():
    m = H.load_model(H.compose_model_xml(H.build_humanoid(1.75, 72.5)))
    datas = [mujoco.MjData(m) for _ in range(3)]
    datas[0].warning[int(mujoco.mjtWarning.mjWARN_BADQACC)].number = 2
    datas[2].warning[int(mujoco.mjtWarning.mjWARN_INERTIA)].number = 5
    plain_total = sum(int(w.number) for d in datas for w in d.warning)
    plain_bad = sum(int(d.warning[i].number) for d in datas for i in R._BAD_WARNINGS)
    assert R._warnings(datas) == (plain_total, plain_bad) == (7, 2)
    R._reset_warnings(datas)
    assert all(int(w.number) == 0 for d in datas for w in d.warning) and R._warnings(datas) == (0, 0)

    from pharl_lib.physics.contacts import ContactRecorder
    from pharl_lib.simfall.episode import _check

    rec = ContactRecorder(m)
    d = datas[1]
    assert _check(d, rec) is None
    d.warning[int(mujoco.mjtWarning.mjWARN_CONTACTFULL)].number = 1
    assert _check(d, rec).startswith(f"MuJoCo warning(s) [{int(mujoco.mjtWarning.mjWARN_CONTACTFULL)}]")
