"""SimFall scenarios: physics-simulated falls and daily activities (paper §4.1).

How motion is driven. Daily activities and the motion before a fall are scripted: PD position
actuators on every hinge track keyframed joint-angle targets (sitting, bending, kneeling, a walking
gait, ...), and an assisting support, a soft weld of the pelvis to a mocap body, makes the pelvis
follow a scripted path (walking forward, lowering onto a chair, a bed or the floor). Daily activities
keep the support for their whole length, so they cannot fall, and reach the floor, bed or chair
slowly. A fall releases the support at its onset, then the initiation acts: a slip (foot and floor
friction lowered, feet driven out), a trip (the swing shank is stopped while the body keeps its
walking momentum), a push (``xfrc_applied`` pulse on the thorax, 100-200 ms), a collapse (gains
ramped to near zero) or a push off a chair or bed. After the reaction latency (0.1-0.3 s) the
protective response acts: arms reach toward the fall with strength-scaled gains, knees and hips flex
(deeply for knee-first landings), a righting reflex steers the hip and neck targets toward a
world-upright trunk and head during the descent, after which the neck holds the head in line with the
trunk, or the body goes limp (gains near zero, extra joint damping except at the floppy neck). From the
onset the neck's torque is capped at a realistic muscle strength (``NECK_TORQUE``): it carries the
head's weight but not its momentum when the trunk lands, so a head that reaches the floor strikes it.
Controls are updated every 5 steps (10 ms). Which body parts strike and how hard is never scripted:
it is measured by the humanoid's contact sensors (:class:`~pharl_lib.physics.contacts.ContactRecorder`).
The response mix (``RESPONSE_P``) and the neck constants are calibrated with
``benchmarks/simfall_outcomes.py --generator``: about 20-35 % of falls have a head contact, mostly
striking at 1-5 m/s.

Scene contract (``scene.Scene``): ``fps, width, height, asset_xml, worldbody_xml`` (static floor
"floor" and furniture as direct children of ``<worldbody>``), ``furniture`` (name -> {"type", "pos":
[x, y, z_top], "size": [hx, hy, z_top / 2], "yaw"}; local +x is the front, where a seated person faces
and a bed's free long side is), ``area`` (x, y, heading) where the person starts.
"""
from __future__ import annotations

import time as _time
from dataclasses import dataclass, field

import numpy as np

from ..physics.contacts import ContactRecorder
from ..physics.humanoid import (ANKLE_HEIGHT, DEFAULT_FLOOR, JOINT_NAMES, build_humanoid, compose_model_xml,
                                 load_model, site_positions)
from .controller import JIDX, STAND, Controller, Key, Motion, leg_pose

FALL_DIRECTIONS = ("forward", "backward", "left", "right")
INITIATIONS = ("slip", "trip", "push", "collapse", "from_sitting", "from_chair", "from_bed")
RESPONSES = ("none", "late_weak", "early_strong", "knee_first")
ADL_ACTIVITIES = ("walk", "sit_down", "stand_up", "pick_up", "kneel", "crouch", "hop", "lie_down_floor",
                  "lie_down_bed", "sit_floor")
CAUCA_FALLS = ("forward", "backward", "left", "right", "from_sitting")
CAUCA_ADLS = ("walk", "hop", "pick_up", "sit_down", "kneel")
# Protective-response mix per fall direction, order RESPONSES (calibrated with benchmarks/simfall_outcomes.py).
RESPONSE_P = {"forward": (0.06, 0.27, 0.47, 0.20), "backward": (0.06, 0.32, 0.62, 0.0),
              "left": (0.06, 0.27, 0.52, 0.15), "right": (0.06, 0.27, 0.52, 0.15)}
MAX_SPEED = 30.0   # m/s; faster bodies mean the simulation blew up


class SimulationUnstable(RuntimeError):
    """The simulation produced a MuJoCo warning, NaN or exploding velocities; retry with a new seed."""


@dataclass
class Scenario:
    """One SimFall trajectory's script (JSON-serialisable via ``dataclasses.asdict``).

    For falls ``activity`` is the motion before the fall ("stand", "walk", "sit_chair", "sit_bed").
    """

    domain: str
    kind: str                       # "fall" | "adl"
    activity: str
    direction: str | None = None    # forward / backward / left / right (falls)
    initiation: str | None = None   # slip / trip / push / collapse / from_sitting / from_chair / from_bed
    response: str | None = None     # none / late_weak / early_strong / knee_first
    latency: float = 0.2            # s, onset -> protective response
    strength: float = 1.0           # gain multiplier of the protective response
    stature: float = 1.75
    mass: float = 75.0
    sex: str = "male"
    rgba: dict = field(default_factory=dict)
    duration_s: float = 6.0
    seed: int = 0
    onset_s: float | None = None    # fall onset (support release), s
    start: list = field(default_factory=lambda: [0.0, 0.0, 0.0])   # person origin x, y, heading
    furniture: str | None = None    # furniture piece used (sitting, lying)
    action_s: float = 1.0           # ADL: when the action starts, s
    speed: float = 1.0              # walking speed, m/s
    push: float = 0.8               # initiation impulse per kg, m/s
    push_s: float = 0.15            # pulse length, s
    slip_mu: float = 0.08           # slip friction
    collapse_s: float = 0.4         # collapse gain ramp, s


