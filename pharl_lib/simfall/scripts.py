"""SimFall motion scripts: keyframed joint targets and a scripted pelvis path per activity (paper §4.1).

Daily activities and the motion before a fall are scripted: PD position actuators track keyframed
joint-angle targets (sitting, bending, kneeling, a walking gait, ...) and the assisting support (a soft
weld of the pelvis to a mocap body) follows the pelvis path (walking forward, lowering onto a chair, a
bed or the floor). :func:`build_motion` returns that script in the person frame.
"""
from __future__ import annotations

import numpy as np

from ..physics.humanoid import ANKLE_HEIGHT
from .controller import STAND, Key, ScriptedMotion, leg_pose
from .scenarios import Scenario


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


def build_motion(sc: Scenario, spec, scene) -> tuple[ScriptedMotion, list]:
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
    return ScriptedMotion(keys, origin=origin, heading=heading, walk=walk, stature=H), warn


def _k(key: Key, t: float) -> Key:
    return Key(t, key.pelvis, key.rpy, dict(key.joints))
