"""SimFall generator: files, index schema, resume, retries of unstable simulations.

A tiny stand-in backend (a free-falling capsule figure) replaces the scenario simulator so these tests
check the generator alone; the real backend is exercised by ``test_generate_real_backend`` when present.
"""
import importlib.util
import json
from dataclasses import dataclass
from types import SimpleNamespace

import numpy as np
import pandas as pd
import pytest

import pharl_lib  # noqa: F401
import mujoco
from pharl_lib import load_config
from pharl_lib.simfall import generate as gen
from pharl_lib.physics.render import visual_xml
from pharl_lib.video import probe_video, read_video


class SimulationUnstable(RuntimeError):
    pass


@dataclass
class StandInScenario:
    kind: str
    activity: str
    direction: str
    initiation: str
    response: str
    tilt: float


def _standin_xml(scene, tilt):
    x, y, _ = scene.area
    body = (f'<body name="person" pos="{x} {y} 1.0" euler="{tilt} 0 0"><freejoint/>'
            '<geom name="trunk" type="capsule" size="0.12 0.3" rgba="0.8 0.5 0.4 1"/>'
            '<geom name="head" type="sphere" size="0.11" pos="0 0 0.5" rgba="0.9 0.7 0.6 1"/>'
            '<geom name="legs" type="capsule" fromto="0 0 -0.3 0 0 -0.9" size="0.08" rgba="0.2 0.2 0.5 1"/></body>')
    return (f'<mujoco>{visual_xml(scene.width, scene.height, scene)}<option timestep="0.004"/>'
            f'<asset>{scene.asset_xml}</asset><worldbody>{scene.worldbody_xml}{body}</worldbody></mujoco>')


class StandIn:
    """The scenarios API (sample_scenario, simulate, SimulationUnstable) on a capsule figure, 1 s long."""

    SimulationUnstable = SimulationUnstable

    def __init__(self, fail_first=0):
        self.fail_first = fail_first
        self.calls = 0

    def sample_scenario(self, domain, fall, rng, scene):
        return StandInScenario(kind="fall" if fall else "adl", activity="walk" if not fall else "trip",
                               direction=str(rng.choice(["forward", "backward"])), initiation="slip",
                               response="none", tilt=float(rng.uniform(20, 40)) if fall else 0.0)

    def simulate(self, scenario, scene, sim_dt=0.002):
        self.calls += 1
        if self.calls <= self.fail_first:
            raise SimulationUnstable("qacc blew up (injected)")
        xml = _standin_xml(scene, scenario.tilt)
        m = mujoco.MjModel.from_xml_string(xml)
        d = mujoco.MjData(m)
        n = int(round(1.0 * scene.fps))
        per = max(1, int(round(1.0 / scene.fps / m.opt.timestep)))
        qpos, joints = [], []
        hid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "person")
        for _ in range(n):
            qpos.append(d.qpos.copy())
            joints.append(np.repeat(d.xpos[hid][None], 17, 0))
            mujoco.mj_step(m, d, nstep=per)
        recs = [{"source": "window", "boundary_frame": None, "group": "head" if scenario.kind == "fall" else "leg",
                 "body": "person", "t_start": 0.5, "t_end": 0.9, "impulse": 10.0, "impact_impulse": 5.0,
                 "approach_speed": 2.0, "peak_force": 800.0}]
        return SimpleNamespace(model_xml=xml, qpos=np.array(qpos), joints=np.array(joints, dtype=np.float32),
                               contacts=recs, fall_interval=(5, 12) if scenario.kind == "fall" else None,
                               n_steps=n * per, sim_seconds=n * per * m.opt.timestep, warnings=[])


def _cfg(counts, width=48, seed=0):
    return load_config("smoke", overrides={"simfall": {"counts": counts, "width": width, "workers": 1, "seed": seed}})