@dataclass
class SimResult:
    """Simulated trajectory sampled at the video frame rate."""

    model_xml: str
    qpos: np.ndarray                # (T_frames, nq)
    joints: np.ndarray              # float32 (T_frames, 17, 3), H36M sites
    contacts: list                  # DESIGN §7 records, source "window"
    fall_interval: tuple | None     # (start_frame, end_frame) or None
    n_steps: int
    sim_seconds: float              # simulated time, s
    fps: float = 30.0
    wall_seconds: float = 0.0
    warnings: list = field(default_factory=list)
    meta: dict = field(default_factory=dict)


# ----------------------------------------------------------------------------------------- sampling

def _u(rng, lo, hi) -> float:
    return float(rng.uniform(lo, hi))


def _pick(rng, items, p=None):
    items = list(items)
    return items[int(rng.choice(len(items), p=p))]


def _furniture_of(scene, kinds) -> list[str]:
    furn = getattr(scene, "furniture", None) or {}
    return sorted(n for n, f in furn.items() if f.get("type") in kinds)


def _clothing(rng) -> dict:
    skin = _pick(rng, [(0.95, 0.8, 0.7), (0.85, 0.68, 0.55), (0.65, 0.47, 0.35), (0.45, 0.3, 0.2)])
    shirt = rng.uniform(0.05, 0.95, 3)
    pants = rng.uniform(0.05, 0.6, 3)
    shoes = rng.uniform(0.0, 0.3, 3)
    return {k: [round(float(x), 3) for x in v] + [1.0] for k, v in
            (("skin", skin), ("shirt", shirt), ("pants", pants), ("shoes", shoes))}


def sample_scenario(domain: str, fall: bool, rng: np.random.Generator, scene, duration_s: float = 6.0,
                    subject_rng: np.random.Generator | None = None, slot: int | None = None) -> Scenario:
    """Draw one scenario for ``domain`` in ``scene``.

    CAUCAFall-like domains use its five falls (forward, backward, left, right, from sitting) and five
    ADLs (walk, hop, pick up, sit down, kneel); ``slot`` (0-4) picks the subject's n-th of them, so each
    subject performs each once. ``subject_rng`` (optional) draws the body and clothing, so a synthetic
    subject keeps them across trajectories; everything else comes from ``rng``.
    """
    body_rng = subject_rng if subject_rng is not None else rng
    sex = "male" if body_rng.random() < 0.5 else "female"
    stature = _u(body_rng, 1.62, 1.95) if sex == "male" else _u(body_rng, 1.50, 1.80)
    mass = float(np.clip(_u(body_rng, 19.0, 31.0) * stature ** 2, 45.0, 110.0))
    clothing = _clothing(body_rng)
    area = list(getattr(scene, "area", (0.0, 0.0, 0.0)))
    sc = Scenario(domain=domain, kind="fall" if fall else "adl", activity="stand", stature=round(stature, 3),
                  mass=round(mass, 2), sex=sex, rgba=clothing, duration_s=float(duration_s),
                  seed=int(rng.integers(0, 2 ** 31 - 1)), start=[float(area[0]), float(area[1]), float(area[2])],
                  speed=_u(rng, 0.8, 1.3), action_s=_u(rng, 0.4, 1.2) * min(1.0, duration_s / 6.0))
    chairs = _furniture_of(scene, ("chair", "sofa"))
    beds = _furniture_of(scene, ("bed", "sofa"))
    if fall:
        if domain == "caucafall":
            what = CAUCA_FALLS[slot % 5] if slot is not None else _pick(rng, CAUCA_FALLS)
            if what == "from_sitting":
                sc.initiation = "from_sitting"
                sc.direction = _pick(rng, ("forward", "left", "right"), [0.5, 0.25, 0.25])
            else:
                sc.direction = what
                inits = {"forward": (("trip", "push", "collapse"), [0.4, 0.4, 0.2]),
                         "backward": (("slip", "push", "collapse"), [0.4, 0.4, 0.2])}.get(
                    what, (("push", "slip", "collapse"), [0.6, 0.2, 0.2]))
                sc.initiation = _pick(rng, *inits)
        else:
            opts = ["slip", "trip", "push", "collapse"] + (["from_chair"] if chairs else []) + (["from_bed"] if beds else [])
            p = np.array([0.22, 0.22, 0.3, 0.14] + [0.08] * (len(opts) - 4))
            sc.initiation = _pick(rng, opts, p / p.sum())
            if sc.initiation == "slip":
                sc.direction = _pick(rng, ("backward", "left", "right"), [0.6, 0.2, 0.2])
            elif sc.initiation == "trip":
                sc.direction = "forward"
            elif sc.initiation in ("from_chair", "from_bed"):
                sc.direction = _pick(rng, ("forward", "left", "right"), [0.5, 0.25, 0.25])
            else:
                sc.direction = _pick(rng, FALL_DIRECTIONS)
        if sc.initiation in ("from_sitting", "from_chair"):
            if chairs:
                sc.furniture, sc.activity = _pick(rng, chairs), "sit_chair"
            else:
                sc.initiation = "collapse"
        elif sc.initiation == "from_bed":
            sc.furniture, sc.activity = _pick(rng, beds), "sit_bed"
        if sc.activity == "stand":   # slips and trips happen while walking; backward pushes and collapses standing
            walks = sc.initiation in ("slip", "trip") or (sc.direction != "backward" and rng.random() < 0.4)
            sc.activity = "walk" if walks else "stand"
        sc.response = _pick(rng, RESPONSES, list(RESPONSE_P[sc.direction]))
        if sc.response == "early_strong":
            sc.latency, sc.strength = _u(rng, 0.10, 0.18), _u(rng, 0.8, 1.5)
        elif sc.response == "late_weak":
            sc.latency, sc.strength = _u(rng, 0.18, 0.30), _u(rng, 0.2, 0.5)
        else:
            sc.latency, sc.strength = _u(rng, 0.10, 0.30), _u(rng, 0.5, 1.2)
        sc.onset_s = _u(rng, 1.0, 2.0) * min(1.0, duration_s / 6.0) + 0.3
        sc.push = _u(rng, 0.6, 1.1)
        sc.push_s = _u(rng, 0.10, 0.20)
        sc.slip_mu = _u(rng, 0.03, 0.10)
        sc.collapse_s = _u(rng, 0.25, 0.6)
    else:
        if domain == "caucafall":
            act = CAUCA_ADLS[slot % 5] if slot is not None else _pick(rng, CAUCA_ADLS)
        else:
            act = _pick(rng, ADL_ACTIVITIES)
        if act in ("sit_down", "stand_up") and not chairs:
            act = "crouch"
        true_beds = _furniture_of(scene, ("bed",))      # a sofa's back rest is in the way of lying back
        if act == "lie_down_bed" and not true_beds:
            act = "lie_down_floor"
        sc.activity = act
        if act in ("sit_down", "stand_up"):
            sc.furniture = _pick(rng, chairs)
        elif act == "lie_down_bed":
            sc.furniture = _pick(rng, true_beds)
    return sc


