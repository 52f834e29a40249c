"""SimFall scenes: rooms, furniture, lights and a camera per domain (paper §4.1).

The four domains mirror the capture conditions of the public datasets (``docs/datasets.md``):

======== ===== ============ ===========================================================================
domain   fps   aspect       camera / room
======== ===== ============ ===========================================================================
le2i     25    4:3          high corner camera looking down; coffee room / home / office / lecture room
urfd     30    4:3          camera about 1 m high, optical axis parallel to the floor; office or home
caucafall 20   4:3 [1]      several camera angles per subject (azimuth, height); home rooms
gmdcsa24 30/15 16:9 or 4:3  wall camera in a bedroom with a bed; day and night lighting (night clips are
                            ~15 fps in the real data)
======== ===== ============ ===========================================================================

[1] CAUCAFall's resolution is not documented (docs/datasets.md §3d); 4:3 is assumed.

Coordinates: z up, floor at z = 0, metres. Every static geom (floor, walls, furniture) is a direct child of
``<worldbody>`` so it takes part in contacts; the ceiling does not collide. The floor plane is named
``floor``. Furniture (``Scene.furniture``: name -> ``{"type", "pos": [x, y, z_top], "size": [hx, hy, z_top/2],
"yaw"}``) stands with its back to a wall; in its local frame +x is the *front* facing the room (where a
seated person faces), chair and sofa back rests are at -x, a bed's long side runs along the wall (local y,
headboard at -y) and its free long side is at +x; ``yaw`` rotates local to world about z. Geoms are named
``<piece>_<part>`` (e.g. ``chair0_top``), walls ``wall_px`` ... .

:func:`sample_scene` draws everything from the generator it is given; ``room_rng`` (optional) draws the
room (size, colours, furniture), so trajectories of one synthetic subject can share a room while camera,
lighting and noise still vary per trajectory. The start ``area`` (x, y, heading) is chosen so that the
path a scenario may take (about 2.2 m behind to 2.0 m ahead along the heading) is free of walls and
furniture and in view, and the camera aims at that path. A scenario acting at a piece of furniture is
kept in view with :func:`aim_camera` at :func:`focus_point` (the generator does this).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..physics.render import look_at

# Per-domain parameters. Like the real datasets, a domain films in a few rooms (``n_rooms``; None: one
# room per synthetic subject, as CAUCAFall and GMDCSA-24 film each subject at home) from a few fixed
# camera mounts per room (``n_mounts``): backgrounds recur across trajectories, so telling trajectories
# apart by the room alone is no shortcut. Camera ``mode``: "corner" (high corner, looking down), "level" (about 1 m high,
# parallel to the floor), "orbit" (any azimuth around the activity area, varied height), "wall".
DOMAINS: dict[str, dict] = {
    "le2i": {
        "n_rooms": 4, "n_mounts": 2,
        "fps": 25.0, "aspects": [(4, 3)], "aspect_p": [1.0],
        "rooms": ["coffee_room", "home", "office", "lecture_room"],
        "room_half": ((2.6, 3.4), (2.4, 3.2)),
        "camera": {"mode": "corner", "height": (2.35, 2.75), "fovy": (56.0, 66.0), "target_z": 0.6},
        "night_p": 0.0, "noise_day": (0.012, 0.03), "noise_night": (0.03, 0.05),
        "furniture": {"coffee_room": ["table", "chair", "chair", "sofa"], "home": ["sofa", "chair", "table"],
                      "office": ["table", "chair", "chair"], "lecture_room": ["table", "table", "chair", "chair"]},
    },
    "urfd": {
        "n_rooms": 2, "n_mounts": 2,
        "fps": 30.0, "aspects": [(4, 3)], "aspect_p": [1.0],
        "rooms": ["office", "home"],
        "room_half": ((3.6, 4.4), (3.0, 3.8)),
        "camera": {"mode": "level", "height": (0.9, 1.1), "fovy": (50.0, 58.0), "distance": (3.6, 4.4),
                   "pitch_jitter_deg": 2.0},
        "night_p": 0.0, "noise_day": (0.006, 0.018), "noise_night": (0.03, 0.05),
        "furniture": {"office": ["chair", "table"], "home": ["bed", "chair"]},
    },
    "caucafall": {
        "n_rooms": None, "n_mounts": 5,
        "fps": 20.0, "aspects": [(4, 3)], "aspect_p": [1.0],
        "rooms": ["home"],
        "room_half": ((2.8, 3.6), (2.8, 3.6)),
        "camera": {"mode": "orbit", "height": (1.5, 2.5), "fovy": (55.0, 65.0), "distance": (2.8, 3.8),
                   "target_z": 0.6},
        "night_p": 0.15, "noise_day": (0.01, 0.025), "noise_night": (0.03, 0.05),
        "furniture": {"home": ["chair", "sofa", "table"]},
    },
    "gmdcsa24": {
        "n_rooms": 4, "n_mounts": 1,
        "fps": 30.0, "night_fps": 15.0, "aspects": [(16, 9), (4, 3)], "aspect_p": [0.5, 0.5],
        "rooms": ["bedroom"],
        "room_half": ((2.8, 3.4), (2.6, 3.2)),
        "camera": {"mode": "wall", "height": (1.8, 2.4), "fovy": (55.0, 66.0), "target_z": 0.6},
        "night_p": 0.35, "noise_day": (0.01, 0.025), "noise_night": (0.03, 0.05),
        "furniture": {"bedroom": ["bed", "chair", "table"]},
    },
}

WALL_HEIGHT = 2.8
CLEAR_RADIUS = 1.3   # metres from the start position to the nearest furniture footprint (falls need room)

# Half-extent ranges of each furniture type's main part, and its top-surface height range.
_FURN = {
    "chair": {"half": ((0.2, 0.24), (0.2, 0.24)), "top": (0.42, 0.48)},
    "sofa": {"half": ((0.38, 0.45), (0.8, 1.0)), "top": (0.38, 0.45)},
    "table": {"half": ((0.35, 0.45), (0.5, 0.7)), "top": (0.72, 0.78)},
    "bed": {"half": ((0.45, 0.7), (0.95, 1.05)), "top": (0.45, 0.6)},   # long side along the wall
}

_FLOOR_PALETTE = [(0.55, 0.42, 0.3), (0.7, 0.6, 0.45), (0.45, 0.45, 0.47), (0.75, 0.73, 0.7), (0.35, 0.28, 0.22),
                  (0.6, 0.62, 0.58), (0.5, 0.35, 0.3)]
_WALL_PALETTE = [(0.85, 0.84, 0.8), (0.8, 0.78, 0.7), (0.75, 0.8, 0.82), (0.86, 0.82, 0.76), (0.7, 0.72, 0.68),
                 (0.82, 0.76, 0.7), (0.78, 0.82, 0.76)]
_FURN_PALETTE = [(0.45, 0.3, 0.2), (0.3, 0.3, 0.32), (0.6, 0.45, 0.3), (0.25, 0.3, 0.45), (0.55, 0.2, 0.2),
                 (0.7, 0.7, 0.68), (0.3, 0.42, 0.3), (0.2, 0.2, 0.2)]


@dataclass
class Scene:
    """One rendered room: MJCF fragments plus the facts scenarios need (furniture, start area)."""

    domain: str
    fps: float
    width: int
    height: int
    asset_xml: str                  # children of <asset>
    worldbody_xml: str              # children of <worldbody>: floor, walls, furniture, lights, camera "cam"
    furniture: dict = field(default_factory=dict)   # name -> {type, pos [x, y, z_top], size [half-extents], yaw}
    area: tuple = (0.0, 0.0, 0.0)   # (x, y, heading rad) where the person starts
    lighting: str = "day"           # "day" | "night"
    camera_noise: float = 0.01      # sensor-noise std as a fraction of full scale
    meta: dict = field(default_factory=dict)


def _f(x: float) -> str:
    return f"{float(x):.4g}"


def _vec(v) -> str:
    return " ".join(_f(x) for x in v)


def _jitter_colour(rng: np.random.Generator, base, amount: float = 0.06) -> np.ndarray:
    return np.clip(np.asarray(base, dtype=float) + rng.uniform(-amount, amount, 3), 0.02, 0.98)


def _even(x: float) -> int:
    return max(2, int(round(x / 2.0)) * 2)


def _yaw_quat(yaw: float) -> tuple:
    return (math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2))


def _room_textures(rng: np.random.Generator) -> tuple[str, dict]:
    """Asset XML for the floor, walls and furniture materials (MuJoCo builtin textures, random colours)."""
    floor_base = _jitter_colour(rng, _FLOOR_PALETTE[rng.integers(len(_FLOOR_PALETTE))])
    floor_kind = str(rng.choice(["checker", "gradient", "flat"], p=[0.5, 0.25, 0.25]))
    floor_alt = np.clip(floor_base * rng.uniform(0.75, 0.92), 0, 1)
    tile = float(rng.uniform(0.3, 0.8))                      # tile size in metres
    wall_base = _jitter_colour(rng, _WALL_PALETTE[rng.integers(len(_WALL_PALETTE))], 0.04)
    wall_kind = str(rng.choice(["flat", "gradient"], p=[0.7, 0.3]))
    furn = [_jitter_colour(rng, _FURN_PALETTE[i]) for i in rng.permutation(len(_FURN_PALETTE))[:4]]
    tex_n = 32
    xml = [
        f'<texture name="tex_floor" type="2d" builtin="{floor_kind}" rgb1="{_vec(floor_base)}" '
        f'rgb2="{_vec(floor_alt)}" width="{tex_n}" height="{tex_n}"/>',
        f'<material name="mat_floor" texture="tex_floor" texrepeat="{_f(1 / tile)} {_f(1 / tile)}" texuniform="true" '
        f'reflectance="0" specular="0.1" shininess="0.1"/>',
        f'<texture name="tex_wall" type="2d" builtin="{wall_kind}" rgb1="{_vec(wall_base)}" '
        f'rgb2="{_vec(wall_base * 0.85)}" width="{tex_n}" height="{tex_n}"/>',
        f'<material name="mat_wall" texture="tex_wall" texrepeat="1 1" reflectance="0" specular="0.05"/>',
        f'<material name="mat_ceiling" rgba="{_vec(np.clip(wall_base * 1.05, 0, 1))} 1" reflectance="0" specular="0"/>',
    ]
    for i, c in enumerate(furn):
        xml.append(f'<material name="mat_furn{i}" rgba="{_vec(c)} 1" reflectance="0" specular="0.2"/>')
    info = {"floor": {"builtin": floor_kind, "rgb": floor_base.round(3).tolist(), "tile_m": round(tile, 3)},
            "wall": {"builtin": wall_kind, "rgb": wall_base.round(3).tolist()}}
    return "\n".join(xml), info


def _box(name: str, centre, half, yaw: float, material: str, collide: bool = True) -> str:
    flags = "" if collide else ' contype="0" conaffinity="0"'
    return (f'<geom name="{name}" type="box" pos="{_vec(centre)}" size="{_vec(half)}" '
            f'quat="{_vec(_yaw_quat(yaw))}" material="{material}"{flags}/>')


def _furniture_geoms(name: str, kind: str, x: float, y: float, yaw: float, half: tuple, top: float,
                     material: str) -> list[str]:
    """Box geoms of one piece of furniture; ``half`` = (hx, hy) of its main part, ``top`` its surface height."""
    c, s = math.cos(yaw), math.sin(yaw)

    def world(lx, ly, z):
        return (x + c * lx - s * ly, y + s * lx + c * ly, z)

    hx, hy = half
    out = []
    if kind in ("chair", "table"):
        th = 0.025 if kind == "chair" else 0.02
        out.append(_box(f"{name}_top", world(0, 0, top - th), (hx, hy, th), yaw, material))
        leg = 0.02 if kind == "chair" else 0.025
        lh = (top - 2 * th) / 2
        for i, (sx, sy) in enumerate(((1, 1), (1, -1), (-1, 1), (-1, -1))):
            out.append(_box(f"{name}_leg{i}", world(sx * (hx - leg), sy * (hy - leg), lh), (leg, leg, lh), yaw, material))
        if kind == "chair":
            bh = 0.22
            out.append(_box(f"{name}_back", world(-hx + 0.015, 0, top + bh), (0.015, hy, bh), yaw, material))
    elif kind == "sofa":
        sh = top / 2
        out.append(_box(f"{name}_seat", world(0, 0, sh), (hx, hy, sh), yaw, material))
        bh = (top + 0.4) / 2
        out.append(_box(f"{name}_back", world(-hx - 0.08, 0, bh), (0.08, hy + 0.1, bh), yaw, material))
        ah = (top + 0.2) / 2
        for i, sy in enumerate((1, -1)):
            out.append(_box(f"{name}_arm{i}", world(0, sy * (hy + 0.05), ah), (hx, 0.05, ah), yaw, material))
    elif kind == "bed":
        sh = top / 2
        out.append(_box(f"{name}_base", world(0, 0, sh), (hx, hy, sh), yaw, material))
        hh = (top + 0.45) / 2
        out.append(_box(f"{name}_head", world(0, -hy - 0.03, hh), (hx, 0.03, hh), yaw, material))
    else:  # pragma: no cover - guarded by _FURN
        raise ValueError(f"unknown furniture type {kind!r}")
    return out


def _rect_dist(p: np.ndarray, centre: np.ndarray, yaw: float, half: tuple) -> float:
    """Distance from point ``p`` (x, y) to a yawed rectangle footprint (0 inside)."""
    d = np.asarray(p, dtype=float) - centre
    c, s = math.cos(yaw), math.sin(yaw)
    lx, ly = c * d[0] + s * d[1], -s * d[0] + c * d[1]
    return math.hypot(max(abs(lx) - half[0], 0.0), max(abs(ly) - half[1], 0.0))


def _seg_rect_dist(a: np.ndarray, b: np.ndarray, centre: np.ndarray, yaw: float, half: tuple) -> float:
    """Approximate distance from segment a-b to a footprint (sampled along the segment)."""
    return min(_rect_dist(a + t * (b - a), centre, yaw, half) for t in np.linspace(0.0, 1.0, 24))


def _place_camera(dom: dict, rng: np.random.Generator, hx: float, hy: float, area: np.ndarray) -> dict:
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
    if mode == "level":
        pitch = math.radians(float(rng.uniform(-1, 1) * cam.get("pitch_jitter_deg", 2.0)))
        horiz = float(np.linalg.norm(area[:2] - pos[:2]))
        target = np.array([area[0], area[1], z + horiz * math.tan(pitch)])
    else:
        target = np.array([area[0], area[1], cam["target_z"]])
    target[:2] += rng.uniform(-0.25, 0.25, 2)                # aim jitter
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


def _free_run(o: np.ndarray, u: np.ndarray, hx: float, hy: float, footprints, wall_margin: float = 0.45,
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


def _plan_path(dom, rng, hx, hy, area, heading0, cam, footprints, aspect, n_cand: int = 24):
    """Pick the heading (and shift the start along it, up to 1 m) so the scenario's path fits the room, avoids
    furniture and stays in view; re-aim the camera at the path's middle. Returns (area, heading, cam)."""
    target_z = None if cam["mode"] == "level" else float(cam["target"][2])
    best = None
    for k in range(n_cand):
        h = heading0 + 2 * np.pi * k / n_cand
        u = np.array([math.cos(h), math.sin(h)])
        ahead, behind = _free_run(area, u, hx, hy, footprints), _free_run(area, -u, hx, hy, footprints)
        lo, hi = PATH_BEHIND - behind, ahead - PATH_AHEAD            # feasible shifts
        shift = float(np.clip(np.clip(0.0, lo, hi) if lo <= hi else 0.5 * (lo + hi), -1.0, 1.0))
        o = area + shift * u
        a, b = ahead - shift, behind + shift
        n = np.array([-u[1], u[0]])
        side = min(_free_run(o, n, hx, hy, footprints), _free_run(o, -n, hx, hy, footprints))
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


