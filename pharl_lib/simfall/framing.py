"""Where a SimFall camera stands and where the scenario's path runs, so that the path is clear and in view.

:func:`place_camera` draws a camera mount of the domain's kind (high corner, level, orbit, wall);
:func:`plan_path` then picks the start heading (and shifts the start along it) so that the path a scenario
may take (:data:`PATH_BEHIND` behind to :data:`PATH_AHEAD` ahead, :data:`PATH_SIDE` to a side) avoids walls
and furniture footprints and stays inside the image, and re-aims the camera at the path's middle. Footprints
are yawed rectangles in the floor plane (:func:`rect_dist`). Used by :func:`.scene.sample_scene`.
"""
from __future__ import annotations

import math

import numpy as np

from ..physics.render import look_at


def rect_dist(p: np.ndarray, centre: np.ndarray, yaw: float, half: tuple) -> float:
    """Distance from point ``p`` (x, y) to a yawed rectangle footprint (0 inside)."""
    d = np.asarray(p, dtype=float) - centre
    c, s = math.cos(yaw), math.sin(yaw)
    lx, ly = c * d[0] + s * d[1], -s * d[0] + c * d[1]
    return math.hypot(max(abs(lx) - half[0], 0.0), max(abs(ly) - half[1], 0.0))


def seg_rect_dist(a: np.ndarray, b: np.ndarray, centre: np.ndarray, yaw: float, half: tuple) -> float:
    """Approximate distance from segment a-b to a footprint (sampled along the segment)."""
    return min(rect_dist(a + t * (b - a), centre, yaw, half) for t in np.linspace(0.0, 1.0, 24))


def place_camera(dom: dict, rng: np.random.Generator, hx: float, hy: float, area: np.ndarray,
                 aspect: float | None = None) -> dict:
    """A camera mount of the domain's ``dom["camera"]`` spec, aimed at the start ``area``. A level camera
    with a ``pitch_deg`` range looks that many degrees down; a spec with an ``hfov`` range (horizontal
    degrees) gets the vertical field of view of the frame's ``aspect``."""
    cam = dom["camera"]
    mode = cam["mode"]
    margin = 0.2
    z = float(rng.uniform(*cam["height"]))
    if mode == "corner":
        sx, sy = rng.choice([-1.0, 1.0], 2)
        pos = np.array([sx * (hx - margin), sy * (hy - margin), z])
    elif mode == "wall":
        side = int(rng.integers(4))
        t = float(rng.uniform(-0.6, 0.6))
        pos = [np.array([hx - margin, t * hy, z]), np.array([-hx + margin, t * hy, z]),
               np.array([t * hx, hy - margin, z]), np.array([t * hx, -hy + margin, z])][side]
    else:  # "level" / "orbit": a distance and an azimuth from the activity area
        d = float(rng.uniform(*cam["distance"]))
        if mode == "level":
            az = float(rng.choice([0.0, 0.5 * np.pi, np.pi, 1.5 * np.pi]) + rng.uniform(-0.35, 0.35))
        else:
            az = float(rng.uniform(0, 2 * np.pi))
        pos = np.array([area[0] + d * math.cos(az), area[1] + d * math.sin(az), z])
    pos[0] = np.clip(pos[0], -hx + margin, hx - margin)
    pos[1] = np.clip(pos[1], -hy + margin, hy - margin)
    pos[:2] += rng.uniform(-0.1, 0.1, 2)                     # pose jitter
    pos[:2] = np.clip(pos[:2], [-hx + 0.1, -hy + 0.1], [hx - 0.1, hy - 0.1])
    if mode == "level" and "pitch_deg" in cam:
        pitch = -math.radians(float(rng.uniform(*cam["pitch_deg"])))
        horiz = float(np.linalg.norm(area[:2] - pos[:2]))
        target = np.array([area[0], area[1], z + horiz * math.tan(pitch)])
    elif mode == "level":
        pitch = math.radians(float(rng.uniform(-1, 1) * cam.get("pitch_jitter_deg", 2.0)))
        horiz = float(np.linalg.norm(area[:2] - pos[:2]))
        target = np.array([area[0], area[1], z + horiz * math.tan(pitch)])
    else:
        target = np.array([area[0], area[1], cam["target_z"]])
    target[:2] += rng.uniform(-0.25, 0.25, 2)                # aim jitter
    if "hfov" in cam:
        h = math.radians(float(rng.uniform(*cam["hfov"])))
        fovy = math.degrees(2 * math.atan(math.tan(h / 2) / float(aspect or 4 / 3)))
    else:
        fovy = float(rng.uniform(*cam["fovy"]))
    xax, yax = look_at(pos, target)
    return {"mode": mode, "pos": pos, "target": target, "fovy": fovy, "xaxis": xax, "yaxis": yax}


# The path a scenario may use along its heading, relative to the start (m), as scripts.py scripts it: an
# ADL walk is centred on the start (about +-1.3 m), a walk that ends in a fall starts up to about 2.1 m
# behind so that the fall happens near the start; the fall itself needs up to about 1.8 m ahead or to a side.
PATH_BEHIND, PATH_AHEAD, PATH_SIDE = 2.2, 2.0, 1.3