# ----------------------------------------------------------------------------------------- scripts

def _rot(yaw):
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[c, -s], [s, c]])


def _seat(scene, name, bed=False):
    """(seat point x, y, z_top, facing yaw) of a furniture piece: a chair's or sofa's seat centre; a bed's
    (or sofa's, to lie on) front edge at local +x. The person faces the piece's local +x."""
    f = scene.furniture[name]
    x, y, z = (float(v) for v in f["pos"][:3])
    yaw = float(f.get("yaw", 0.0))
    size = list(f.get("size", [])) + [0.0, 0.0, 0.0]
    hx = float(size[0]) if size[0] > 0 else 0.25
    lx = max(hx - 0.12, 0.0) if bed else 0.0
    p = np.array([x, y]) + _rot(yaw) @ np.array([lx, 0.0])
    return float(p[0]), float(p[1]), z, yaw


def _sit_pose(spec, seat_z):
    """Seated joint targets and hip offset (forward of the feet) for a seat top at ``seat_z``."""
    H = spec.stature
    Ls, Lt = spec.segment_lengths["shank"], spec.segment_lengths["thigh"]
    z = seat_z + 0.042 * H
    c = np.clip((z - ANKLE_HEIGHT * H - Ls) / Lt, -0.5, 0.5)
    k = np.degrees(np.arccos(c))
    x, z2, j = leg_pose(spec, 0.0, k, 0.0)
    j.update(STAND)
    j.update({"l_elbow": 40, "r_elbow": 40, "l_shoulder_y": 15, "r_shoulder_y": 15})
    return x, z, j