def sample_scene(domain: str, width: int, rng: np.random.Generator,
                 room_rng: np.random.Generator | None = None,
                 camera_rng: np.random.Generator | None = None) -> Scene:
    """Draw one scene of ``domain`` rendered ``width`` px wide (height from the domain's aspect ratio).

    ``room_rng`` (default: ``rng``) draws the room: kind, size, textures and furniture; ``camera_rng``
    (default: ``rng``) the camera mount; ``rng`` the start area, aim, lighting and noise level.
    """
    if domain not in DOMAINS:
        raise ValueError(f"unknown SimFall domain {domain!r}; expected one of {sorted(DOMAINS)}")
    dom = DOMAINS[domain]
    rr = rng if room_rng is None else room_rng

    # ---- room: size, look, furniture list
    room = str(rr.choice(dom["rooms"]))
    hx = float(rr.uniform(*dom["room_half"][0]))
    hy = float(rr.uniform(*dom["room_half"][1]))
    asset_xml, look = _room_textures(rr)
    kinds = list(dom["furniture"][room])
    furn_slots = [(k, (float(rr.uniform(*_FURN[k]["half"][0])), float(rr.uniform(*_FURN[k]["half"][1]))),
                   float(rr.uniform(*_FURN[k]["top"])), int(rr.integers(4))) for k in kinds]

    # ---- per trajectory: aspect, start area, camera, lighting
    ai = int(rng.choice(len(dom["aspects"]), p=dom["aspect_p"]))
    aw, ah = dom["aspects"][ai]
    width = int(width)
    height = _even(width * ah / aw)
    area = np.array([rng.uniform(-0.4, 0.4) * hx / 3, rng.uniform(-0.4, 0.4) * hy / 3])
    heading = float(rng.uniform(-np.pi, np.pi))
    cam = _place_camera(dom, rng if camera_rng is None else camera_rng, hx, hy, area)
    night = bool(rng.random() < dom["night_p"])
    lighting = "night" if night else "day"
    fps = float(dom.get("night_fps", dom["fps"]) if night else dom["fps"])
    noise = float(rng.uniform(*(dom["noise_night"] if night else dom["noise_day"])))

    # ---- furniture placement along the walls, away from the start area and the camera's line of sight
    furniture: dict[str, dict] = {}
    geoms: list[str] = []
    placed: list[tuple[np.ndarray, float]] = []
    footprints: list[tuple[np.ndarray, float, tuple]] = []
    counts: dict[str, int] = {}
    for slot, (kind, (fhx, fhy), top, wall0) in enumerate(furn_slots):
        pad = 0.15 if kind in ("sofa", "bed") else 0.03                 # back rest / arms / headboard
        foot = (fhx + pad, fhy + pad)
        radius = math.hypot(*foot)
        ok = False
        for attempt in range(40):
            wall = (wall0 + attempt) % 4
            # wall 0: +x, 1: -x, 2: +y, 3: -y. The back of the piece faces the wall; +x local faces the room.
            depth = fhx + (0.2 if kind == "sofa" else 0.1)
            if wall in (0, 1):
                along = float(rr.uniform(-hy + fhy + 0.2, hy - fhy - 0.2)) if hy - fhy - 0.2 > -hy + fhy + 0.2 else 0.0
                x = (hx - depth) * (1 if wall == 0 else -1)
                y = along
                yaw = math.pi if wall == 0 else 0.0
            else:
                along = float(rr.uniform(-hx + fhy + 0.2, hx - fhy - 0.2)) if hx - fhy - 0.2 > -hx + fhy + 0.2 else 0.0
                x = along
                y = (hy - depth) * (1 if wall == 2 else -1)
                yaw = -math.pi / 2 if wall == 2 else math.pi / 2
            if kind == "table":           # tables may stand off the wall
                pull = float(rr.uniform(0.0, 0.6))
                x -= math.copysign(pull, x) if wall in (0, 1) else 0.0
                y -= math.copysign(pull, y) if wall in (2, 3) else 0.0
            p = np.array([x, y])
            if _rect_dist(area, p, yaw, foot) < CLEAR_RADIUS:
                continue
            if _seg_rect_dist(cam["pos"][:2], np.asarray(area, dtype=float), p, yaw, foot) < 0.35:
                continue                                  # keeps the line of sight to the person free
            if _rect_dist(cam["pos"][:2], p, yaw, foot) < 0.4:
                continue
            if any(np.linalg.norm(p - q) < radius + r + 0.1 for q, r in placed):
                continue
            ok = True
            break
        if not ok:
            continue
        counts[kind] = counts.get(kind, 0) + 1
        name = f"{kind}{counts[kind] - 1}"
        geoms += _furniture_geoms(name, kind, x, y, yaw, (fhx, fhy), top, f"mat_furn{slot % 4}")
        placed.append((p, radius))
        footprints.append((p, yaw, foot))
        size = [fhx, fhy, top / 2]
        furniture[name] = {"type": kind, "pos": [round(x, 4), round(y, 4), round(top, 4)],
                           "size": [round(v, 4) for v in size], "yaw": round(yaw, 4)}

    # ---- heading and start: room to walk and fall ahead, the path in view; the camera aims at its middle
    area, heading, cam = _plan_path(dom, rng, hx, hy, area, heading, cam, footprints, width / height)

    # ---- lights (no shadows) and headlight
    if night:
        tint = np.array([0.55, 0.65, 1.0])
        lamp = tint * float(rng.uniform(0.25, 0.4))
        lights = [f'<light name="light0" pos="{_vec((rng.uniform(-hx, hx) * 0.5, rng.uniform(-hy, hy) * 0.5, WALL_HEIGHT - 0.05))}" '
                  f'dir="0 0 -1" castshadow="false" cutoff="85" diffuse="{_vec(lamp)}" specular="0 0 0" '
                  f'ambient="{_vec(tint * 0.04)}"/>']
        headlight = {"active": 1, "ambient": (tint * 0.12).round(4).tolist(), "diffuse": (tint * 0.12).round(4).tolist(),
                     "specular": [0.0, 0.0, 0.0]}
    else:
        warm = rng.uniform(-0.06, 0.06)
        white = np.array([1.0 + warm, 1.0, 1.0 - warm]) * float(rng.uniform(0.45, 0.7))
        n_lights = int(rng.integers(1, 3))
        lights = []
        for i in range(n_lights):
            lp = (rng.uniform(-hx, hx) * 0.5, rng.uniform(-hy, hy) * 0.5, WALL_HEIGHT - 0.05)
            lights.append(f'<light name="light{i}" pos="{_vec(lp)}" dir="0 0 -1" castshadow="false" cutoff="85" '
                          f'diffuse="{_vec(white / n_lights ** 0.5)}" specular="0.1 0.1 0.1" ambient="0.08 0.08 0.08"/>')
        amb = float(rng.uniform(0.25, 0.4))
        headlight = {"active": 1, "ambient": [round(amb, 4)] * 3, "diffuse": [round(float(rng.uniform(0.25, 0.4)), 4)] * 3,
                     "specular": [0.05, 0.05, 0.05]}

    # ---- worldbody
    t = 0.05
    wh = WALL_HEIGHT / 2
    wb = [
        f'<geom name="floor" type="plane" pos="0 0 0" size="{_f(hx)} {_f(hy)} 0.1" material="mat_floor" condim="3"/>',
        _box("wall_px", (hx + t, 0, wh), (t, hy + 2 * t, wh), 0.0, "mat_wall"),
        _box("wall_nx", (-hx - t, 0, wh), (t, hy + 2 * t, wh), 0.0, "mat_wall"),
        _box("wall_py", (0, hy + t, wh), (hx, t, wh), 0.0, "mat_wall"),
        _box("wall_ny", (0, -hy - t, wh), (hx, t, wh), 0.0, "mat_wall"),
        _box("ceiling", (0, 0, WALL_HEIGHT + t), (hx + 2 * t, hy + 2 * t, t), 0.0, "mat_ceiling", collide=False),
        *geoms,
        *lights,
        f'<camera name="cam" pos="{_vec(cam["pos"])}" xyaxes="{_vec(cam["xaxis"])} {_vec(cam["yaxis"])}" '
        f'fovy="{_f(cam["fovy"])}"/>',
    ]
    meta = {
        "room": room, "room_half": [round(hx, 4), round(hy, 4)], "wall_height": WALL_HEIGHT, "look": look,
        "camera": {"mode": cam["mode"], "pos": cam["pos"].round(4).tolist(), "target": cam["target"].round(4).tolist(),
                   "fovy": round(cam["fovy"], 3)},
        "headlight": headlight, "n_lights": len(lights), "aspect": f"{aw}:{ah}", "clear_radius": CLEAR_RADIUS,
    }
    return Scene(domain=domain, fps=fps, width=width, height=height, asset_xml=asset_xml,
                 worldbody_xml="\n".join(wb), furniture=furniture,
                 area=(round(float(area[0]), 4), round(float(area[1]), 4), round(heading, 4)),
                 lighting=lighting, camera_noise=noise, meta=meta)