def _rect_dist_many(P: np.ndarray, centre: np.ndarray, yaw: float, half: tuple) -> np.ndarray:
    d = P - centre
    c, s = math.cos(yaw), math.sin(yaw)
    lx, ly = c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1]
    return np.hypot(np.maximum(np.abs(lx) - half[0], 0.0), np.maximum(np.abs(ly) - half[1], 0.0))


def free_run(o: np.ndarray, u: np.ndarray, hx: float, hy: float, footprints, wall_margin: float = 0.45,
              furn_margin: float = 0.35, far: float = 6.0) -> float:
    """Free distance from ``o`` along unit ``u`` before a wall (less a margin) or a furniture footprint."""
    t = far
    for k, h in ((0, hx - wall_margin), (1, hy - wall_margin)):
        if abs(u[k]) > 1e-9:
            t = min(t, max(0.0, ((h if u[k] > 0 else -h) - o[k]) / u[k]))
    if footprints and t > 0:
        ss = np.arange(0.0, t + 1e-9, 0.1)
        P = o[None] + ss[:, None] * u[None]
        hit = np.zeros(len(ss), dtype=bool)
        for c, yaw, half in footprints:
            hit |= _rect_dist_many(P, c, yaw, half) < furn_margin
        if hit.any():
            t = float(ss[int(np.argmax(hit))])
    return float(t)


def _aim(cam: dict, target_xy: np.ndarray, target_z: float | None) -> dict:
    """The camera dict re-aimed at ``target_xy`` (level cameras keep their pitch)."""
    pos = cam["pos"]
    if target_z is None:          # level camera: keep the pitch
        old_h = max(float(np.linalg.norm(cam["target"][:2] - pos[:2])), 1e-6)
        slope = (cam["target"][2] - pos[2]) / old_h
        target_z = pos[2] + slope * float(np.linalg.norm(target_xy - pos[:2]))
    target = np.array([target_xy[0], target_xy[1], target_z])
    if np.linalg.norm(target[:2] - pos[:2]) < 0.3:
        return cam
    xax, yax = look_at(pos, target)
    return {**cam, "target": target, "xaxis": xax, "yaxis": yax}


def _visible(cam: dict, pts: np.ndarray, aspect: float, margin: float = 0.9) -> np.ndarray:
    """Whether world points (n, 3) fall inside the central ``margin`` of the image of camera ``cam``."""
    zax = np.cross(cam["xaxis"], cam["yaxis"])
    d = pts - cam["pos"]
    px, py, depth = d @ cam["xaxis"], d @ cam["yaxis"], -(d @ zax)
    tan = math.tan(math.radians(cam["fovy"]) / 2)
    with np.errstate(divide="ignore", invalid="ignore"):
        u = px / (depth * tan * aspect)
        v = py / (depth * tan)
    return (depth > 0.5) & (np.abs(u) < margin) & (np.abs(v) < margin)


def plan_path(dom, rng, hx, hy, area, heading0, cam, footprints, aspect, n_cand: int = 24):
    """Pick the heading (and shift the start along it, up to 1 m) so the scenario's path fits the room, avoids
    furniture and stays in view; re-aim the camera at the path's middle. Returns (area, heading, cam)."""
    target_z = None if cam["mode"] == "level" else float(cam["target"][2])
    best = None
    for k in range(n_cand):
        h = heading0 + 2 * np.pi * k / n_cand
        u = np.array([math.cos(h), math.sin(h)])
        ahead, behind = free_run(area, u, hx, hy, footprints), free_run(area, -u, hx, hy, footprints)
        lo, hi = PATH_BEHIND - behind, ahead - PATH_AHEAD            # feasible shifts
        shift = float(np.clip(np.clip(0.0, lo, hi) if lo <= hi else 0.5 * (lo + hi), -1.0, 1.0))
        o = area + shift * u
        a, b = ahead - shift, behind + shift
        n = np.array([-u[1], u[0]])
        side = min(free_run(o, n, hx, hy, footprints), free_run(o, -n, hx, hy, footprints))
        mid = o + u * 0.5 * (PATH_AHEAD - PATH_BEHIND)
        c = _aim(cam, mid, target_z)
        ss = np.linspace(-PATH_BEHIND, PATH_AHEAD, 9)
        pts = np.concatenate([np.c_[o[0] + ss * u[0], o[1] + ss * u[1], np.full(9, z)] for z in (0.15, 1.0)])
        vis = float(_visible(c, pts, aspect).mean())
        score = (min(a, PATH_AHEAD) / PATH_AHEAD + min(b, PATH_BEHIND) / PATH_BEHIND
                 + 0.5 * min(side, PATH_SIDE) / PATH_SIDE + 1.5 * vis)
        if best is None or score > best[0] + 1e-9:
            best = (score, o, h, c)
    _, o, h, c = best
    return o, float(math.atan2(math.sin(h), math.cos(h))), c
