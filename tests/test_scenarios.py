"""SimFall scenarios: sampling, determinism, physics-derived outcomes, instability detection."""
import dataclasses
import json

import numpy as np
import pytest

from pharl_lib.simfall.scenarios import (ADL_ACTIVITIES, CAUCA_ADLS, FALL_DIRECTIONS, INITIATIONS, RESPONSES,
                                         sample_scenario)
from pharl_lib.simfall.scene import minimal_scene
from pharl_lib.simfall.episode import SimulationUnstable, simulate
from pharl_lib.physics.humanoid import build_humanoid
from pharl_lib.seeding import rng

DUR = 4.0


def _scenario(domain, fall, i, seed=0):
    scene = minimal_scene(domain)
    return sample_scenario(domain, fall, rng(seed, "test", domain, i, fall), scene, duration_s=DUR), scene


def test_sampling_is_deterministic_serialisable_and_in_range():
    for i in range(30):
        for dom in ("caucafall", "le2i"):
            for fall in (True, False):
                a, scene = _scenario(dom, fall, i)
                b, _ = _scenario(dom, fall, i)
                assert a == b
                json.dumps(dataclasses.asdict(a))
                assert 1.50 <= a.stature <= 1.95 and 45 <= a.mass <= 110
                build_humanoid(a.stature, a.mass, a.sex, a.rgba)
                if fall:
                    assert a.kind == "fall" and a.direction in FALL_DIRECTIONS and a.initiation in INITIATIONS
                    assert a.response in RESPONSES and 0.1 <= a.latency <= 0.3 and 0 < a.onset_s < DUR - 1.5
                    if dom == "caucafall":
                        assert a.initiation == "from_sitting" or a.initiation in ("slip", "trip", "push", "collapse")
                else:
                    assert a.kind == "adl" and a.activity in (CAUCA_ADLS if dom == "caucafall" else ADL_ACTIVITIES)


def test_same_seed_same_trajectory_and_result_shapes():
    sc, scene = _scenario("le2i", True, 1)
    r1, r2 = simulate(sc, scene), simulate(sc, scene)
    np.testing.assert_array_equal(r1.joints, r2.joints)
    assert r1.contacts == r2.contacts and r1.fall_interval == r2.fall_interval
    T = int(round(DUR * scene.fps))
    assert r1.joints.dtype == np.float32 and r1.joints.shape == (T, 17, 3)
    assert r1.qpos.shape[0] == T and r1.n_steps == int(round(DUR / 0.002))
    s, e = r1.fall_interval
    assert 0 <= s < e < T and s == int(np.floor(sc.onset_s * scene.fps))
    assert all(r["source"] == "window" and r["t_end"] <= DUR + 1e-9 for r in r1.contacts)
    assert "<worldbody>" in r1.model_xml and 'name="floor"' in r1.model_xml


def _max_speed(res, groups, after=0.05):
    v = [c["approach_speed"] for c in res.contacts if c["group"] in groups and c["t_start"] > after]
    return max(v) if v else 0.0


def test_falls_and_adls_differ_in_ground_truth_contacts():
    fall_speeds, adl_speeds, adl_heights = [], [], []
    for i, direction in enumerate(FALL_DIRECTIONS):
        sc, scene = _scenario("le2i", True, 10 + i)
        sc.activity, sc.initiation, sc.furniture, sc.direction = "stand", "push", None, direction
        sc.response = "none"            # limp: the upper bound on severity
        r = simulate(sc, scene)
        fall_speeds.append(_max_speed(r, ("head", "trunk"), sc.onset_s))
        assert r.joints[-1, 0, 2] < 0.35                 # the pelvis ends near the floor
    for act in ("walk", "pick_up", "sit_down", "lie_down_floor"):
        sc, scene = _scenario("le2i", False, 0)
        sc.activity, sc.furniture = act, ("chair" if act == "sit_down" else None)
        sc.duration_s = 6.0
        r = simulate(sc, scene)
        assert r.fall_interval is None
        adl_speeds.append(_max_speed(r, ("head", "trunk")))
        adl_heights.append(float(r.joints[:, 10, 2].min()))
    assert np.median(fall_speeds) > 1.5 and min(fall_speeds) > 0.5   # falls strike with trunk or head
    assert max(adl_speeds) < 1.0             # controlled daily contacts are slow
    assert min(adl_heights[:3]) > 0.7        # walking, picking up and sitting keep the head high