def scene_xml(scene: Scene, body_xml: str = "", visual: str = "", extra: str = "") -> str:
    """A complete MJCF of the scene alone (plus optional worldbody children ``body_xml``), for previews and tests.

    Scenario simulation composes its own model with :func:`pharl_lib.physics.humanoid.compose_model_xml`.
    """
    return (f'<mujoco model="simfall-{scene.domain}">\n{visual}\n<asset>\n{scene.asset_xml}\n</asset>\n'
            f'<worldbody>\n{scene.worldbody_xml}\n{body_xml}\n</worldbody>\n{extra}\n</mujoco>')


def aim_camera(scene: Scene, x: float, y: float, min_dist: float = 2.3) -> Scene:
    """Re-aim the scene's camera ``cam`` at floor point (x, y), in place (returns ``scene``).

    For scenarios that act away from ``scene.area`` (sitting on a chair, lying on a bed). The camera keeps
    its height, field of view and (for "level" cameras) its pitch; it is moved back along the line of
    sight, within the room, when it would be closer than ``min_dist`` (horizontal metres) to the point.
    """
    cam = scene.meta["camera"]
    pos = np.array(cam["pos"], dtype=float)
    old_t = np.array(cam["target"], dtype=float)
    hx, hy = scene.meta["room_half"]
    tgt = np.array([float(x), float(y), old_t[2]])
    away = pos[:2] - tgt[:2]
    dist = float(np.linalg.norm(away))
    if dist < min_dist:
        u = away / dist if dist > 1e-6 else np.array([1.0, 0.0])
        pos[:2] = np.clip(tgt[:2] + u * min_dist, [-hx + 0.1, -hy + 0.1], [hx - 0.1, hy - 0.1])
    if cam["mode"] == "level":
        old_h = max(float(np.linalg.norm(old_t[:2] - np.array(cam["pos"][:2]))), 1e-6)
        slope = (old_t[2] - cam["pos"][2]) / old_h
        tgt[2] = pos[2] + slope * float(np.linalg.norm(tgt[:2] - pos[:2]))
    if float(np.linalg.norm(tgt[:2] - pos[:2])) < 0.3:     # degenerate: keep the old aim
        return scene
    xax, yax = look_at(pos, tgt)
    line = (f'<camera name="cam" pos="{_vec(pos)}" xyaxes="{_vec(xax)} {_vec(yax)}" fovy="{_f(cam["fovy"])}"/>')
    lines = [line if ln.startswith('<camera name="cam"') else ln for ln in scene.worldbody_xml.split("\n")]
    scene.worldbody_xml = "\n".join(lines)
    scene.meta["camera"] = {**cam, "pos": pos.round(4).tolist(), "target": tgt.round(4).tolist(),
                            "aimed_at": [round(float(x), 4), round(float(y), 4)]}
    return scene


def focus_point(scene: Scene, furniture: str | None, lead: float = 0.5) -> tuple[float, float] | None:
    """Where a scenario that uses ``furniture`` acts: ``lead`` metres from the piece towards the room's
    free area (a person sitting up from, or falling off, the piece); ``None`` without furniture."""
    if not furniture or furniture not in scene.furniture:
        return None
    p = np.array(scene.furniture[furniture]["pos"][:2], dtype=float)
    d = np.array(scene.area[:2], dtype=float) - p
    n = float(np.linalg.norm(d))
    q = p + (d / n) * min(lead, n) if n > 1e-6 else p
    return float(q[0]), float(q[1])


@dataclass
class MinimalScene:
    """Stand-in scene (floor, optional chair and bed boxes) with the fields of :class:`Scene`; for tests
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