def _build_motion(sc: Scenario, spec, scene) -> tuple[Motion, list]:
    """Scripted pre-fall / daily motion in the person frame."""
    H, hh = spec.stature, spec.hip_height
    warn = []
    T = sc.duration_s
    t_a = sc.action_s
    stand = Key(0.0, (0.0, 0.0, hh), (0, 0, 0), dict(STAND))
    origin, heading = sc.start[:2], sc.start[2]
    walk = None
    keys = [stand]
    act = sc.activity

    def at(t, pel, rpy=(0, 0, 0), j=None):
        jj = dict(STAND)
        jj.update(j or {})
        return Key(t, pel, rpy, jj)

    def crouch_key(t, a=35, k=115, p=30, extra=None):
        x, z, j = leg_pose(spec, a, k, p)
        j.update({"abdomen_y": 15, "l_shoulder_y": 45, "r_shoulder_y": 45, "l_elbow": 30, "r_elbow": 30})
        j.update(extra or {})
        return at(t, (x, 0.0, z), (0, p, 0), j)

    if act in ("sit_chair", "sit_down", "stand_up", "sit_bed", "lie_down_bed"):
        bed = act in ("sit_bed", "lie_down_bed")
        sx, sy, sz, yaw = _seat(scene, sc.furniture, bed=bed)
        x, z, j = _sit_pose(spec, sz)
        heading = yaw
        origin = list(np.array([sx, sy]) - _rot(yaw) @ np.array([x, 0.0]))
        seated = at(0.0, (x, 0.0, z), (0, 0, 0), j)
        half = crouch_key(0.0, 15, 70, 35)
        half = Key(0.0, ((half.pelvis[0] + x) / 2, 0.0, (hh + z) / 2 + 0.02 * H), half.rpy, half.joints)
        if act in ("sit_chair", "sit_bed"):
            keys = [seated]
        elif act == "sit_down":
            keys = [stand, _k(stand, t_a), _k(half, t_a + 0.9), _k(seated, t_a + 1.8)]
        elif act == "stand_up":
            keys = [seated, _k(seated, t_a), _k(half, t_a + 0.9), _k(stand, t_a + 1.8)]
        else:   # sit on the front edge, lift the legs, turn onto the bed, lie along it (head to -y)
            s = min(1.0, (T - t_a - 0.3) / 4.6)
            hx = float((list(scene.furniture[sc.furniture].get("size", [])) + [0.5])[0])
            legs_up = dict(j)
            legs_up.update({"l_hip_y": 100, "r_hip_y": 100, "l_knee": 20, "r_knee": 20, "l_shoulder_y": -20,
                            "r_shoulder_y": -20, "l_elbow": 10, "r_elbow": 10})
            up = at(0.0, (x - 0.03 * H, 0.0, z + 0.01 * H), (0, -45, 0), legs_up)
            turn = at(0.0, (x - min(0.1, 0.3 * hx), 0.05, z + 0.015 * H), (0, -55, 60), legs_up)
            lie_j = {"l_hip_y": 5, "r_hip_y": 5, "l_knee": 10, "r_knee": 10, "l_shoulder_x": 15,
                     "r_shoulder_x": 15, "l_elbow": 15, "r_elbow": 15}
            lie = at(0.0, (x - min(0.18, 0.4 * hx), 0.1, sz + 0.064 * H), (0, -88, 90), lie_j)
            keys = [stand, _k(stand, t_a), _k(half, t_a + 0.9 * s), _k(seated, t_a + 1.8 * s),
                    _k(seated, t_a + 2.1 * s), _k(up, t_a + 2.9 * s), _k(turn, t_a + 3.6 * s),
                    _k(lie, t_a + 4.6 * s)]
    elif act == "walk":
        t0 = 0.3
        if sc.kind == "fall":   # trips keep walking; other falls happen as the person slows down
            t1 = T + 2.0 if sc.direction == "forward" else max(sc.onset_s + 0.2, t0 + 1.2)
        else:
            t1 = min(T - 0.6, t0 + 2.5 / sc.speed + 0.5)
        # centre the walk (ADL) or put the fall onset (falls) near the scene's area
        back = sc.speed * (t1 - t0 - 0.5) / 2 if sc.kind == "adl" else 0.8 * sc.speed * max(sc.onset_s - t0, 0.0)
        origin = list(np.array(origin) - _rot(heading) @ np.array([back, 0.0]))
        cyc = float(np.clip(1.1 * H / 1.75, 0.9, 1.3))
        amp = float(np.degrees(np.arcsin(min(0.6, sc.speed * cyc / 4 / (hh)))))
        walk = (t0, t1, sc.speed, cyc, amp)
        keys = [stand]
    elif act == "pick_up":
        x, z, j = leg_pose(spec, 15, 50, 55)
        j.update({"abdomen_y": 30, "thorax_y": 15, "l_shoulder_y": 75, "r_shoulder_y": 60, "l_elbow": 10,
                  "r_elbow": 15, "neck_y": -20})
        bend = at(0.0, (x, 0.0, z), (0, 55, 0), j)
        keys = [stand, _k(stand, t_a), _k(bend, t_a + 1.1), _k(bend, t_a + 1.7), _k(stand, t_a + 2.8)]
    elif act == "crouch":
        c = crouch_key(0.0)
        keys = [stand, _k(stand, t_a), _k(c, t_a + 1.1), _k(c, t_a + 2.2), _k(stand, t_a + 3.3)]
    elif act == "kneel":   # both knees down: shanks swing back onto the floor, ankles plantarflexed
        Ls, Lt = spec.segment_lengths["shank"], spec.segment_lengths["thigh"]
        mid = crouch_key(0.0, 40, 90, 10, {"l_shoulder_y": 25, "r_shoulder_y": 25})
        j = {"l_hip_y": 0, "r_hip_y": 0, "l_knee": 95, "r_knee": 95, "l_ankle_y": -40, "r_ankle_y": -40,
             "l_shoulder_y": 15, "r_shoulder_y": 15, "l_elbow": 25, "r_elbow": 25}
        kneel = at(0.0, (0.95 * Ls, 0.0, Lt + 0.03 * H), (0, 0, 0), j)
        hold = max(t_a + 2.2, T - 2.0)
        keys = [stand, _k(stand, t_a), _k(mid, t_a + 0.8), _k(kneel, t_a + 1.8), _k(kneel, hold)]
        if hold + 1.8 <= T:
            keys += [_k(mid, hold + 0.9), _k(stand, hold + 1.8)]
    elif act == "hop":
        keys = [stand, _k(stand, t_a)]
        t = t_a
        pre = crouch_key(0.0, 15, 40, 10, {"l_shoulder_y": 20, "r_shoulder_y": 20})
        air = at(0.0, (0.0, 0.0, hh + 0.05 * H), (0, 0, 0), {"l_ankle_y": -25, "r_ankle_y": -25,
                                                           "l_shoulder_y": 40, "r_shoulder_y": 40})
        while t + 1.0 < T - 0.5 and len(keys) < 14:
            keys += [_k(pre, t + 0.3), _k(air, t + 0.5), _k(pre, t + 0.75), _k(stand, t + 1.0)]
            t += 1.0
    elif act in ("lie_down_floor", "sit_floor"):
        s = min(1.0, (T - t_a - 0.3) / (4.4 if act == "lie_down_floor" else 2.4))
        c = crouch_key(0.0, 35, 120, 25)
        sit_j = {"l_hip_y": 95, "r_hip_y": 95, "l_knee": 95, "r_knee": 95, "l_ankle_y": 0, "r_ankle_y": 0,
                 "l_shoulder_y": -25, "r_shoulder_y": -25, "l_elbow": 5, "r_elbow": 5}
        sit = at(0.0, (-0.32 * H, 0.0, 0.038 * H), (0, 0, 0), sit_j)
        keys = [stand, _k(stand, t_a), _k(c, t_a + 1.0 * s), _k(sit, t_a + 2.2 * s)]
        if act == "lie_down_floor":
            lie_j = {"l_hip_y": 10, "r_hip_y": 10, "l_knee": 10, "r_knee": 10, "l_shoulder_x": 15,
                     "r_shoulder_x": 15, "l_elbow": 10, "r_elbow": 10}
            lie = at(0.0, (-0.38 * H, 0.0, 0.064 * H), (0, -88, 0), lie_j)
            lie70 = Key(0.0, tuple(0.3 * np.array(sit.pelvis) + 0.7 * np.array(lie.pelvis)),
                        tuple(0.3 * np.array(sit.rpy) + 0.7 * np.array(lie.rpy)), lie_j)
            keys += [_k(sit, t_a + 2.5 * s), _k(lie70, t_a + 3.4 * s), _k(lie, t_a + 4.4 * s)]
    elif act != "stand":
        warn.append(f"unknown activity {act!r}; standing")
    return Motion(keys, origin=origin, heading=heading, walk=walk, stature=H), warn