def test_generate_writes_files_and_index(artifacts):
    cfg = _cfg({"urfd": [1, 1]})
    index = gen.generate_simfall(cfg, backend=StandIn(), progress=False)
    root = gen.simfall_root(cfg)
    assert list(index.columns) == gen.INDEX_COLUMNS
    assert len(index) == 2
    assert index["traj_id"].tolist() == ["simfall-urfd-0000", "simfall-urfd-0001"]
    assert (index["dataset"] == "simfall").all() and (index["split"] == "").all()
    assert index["fall"].tolist() == [True, False]
    assert index["head_contact"].tolist() == [True, False]
    assert index.loc[0, "fall_start"] == 5 and pd.isna(index.loc[1, "fall_start"])
    assert index["subject"].nunique() == 2          # URFD records no subjects: one actor per trajectory
    for _, row in index.iterrows():
        tid = row["traj_id"]
        assert row["video"] == f"videos/{tid}.mp4"
        info = probe_video(root / row["video"])
        assert (info["width"], info["height"]) == (row["width"], row["height"]) == (48, 36)
        frames, _ = read_video(root / row["video"])
        assert len(frames) == row["n_frames"] == 30 and frames.std() > 3
        z = np.load(root / "joints" / f"{tid}.npz")
        assert z["joints"].shape == (row["n_frames"], 17, 3) and z["joints"].dtype == np.float32
        assert z["conf"].shape == (row["n_frames"], 17) and (z["conf"] == 1).all()
        assert float(z["fps"]) == row["fps"] == 30.0 and str(z["source"]) == "simfall-gt"
        c = json.loads((root / "contacts" / f"{tid}.json").read_text())
        assert set(c) == {"records", "meta"} and c["meta"]["seed"]["keys"][0] == "urfd"
        meta = json.loads(row["meta"])
        assert meta["domain"] == "urfd" and {"kind", "activity", "direction", "lighting", "camera"} <= set(meta)
    # the index on disk reads back identically
    again = gen.read_simfall_index(root / "index.csv")
    pd.testing.assert_frame_equal(again, index)
    assert set(pd.read_csv(root / "timing.csv").columns) >= {"sim_s", "render_s", "encode_s"}


def test_resume_skips_finished(artifacts):
    cfg = _cfg({"le2i": [1, 1]})
    backend = StandIn()
    index = gen.generate_simfall(cfg, backend=backend, progress=False)
    root = gen.simfall_root(cfg)
    files = sorted(p for sub in ("videos", "joints", "contacts") for p in (root / sub).iterdir())
    mtimes = {p: p.stat().st_mtime_ns for p in files}
    calls = backend.calls
    index2 = gen.generate_simfall(cfg, backend=backend, progress=False)
    assert backend.calls == calls                      # nothing simulated again
    assert {p: p.stat().st_mtime_ns for p in files} == mtimes
    pd.testing.assert_frame_equal(index, index2)
    # a deleted video is regenerated, identically (deterministic by seed), the others are not touched
    vid = root / index.loc[0, "video"]
    joints0 = np.load(root / "joints" / f"{index.loc[0, 'traj_id']}.npz")["joints"]
    vid.unlink()
    gen.generate_simfall(cfg, backend=backend, progress=False)
    assert backend.calls == calls + 1 and vid.exists()
    np.testing.assert_array_equal(np.load(root / "joints" / f"{index.loc[0, 'traj_id']}.npz")["joints"], joints0)
    assert gen.load_simfall_index(cfg, backend=backend).equals(index)


def test_unstable_simulation_is_retried_and_recorded(artifacts):
    cfg = _cfg({"caucafall": [1, 0]})
    index = gen.generate_simfall(cfg, backend=StandIn(fail_first=1), progress=False)
    assert len(index) == 1
    root = gen.simfall_root(cfg)
    rep = pd.read_csv(root / "report.csv")
    assert rep.to_dict("records") == [{"traj_id": "simfall-caucafall-0000", "attempt": 0,
                                       "reason": "SimulationUnstable: qacc blew up (injected)", "action": "retry"}]
    assert json.loads(index.loc[0, "meta"])["attempt"] == 1
    # every attempt of one of two trajectories fails: it is dropped (not written), recorded, and warned about
    cfg2 = _cfg({"caucafall": [2, 0]}, seed=1)
    with pytest.warns(UserWarning, match="1 trajectories could not be generated"):
        index2 = gen.generate_simfall(cfg2, backend=StandIn(fail_first=cfg2.simfall.max_retries + 1), progress=False)
    assert index2["traj_id"].tolist() == ["simfall-caucafall-0001"]
    rep2 = pd.read_csv(gen.simfall_root(cfg2) / "report.csv")
    assert len(rep2) == cfg2.simfall.max_retries + 1 and rep2["action"].iloc[-1] == "dropped"
    assert not (gen.simfall_root(cfg2) / "contacts" / "simfall-caucafall-0000.json").exists()