def test_unstable_simulation_raises():
    sc, scene = _scenario("le2i", True, 2)
    sc.initiation, sc.activity, sc.push = "push", "stand", 1e4     # absurd push: exploding velocities
    with pytest.raises(SimulationUnstable, match="speed|warning"):
        simulate(sc, scene)
    sc.push = float("nan")                                          # NaN force
    with pytest.raises(SimulationUnstable):
        simulate(sc, scene)


def test_caucafall_slots_cover_its_activities_and_subject_keeps_body():
    scene = minimal_scene("caucafall")
    falls = [sample_scenario("caucafall", True, rng(0, "f", k), scene, slot=k, subject_rng=rng(0, "subj"))
             for k in range(5)]
    adls = [sample_scenario("caucafall", False, rng(0, "a", k), scene, slot=k, subject_rng=rng(0, "subj"))
            for k in range(5)]
    assert [f.direction for f in falls[:4]] == ["forward", "backward", "left", "right"]
    assert falls[4].initiation == "from_sitting" and falls[4].activity == "sit_chair"
    assert [a.activity for a in adls] == list(CAUCA_ADLS)
    assert len({(s.stature, s.mass, s.sex, str(s.rgba)) for s in falls + adls}) == 1


def test_fall_onset_caps_neck_torque_at_muscle_strength(monkeypatch):
    """The real simulation's fall onset caps the neck (and nothing else) at NECK_TORQUE per kg·m, and the
    neck's actuator torque stays within that cap for the rest of the fall."""
    from pharl_lib.simfall import falls as F
    from pharl_lib.simfall import episode as S

    seen = {}

    class Spy(F.Fall):
        def onset(self, t):
            seen["before"] = self.m.actuator_forcerange.copy()
            super().onset(t)
            seen["after"] = self.m.actuator_forcerange.copy()
            seen["torque"] = []

        def update(self, t):
            super().update(t)
            seen["torque"].append(np.abs(self.d.actuator_force[neck]).max())

    monkeypatch.setattr(S, "Fall", Spy)
    sc, scene = _scenario("le2i", True, 0)
    sc.response = "early_strong"                               # the strongest neck gains
    neck = [F.JIDX[j] for j in F.NECK]
    S.simulate(sc, scene)
    cap = F.NECK_TORQUE * sc.mass * sc.stature
    assert 8.0 < cap < 30.0                                    # adult neck strength, N·m, above the head's weight
    assert (seen["before"][neck, 1] > cap).all()               # not capped before the onset ...
    np.testing.assert_allclose(seen["after"][neck], [[-cap, cap]] * 3)   # ... capped by it
    rest = [i for i in range(len(seen["after"])) if i not in neck]
    np.testing.assert_array_equal(seen["after"][rest], seen["before"][rest])
    assert len(seen["torque"]) > 100 and max(seen["torque"]) <= cap + 1e-6


def test_head_contacts_of_falls_are_mostly_strikes():
    """Falls whose head reaches the floor mostly strike it at 1-5 m/s (docs/physics.md §4: 2.91 ± 0.86 m/s)
    instead of a lying body's head settling slowly onto the floor; head contact stays in 10-40 % of falls."""
    head, n = [], 40
    for i in range(n):
        dom = ("caucafall", "gmdcsa24", "le2i", "urfd")[i % 4]
        scene = minimal_scene(dom)
        sc = sample_scenario(dom, True, rng(3, "test-head", dom, i), scene)
        v = [c["approach_speed"] for c in simulate(sc, scene).contacts if c["group"] == "head"]
        if v:
            head.append(max(v))
    head = np.array(head)
    assert 0.1 * n <= len(head) <= 0.4 * n
    assert np.mean((head >= 1.0) & (head <= 5.0)) > 0.5, np.round(head, 2)