def _k(key: Key, t: float) -> Key:
    return Key(t, key.pelvis, key.rpy, dict(key.joints))


# ----------------------------------------------------------------------------------------- falls

def _fall_dir(sc: Scenario, heading: float) -> np.ndarray:
    ang = {"forward": 0.0, "left": np.pi / 2, "backward": np.pi, "right": -np.pi / 2}[sc.direction or "forward"]
    return np.array([np.cos(heading + ang), np.sin(heading + ang), 0.0])


NECK_GAIN = {"early_strong": 1.5, "knee_first": 1.5, "late_weak": 2.5}


def _response_targets(sc: Scenario, q_onset: np.ndarray):
    """(joint targets, gain multipliers) of the protective response: arms reach toward the fall, the
    neck turns the head away from it, the trunk curls, the legs flex (knee-first: deep knee flexion)."""
    q = q_onset.copy()
    g = np.full(len(JOINT_NAMES), 0.45)
    d, s = sc.direction or "forward", sc.strength
    if d == "forward":
        arm = {"l_shoulder_y": 95, "r_shoulder_y": 95, "l_shoulder_x": 15, "r_shoulder_x": 15, "l_elbow": 15,
               "r_elbow": 15, "l_wrist_y": -40, "r_wrist_y": -40}
        body = {"neck_y": -40, "abdomen_y": 10}
    elif d == "backward":
        arm = {"l_shoulder_y": -55, "r_shoulder_y": -55, "l_shoulder_x": 35, "r_shoulder_x": 35, "l_elbow": 10,
               "r_elbow": 10}
        body = {"neck_y": 50, "abdomen_y": 15, "thorax_y": 10}
    else:
        near, far = ("l", "r") if d == "left" else ("r", "l")
        sg = 1 if d == "left" else -1
        arm = {f"{near}_shoulder_x": 105, f"{near}_shoulder_y": 20, f"{near}_elbow": 10,
               f"{far}_shoulder_y": 70, f"{far}_elbow": 30}
        body = {"neck_x": 35 * sg, "abdomen_x": 15 * sg, "thorax_x": 10 * sg}
    legs = {"early_strong": (75, 65, 20), "late_weak": (40, 30, 10), "knee_first": (110, 50, -20),
            "none": (0, 0, 0)}[sc.response or "none"]
    arm_gain = {"early_strong": 1.5, "knee_first": 2.0}.get(sc.response, 1.0) * s
    for k, v in arm.items():
        q[JIDX[k]] = np.radians(v if not (k.endswith("elbow") and sc.response == "knee_first") else 5)
        g[JIDX[k]] = arm_gain
    for k, v in body.items():
        q[JIDX[k]] = np.radians(v)
        g[JIDX[k]] = max(0.45, NECK_GAIN.get(sc.response, 1.0) * s) if k.startswith("neck") else max(0.45, s)
    for side in "lr":
        for j, v in zip(("knee", "hip_y", "ankle_y"), legs):
            q[JIDX[f"{side}_{j}"]] = np.radians(v)
            g[JIDX[f"{side}_{j}"]] = 0.6 * s if sc.response != "late_weak" else 0.3
    return q, g


# ----------------------------------------------------------------------------------------- falls in time