def test_no_trajectory_generated_stops_naming_the_report(artifacts):
    from pharl_lib.guards import EmptyStageInput

    cfg = _cfg({"caucafall": [1, 1]}, seed=2)
    with pytest.raises(EmptyStageInput, match=r"^simfall: none of the 2 trajectories could be generated; see .*"
                                               r"simfall/[0-9a-f]+/report\.csv$"):
        gen.generate_simfall(cfg, backend=StandIn(fail_first=99), progress=False)
    rep = pd.read_csv(gen.simfall_root(cfg) / "report.csv")   # the report that says why is written first
    assert set(rep["action"]) == {"retry", "dropped"} and rep["traj_id"].nunique() == 2


def test_seeding_deterministic_and_subjects(artifacts):
    cfg = _cfg({"gmdcsa24": [6, 6]})
    tasks = gen.plan_tasks(cfg)
    assert [t["subject"] for t in tasks[:6]] == ["simfall-gmdcsa24-s00"] * 5 + ["simfall-gmdcsa24-s01"]
    assert [t["subject"] for t in tasks[6:]] == ["simfall-gmdcsa24-s00"] * 5 + ["simfall-gmdcsa24-s01"]
    assert len({t["traj_id"] for t in tasks}) == 12


@pytest.mark.skipif(importlib.util.find_spec("pharl_lib.simfall.scenarios") is None,
                    reason="scenarios module (H1) not present yet")
def test_generate_real_backend(artifacts):
    cfg = _cfg({"le2i": [1, 0]}, width=32)
    cfg.simfall.duration_s = 2.0
    index = gen.generate_simfall(cfg, progress=False)
    assert len(index) == 1 and index.loc[0, "n_frames"] == round(2.0 * index.loc[0, "fps"])
    row = index.iloc[0]
    meta = json.loads(row["meta"])
    assert meta["kind"] == "fall" and meta["in_view"] >= 0.5
    root = gen.simfall_root(cfg)
    c = json.loads((root / "contacts" / f"{row['traj_id']}.json").read_text())
    assert c["records"] and {"group", "t_start", "impulse"} <= set(c["records"][0])
    assert row["head_contact"] == any(r["group"] == "head" for r in c["records"])
    assert 0 <= row["fall_start"] <= row["fall_end"] < row["n_frames"]
    # same seed, same trajectory: regenerating from scratch gives the same frames and joints
    frames0, _ = read_video(root / row["video"])
    joints0 = np.load(root / "joints" / f"{row['traj_id']}.npz")["joints"]
    for sub, ext in (("videos", "mp4"), ("joints", "npz"), ("contacts", "json")):
        (root / sub / f"{row['traj_id']}.{ext}").unlink()
    gen.generate_simfall(cfg, progress=False)
    np.testing.assert_array_equal(read_video(root / row["video"])[0], frames0)
    np.testing.assert_array_equal(np.load(root / "joints" / f"{row['traj_id']}.npz")["joints"], joints0)


# module-level API so spawned workers can import this file as a backend by name
_MODULE_STANDIN = StandIn()
sample_scenario = _MODULE_STANDIN.sample_scenario
simulate = _MODULE_STANDIN.simulate


def test_parallel_workers_match_serial(artifacts):
    counts = {"urfd": [1, 1], "le2i": [1, 0]}
    serial = gen.generate_simfall(_cfg(counts), backend=StandIn(), progress=False)
    cfg2 = load_config("smoke", overrides={"simfall": {"counts": counts, "width": 48, "workers": 2}})
    par = gen.generate_simfall(cfg2, backend=__name__, progress=False)
    pd.testing.assert_frame_equal(serial, par)
    r1, r2 = gen.simfall_root(_cfg(counts)), gen.simfall_root(cfg2)
    for tid in serial["traj_id"]:
        a, _ = read_video(r1 / "videos" / f"{tid}.mp4")
        b, _ = read_video(r2 / "videos" / f"{tid}.mp4")
        np.testing.assert_array_equal(a, b)


def test_subject_domains_group_five_falls_and_five_activities():
    cfg = _cfg({"caucafall": [10, 10], "urfd": [3, 3]})
    tasks = gen.plan_tasks(cfg)
    cauca = [t["subject"] for t in tasks if t["domain"] == "caucafall"]
    urfd = [t["subject"] for t in tasks if t["domain"] == "urfd"]
    assert len(set(cauca)) == 2 and all(cauca.count(s) == 10 for s in set(cauca))
    assert len(set(urfd)) == 6
