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

The room's materials and furniture geoms are drawn by :mod:`.furnishing`; the camera mount and the path
planning that keeps the scenario in view by :mod:`.framing`.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..physics.render import look_at
from .framing import place_camera, plan_path, rect_dist, seg_rect_dist
from .furnishing import FURNITURE, box_geom, furniture_geoms, mjcf_num, mjcf_vec, room_textures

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
    textures: dict = field(default_factory=dict)    # texture name -> RGB uint8 pixels (simfall.textures; not JSON)


def _even(x: float) -> int:
    return max(2, int(round(x / 2.0)) * 2)


def sample_scene(domain: str, width: int, rng: np.random.Generator,
                 room_rng: np.random.Generator | None = None,
                 camera_rng: np.random.Generator | None = None,
                 look: dict | None = None, look_rngs: dict | None = None) -> Scene:
    """Draw one scene of ``domain`` rendered ``width`` px wide (height from the domain's aspect ratio).

    ``room_rng`` (default: ``rng``) draws the room: kind, size, textures and furniture; ``camera_rng``
    (default: ``rng``) the camera mount; ``rng`` the start area, aim, lighting and noise level. ``look``
    (:func:`pharl_lib.simfall.looks.look_of`) moves the render levers, each drawing from its generator in
    ``look_rngs`` (``"textures"``: per room, ``"lighting"``: per trajectory); every draw of ``rng`` and
    ``room_rng`` stays as it is without them.
    """
    from . import looks as LK

    look = look or {}
    look_rngs = look_rngs or {}
    if domain not in DOMAINS:
        raise ValueError(f"unknown SimFall domain {domain!r}; expected one of {sorted(DOMAINS)}")
    dom = DOMAINS[domain]
    rr = rng if room_rng is None else room_rng

    # ---- room: size, look, furniture list
    room = str(rr.choice(dom["rooms"]))
    hx = float(rr.uniform(*dom["room_half"][0]))
    hy = float(rr.uniform(*dom["room_half"][1]))
    asset_xml, room_look = room_textures(rr)
    kinds = list(dom["furniture"][room])
    furn_slots = [(k, (float(rr.uniform(*FURNITURE[k]["half"][0])), float(rr.uniform(*FURNITURE[k]["half"][1]))),
                   float(rr.uniform(*FURNITURE[k]["top"])), int(rr.integers(4))) for k in kinds]

    # ---- per trajectory: aspect, start area, camera, lighting
    ai = int(rng.choice(len(dom["aspects"]), p=dom["aspect_p"]))
    aw, ah = dom["aspects"][ai]
    width = int(width)
    height = _even(width * ah / aw)
    area = np.array([rng.uniform(-0.4, 0.4) * hx / 3, rng.uniform(-0.4, 0.4) * hy / 3])
    heading = float(rng.uniform(-np.pi, np.pi))
    cam = place_camera({**dom, "camera": LK.camera_spec(domain, dom, look)}, rng if camera_rng is None else camera_rng,
                       hx, hy, area, aspect=width / height)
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
            if rect_dist(area, p, yaw, foot) < CLEAR_RADIUS:
                continue
            if seg_rect_dist(cam["pos"][:2], np.asarray(area, dtype=float), p, yaw, foot) < 0.35:
                continue                                  # keeps the line of sight to the person free
            if rect_dist(cam["pos"][:2], p, yaw, foot) < 0.4:
                continue
            if any(np.linalg.norm(p - q) < radius + r + 0.1 for q, r in placed):
                continue
            ok = True
            break
        if not ok:
            continue
        counts[kind] = counts.get(kind, 0) + 1
        name = f"{kind}{counts[kind] - 1}"
        geoms += furniture_geoms(name, kind, x, y, yaw, (fhx, fhy), top, f"mat_furn{slot % 4}")
        placed.append((p, radius))
        footprints.append((p, yaw, foot))
        size = [fhx, fhy, top / 2]
        furniture[name] = {"type": kind, "pos": [round(x, 4), round(y, 4), round(top, 4)],
                           "size": [round(v, 4) for v in size], "yaw": round(yaw, 4)}

    # ---- heading and start: room to walk and fall ahead, the path in view; the camera aims at its middle
    area, heading, cam = plan_path(dom, rng, hx, hy, area, heading, cam, footprints, width / height)

    # ---- lights (no shadows) and headlight
    if night:
        tint = np.array([0.55, 0.65, 1.0])
        lamp = tint * float(rng.uniform(0.25, 0.4))
        lights = [f'<light name="light0" pos="{mjcf_vec((rng.uniform(-hx, hx) * 0.5, rng.uniform(-hy, hy) * 0.5, WALL_HEIGHT - 0.05))}" '
                  f'dir="0 0 -1" castshadow="false" cutoff="85" diffuse="{mjcf_vec(lamp)}" specular="0 0 0" '
                  f'ambient="{mjcf_vec(tint * 0.04)}"/>']
        headlight = {"active": 1, "ambient": (tint * 0.12).round(4).tolist(), "diffuse": (tint * 0.12).round(4).tolist(),
                     "specular": [0.0, 0.0, 0.0]}
    else:
        warm = rng.uniform(-0.06, 0.06)
        white = np.array([1.0 + warm, 1.0, 1.0 - warm]) * float(rng.uniform(0.45, 0.7))
        n_lights = int(rng.integers(1, 3))
        lights = []
        for i in range(n_lights):
            lp = (rng.uniform(-hx, hx) * 0.5, rng.uniform(-hy, hy) * 0.5, WALL_HEIGHT - 0.05)
            lights.append(f'<light name="light{i}" pos="{mjcf_vec(lp)}" dir="0 0 -1" castshadow="false" cutoff="85" '
                          f'diffuse="{mjcf_vec(white / n_lights ** 0.5)}" specular="0.1 0.1 0.1" ambient="0.08 0.08 0.08"/>')
        amb = float(rng.uniform(0.25, 0.4))
        headlight = {"active": 1, "ambient": [round(amb, 4)] * 3, "diffuse": [round(float(rng.uniform(0.25, 0.4)), 4)] * 3,
                     "specular": [0.05, 0.05, 0.05]}

    textures: dict = {}
    fittings: list[str] = []
    if look.get("lighting") == "varied" and not night:     # the draws above stay: the rest of the world is the same
        lights, headlight = LK.varied_daylight(look_rngs["lighting"], hx, hy, WALL_HEIGHT)
    if look.get("textures") == "patterned":
        trng = look_rngs["textures"]
        dressed = LK.patterned_room(trng)
        textures = dressed["textures"]
        asset_xml = LK.patterned_assets(textures, dressed["floor_tile_m"], asset_xml)
        fit_assets, fittings = LK.wall_fittings(trng, hx, hy, WALL_HEIGHT)
        asset_xml += "\n" + fit_assets
        look_info = dressed["info"]
    else:
        look_info = None

    # ---- worldbody
    t = 0.05
    wh = WALL_HEIGHT / 2
    wb = [
        f'<geom name="floor" type="plane" pos="0 0 0" size="{mjcf_num(hx)} {mjcf_num(hy)} 0.1" material="mat_floor" condim="3"/>',
        box_geom("wall_px", (hx + t, 0, wh), (t, hy + 2 * t, wh), 0.0, "mat_wall"),
        box_geom("wall_nx", (-hx - t, 0, wh), (t, hy + 2 * t, wh), 0.0, "mat_wall"),
        box_geom("wall_py", (0, hy + t, wh), (hx, t, wh), 0.0, "mat_wall"),
        box_geom("wall_ny", (0, -hy - t, wh), (hx, t, wh), 0.0, "mat_wall"),
        box_geom("ceiling", (0, 0, WALL_HEIGHT + t), (hx + 2 * t, hy + 2 * t, t), 0.0, "mat_ceiling", collide=False),
        *geoms,
        *fittings,
        *lights,
        f'<camera name="cam" pos="{mjcf_vec(cam["pos"])}" xyaxes="{mjcf_vec(cam["xaxis"])} {mjcf_vec(cam["yaxis"])}" '
        f'fovy="{mjcf_num(cam["fovy"])}"/>',
    ]
    meta = {
        "room": room, "room_half": [round(hx, 4), round(hy, 4)], "wall_height": WALL_HEIGHT,
        "look": room_look if look_info is None else {"patterned": look_info},
        "camera": {"mode": cam["mode"], "pos": cam["pos"].round(4).tolist(), "target": cam["target"].round(4).tolist(),
                   "fovy": round(cam["fovy"], 3)},
        "headlight": headlight, "n_lights": len(lights), "aspect": f"{aw}:{ah}", "clear_radius": CLEAR_RADIUS,
    }
    return Scene(domain=domain, fps=fps, width=width, height=height, asset_xml=asset_xml,
                 worldbody_xml="\n".join(wb), furniture=furniture,
                 area=(round(float(area[0]), 4), round(float(area[1]), 4), round(heading, 4)),
                 lighting=lighting, camera_noise=noise, meta=meta, textures=textures)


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
    line = (f'<camera name="cam" pos="{mjcf_vec(pos)}" xyaxes="{mjcf_vec(xax)} {mjcf_vec(yax)}" fovy="{mjcf_num(cam["fovy"])}"/>')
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