# Righting reflex: world-referenced trunk lean (through the hips / lumbar) and head tilt (through the
# neck), as a fraction of the error added to the joint targets each control update. The trunk part acts
# during the descent only (RIGHTING_S after the response, fading out over its last 0.3 s) and never in
# falls off a seat; the head part acts for HEAD_RIGHTING_S (below).
RIGHTING = {"none": 0.0, "late_weak": 0.4, "early_strong": 1.0, "knee_first": 0.8}
HEAD_RIGHTING = {"none": 0.0, "late_weak": 0.8, "early_strong": 1.0, "knee_first": 1.0}
RIGHTING_S = 0.9
# The head part lasts HEAD_RIGHTING_S after the response (fading over its last 0.3 s): then the person
# lies, and the neck holds the head in line with the trunk (neutral targets, gain >= NECK_HOLD) instead
# of straining it against a joint limit toward a world-upright head it cannot reach.
HEAD_RIGHTING_S = 1.0
NECK_HOLD = 0.8
NECK = ("neck_x", "neck_y", "neck_z")
# Neck muscle strength: peak isometric neck flexion / extension / lateral torque of adults is about
# 15-50 N·m, far below the model's nominal actuator limit; from the fall onset the neck's torque is
# capped at NECK_TORQUE per kg·m (0.12 -> 16 N·m for 75 kg, 1.75 m; 9.6 N·m for 50 kg, 1.6 m). That
# holds the head's weight (about 3-8 N·m) while lying, not its momentum when the trunk strikes the floor.
NECK_TORQUE = 0.12
LIMP_DAMPING = 0.04        # passive hinge damping of a limp body, per kg·m
LIMP_NECK_DAMPING = 0.0    # a limp neck keeps only its passive (model) damping: the head whips
SEATED = ("from_sitting", "from_chair", "from_bed")
LEAN = {"forward": 0.35, "backward": 0.0, "left": 0.2, "right": 0.2}   # desired trunk lean forward, rad
_Q = {k: 7 + v for k, v in JIDX.items()}                                # joint -> qpos address


class _Fall:
    """Fall events on the control clock: onset (support release + initiation), then the response."""

    def __init__(self, sc: Scenario, ctl: Controller, motion: Motion, lo, hi):
        import mujoco

        self.sc, self.ctl, self.m, self.d, self.motion = sc, ctl, ctl.m, ctl.d, motion
        self.lo, self.hi = lo, hi
        self.t_on = float(sc.onset_s)
        self.t_resp = self.t_on + sc.latency
        self.fwd = np.array([np.cos(motion.heading), np.sin(motion.heading), 0.0])
        self.fdir = _fall_dir(sc, motion.heading)
        self.started = self.responded = self.held = False
        self.push_end = self.slip_end = np.inf
        m = self.m
        self.slip_geoms = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, g) for g in ("floor", "l_foot", "r_foot")]
        self.slip_geoms = [g for g in self.slip_geoms if g >= 0]
        self.fric0 = m.geom_friction.copy()

    def onset(self, t: float) -> None:
        """Release the support and start the initiation."""
        sc, ctl, M = self.sc, self.ctl, self.ctl.spec.mass
        self.started = True
        self.q_on = self.d.ctrl.copy()
        ctl.support(False)
        F = M * sc.push / sc.push_s
        if sc.activity == "walk" and sc.direction != "forward" and sc.initiation == "push":
            F *= 1.6           # the push must also stop the walking momentum
        self.push_end = t + sc.push_s
        ctl.set_gains(0.3 if sc.response == "none" else 0.45)
        ctl.set_torque_limit(NECK, NECK_TORQUE)
        fdir, init = self.fdir, sc.initiation
        if init == "push":
            ctl.push("thorax", F * fdir)
        elif init == "slip":   # the stance foot (both when standing) slides out under the body
            self.m.geom_friction[self.slip_geoms, 0] = sc.slip_mu
            self.slip_end = t + 0.6
            _, amp, phase = self.motion.walk_state(t)
            feet = ("l_foot", "r_foot") if amp == 0 else (("r_foot",) if np.cos(phase) > 0 else ("l_foot",))
            for f in feet:
                ctl.push(f, -0.8 / len(feet) * F * fdir)
            ctl.push("thorax", 0.8 * F * fdir)
        elif init == "trip":   # the swing leg (hip flexing forward) is stopped
            _, amp, phase = self.motion.walk_state(t)
            swing = "l_shank" if amp == 0 or np.cos(phase) > 0 else "r_shank"
            ctl.push(swing, -0.35 * F * self.fwd)
            ctl.push("thorax", 0.3 * F * fdir)
        elif init == "collapse":
            ctl.push("thorax", 0.3 * F * fdir)
        else:   # from sitting / chair / bed: slides off the seat
            ctl.set_gains(0.3)
            Fs = M * (sc.push + 0.8) / sc.push_s
            ctl.push("thorax", 0.6 * Fs * fdir)
            ctl.push("pelvis", Fs * fdir + np.array([0, 0, 0.3 * Fs]))
        q_resp, self.g_resp = _response_targets(sc, self.q_on)
        self.q_resp = np.clip(q_resp, self.lo, self.hi)
        self.g_post = ctl.gain.copy()

    def update(self, t: float) -> None:
        """Advance pulses, friction, gain ramps and response targets (called every control update)."""
        sc, ctl = self.sc, self.ctl
        if t >= self.push_end:
            ctl.clear_pushes()
            self.push_end = np.inf
        if t >= self.slip_end:
            self.m.geom_friction[:] = self.fric0
            self.slip_end = np.inf
        if sc.initiation == "collapse" and not self.responded:
            u = min(1.0, (t - self.t_on) / max(sc.collapse_s, 1e-3))
            ctl.set_gains(self.g_post * (1 - u) + 0.04 * u)
        if t < self.t_resp:
            return
        if not self.responded:
            self.responded = True
            if sc.response == "none":
                ctl.set_gains(0.03)
                ctl.set_joint_damping(LIMP_DAMPING, LIMP_NECK_DAMPING)
            else:
                ctl.set_gains(self.g_resp * (0.6 if sc.initiation == "collapse" else 1.0))
        if sc.response != "none":
            u = _smoothstep((t - self.t_resp) / 0.15)
            qt = (1 - u) * self.q_on + u * self.q_resp
            fade = min(1.0, max(0.0, (self.t_resp + RIGHTING_S - t) / 0.3))
            c_trunk = 0.0 if sc.initiation in SEATED else RIGHTING[sc.response] * u * fade
            hfade = min(1.0, max(0.0, (self.t_resp + HEAD_RIGHTING_S - t) / 0.3))
            self._righting(qt, c_trunk, HEAD_RIGHTING[sc.response] * u)
            if hfade < 1.0:    # lying: hold the head in line with the trunk (neutral neck)
                if not self.held:
                    self.held = True
                    g = ctl.gain.copy()
                    for j in NECK:
                        g[JIDX[j]] = max(g[JIDX[j]], NECK_HOLD)
                    ctl.set_gains(g)
                for j in NECK:
                    qt[JIDX[j]] *= hfade
            self.d.ctrl[:] = np.clip(qt, self.lo, self.hi)

    def _righting(self, qt, c_trunk, c_head):
        """Add the righting reflex to targets ``qt`` in place (fractions in [0, 1] for trunk and head)."""
        xm, q, fwd = self.d.xmat, self.d.qpos, self.fwd
        left = np.array([-fwd[1], fwd[0], 0.0])
        for body, joints_y, joints_x, lean, c in (
                ("thorax", ("l_hip_y", "r_hip_y"), ("abdomen_x", "thorax_x"), LEAN.get(self.sc.direction, 0.3), c_trunk),
                ("head", ("neck_y",), ("neck_x",), 0.2, c_head)):
            if c <= 0:
                continue
            z = xm[self.ctl.body[body]].reshape(3, 3)[:, 2]
            e_f = lean - np.arcsin(np.clip(z @ fwd, -1, 1))
            e_l = np.arcsin(np.clip(z @ left, -1, 1))
            for j in joints_y:
                qt[JIDX[j]] = q[_Q[j]] + c * e_f
            for j in joints_x:
                qt[JIDX[j]] = q[_Q[j]] + c * e_l / len(joints_x)


def _smoothstep(u):
    u = min(1.0, max(0.0, u))
    return u * u * (3 - 2 * u)


# ----------------------------------------------------------------------------------------- simulate

def _check(d, rec: ContactRecorder) -> str | None:
    """Why the simulation is unstable (MuJoCo warning, NaN, exploding speed), or None."""
    if any(int(x.number) for x in d.warning):
        names = [i for i, x in enumerate(d.warning) if x.number]
        return f"MuJoCo warning(s) {names} (mjtWarning ids) near t={d.time:.3f}s"
    if not (np.isfinite(d.qpos).all() and np.isfinite(d.qvel).all()):
        return f"NaN state at t={d.time:.3f}s"
    v = rec.last_speed()
    if not np.isfinite(v) or v > MAX_SPEED:
        return f"body speed above {MAX_SPEED} m/s at t={d.time:.3f}s"
    return None


def _fall_interval(sc, contacts, fps, T_frames):
    """Frames from the onset (support release) to the end of the impact (last first-strike + 100 ms)."""
    t_on = float(sc.onset_s)
    late = [r for r in contacts if t_on <= r["t_start"] <= t_on + 3.0]
    first = {}
    for r in late:
        if r["group"] in ("head", "trunk"):
            first.setdefault(r["group"], r["t_start"])
    if not first:
        limbs = [r["t_start"] for r in late if not r["body"].endswith("foot")]
        if limbs:
            first["limb"] = min(limbs)
    t_end = max(first.values()) + 0.1 if first else t_on + 1.0
    s = min(int(np.floor(t_on * fps)), T_frames - 1)
    e = min(max(int(np.ceil(t_end * fps)), s + 1), T_frames - 1)
    return (s, e)


CONTROL_EVERY = 5   # steps between control updates (10 ms at dt 2 ms)


def simulate(scenario: Scenario, scene, sim_dt: float = 0.002, frame_fps: float | None = None) -> SimResult:
    """Simulate ``scenario`` in ``scene``; qpos and H36M joints at the video frame rate, §7 contacts.

    Raises :class:`SimulationUnstable` on a MuJoCo warning, NaN or a body faster than 30 m/s.
    """
    import mujoco

    wall0 = _time.perf_counter()
    sc = scenario
    fps = float(frame_fps or getattr(scene, "fps", 30.0))
    spec = build_humanoid(sc.stature, sc.mass, sc.sex, sc.rgba or None)
    w, h = int(getattr(scene, "width", 320)), int(getattr(scene, "height", 240))
    visual = getattr(scene, "visual_xml", None) or (
        f'<visual><global offwidth="{max(w, 64)}" offheight="{max(h, 64)}"/><quality shadowsize="0"/></visual>')
    xml = compose_model_xml(spec, getattr(scene, "worldbody_xml", None) or DEFAULT_FLOOR,
                            getattr(scene, "asset_xml", "") or "", timestep=sim_dt, visual_xml=visual)
    m = load_model(xml)
    d = mujoco.MjData(m)
    ctl = Controller(m, d, spec)
    motion, warnings = _build_motion(sc, spec, scene)
    rec = ContactRecorder(m, capacity=int(sc.duration_s / sim_dt) + 16)

    lo, hi = m.jnt_range[1:, 0], m.jnt_range[1:, 1]
    pos, quat, q = motion.at(0.0)
    d.qpos[:3], d.qpos[3:7] = pos, quat
    d.qpos[7:] = d.ctrl[:] = np.clip(q, lo, hi)
    ctl.support(True, pos, quat)
    mujoco.mj_forward(m, d)

    n_steps = int(round(sc.duration_s / sim_dt))
    T_frames = int(round(sc.duration_s * fps))
    frame_step = np.round(np.arange(T_frames) / fps / sim_dt).astype(int)
    qpos = np.zeros((T_frames, m.nq))
    joints = np.zeros((T_frames, 17, 3), dtype=np.float32)
    fall = _Fall(sc, ctl, motion, lo, hi) if sc.kind == "fall" and sc.onset_s is not None else None
    fi = 0
    for step in range(n_steps + 1):
        if fi < T_frames and step == frame_step[fi]:
            mujoco.mj_kinematics(m, d)
            qpos[fi] = d.qpos
            joints[fi] = site_positions(m, d)
            fi += 1
            bad = _check(d, rec)
            if bad:
                raise SimulationUnstable(bad)
        if step == n_steps:
            break
        if step % CONTROL_EVERY == 0:
            t = d.time
            if fall is None or not fall.started:
                pos, quat, q = motion.at(t)
                d.mocap_pos[ctl.mocap], d.mocap_quat[ctl.mocap] = pos, quat
                d.ctrl[:] = np.clip(q, lo, hi)
                if fall is not None and t >= fall.t_on:
                    fall.onset(t)
            else:
                fall.update(t)
        mujoco.mj_step(m, d)
        rec.record(d)
    bad = _check(d, rec)
    if bad:
        raise SimulationUnstable(bad)
    contacts = rec.descriptors("window", 0.0)
    fint = _fall_interval(sc, contacts, fps, T_frames) if fall is not None else None
    meta = {"humanoid": {"model": "de Leva 16-body capsule", "stature": spec.stature, "mass": spec.mass,
                         "sex": spec.sex},
            "timestep": sim_dt, "integrator": "implicitfast", "friction": 1.0, "solref": [0.02, 1.0],
            "seed": sc.seed, "solver_warnings": [int(x.number) for x in d.warning]}
    return SimResult(model_xml=xml, qpos=qpos, joints=joints, contacts=contacts, fall_interval=fint,
                     n_steps=n_steps, sim_seconds=n_steps * sim_dt, fps=fps,
                     wall_seconds=_time.perf_counter() - wall0, warnings=warnings, meta=meta)


@dataclass
class MinimalScene:
    """Stand-in scene (floor, optional chair and bed boxes) with the fields of ``scene.Scene``; for tests
    and benchmarks that must not depend on the renderer's rooms."""

    domain: str = "caucafall"
    fps: float = 20.0
    width: int = 64
    height: int = 48
    asset_xml: str = ""
    worldbody_xml: str = ""
    furniture: dict = field(default_factory=dict)
    area: tuple = (0.0, 0.0, 0.0)
    lighting: dict = field(default_factory=dict)
    camera_noise: dict = field(default_factory=dict)
    meta: dict = field(default_factory=dict)


def minimal_scene(domain: str = "caucafall", chair: bool = True, bed: bool = True, fps: float = 20.0) -> MinimalScene:
    """A floor with an optional chair (seat 0.45 m, facing -y) at (1.2, 0.8) and bed (top 0.5 m, free side
    at +x) at (-1.5, 1.2)."""
    geoms = ['<light name="sun" pos="0 0 4" dir="0 0 -1" directional="true"/>',
             '<geom name="floor" type="plane" size="10 10 0.1" rgba="0.6 0.6 0.6 1"/>',
             '<camera name="cam" pos="0 -5 1.6" xyaxes="1 0 0 0 0.3 1"/>']
    furn = {}
    if chair:
        furn["chair"] = {"type": "chair", "pos": [1.2, 0.8, 0.45], "size": [0.22, 0.22, 0.225], "yaw": -np.pi / 2}
        geoms.append('<geom name="chair" type="box" pos="1.2 0.8 0.225" size="0.22 0.22 0.225" euler="0 0 -1.5708"/>')
    if bed:
        furn["bed"] = {"type": "bed", "pos": [-1.5, 1.2, 0.5], "size": [0.5, 1.0, 0.25], "yaw": 0.0}
        geoms.append('<geom name="bed" type="box" pos="-1.5 1.2 0.25" size="0.5 1.0 0.25"/>')
    return MinimalScene(domain=domain, fps=fps, worldbody_xml="\n".join(geoms), furniture=furn, area=(0.0, 0.0, 0.0))
