"""SimFall's looks: how much a rendered trajectory resembles real video (the transfer study's levers).

Each lever is a :class:`~pharl_lib.config.SimFallConfig` field (``config.SIMFALL_LOOKS``); at ``"v1"`` /
``"none"`` SimFall renders exactly as it always did. A lever draws from its own random stream
(:func:`look_rng`), so turning one on moves nothing that another, or the simulation, draws.

- ``camera = "matched"``: the gmdcsa24 domain's camera as the pose stage's grounding measures it on the real
  selection clips (docs/transfer.md §2): about 0.9-1.3 m high, looking 4-12 degrees down at the person from
  2.2-3.6 m, a 55-65 degree horizontal field of view, so the standing person fills 0.6-0.8 of the frame
  height. The other domains keep their cameras (no real clips of theirs to measure).
- ``people = "everyday"``: clothing from everyday palettes (mostly dark trousers, muted or white shirts), skin
  tones over the full range, bare feet in half the trajectories, and a build (``girth``: a render-only shell
  1.0-1.3 times the collision capsules' radius, so the body looks like a person, not a stick figure).
- ``textures = "patterned"``: procedural floor (dotted or plain tiles, striped carpet, wooden planks,
  terrazzo), wall (paint with a colour cast, two-tone) and fabric (checks, stripes, blotches) textures, and
  wall fittings (a door, a curtained window, a frame) that never collide.
- ``lighting = "varied"``: wider exposure, warm or cool casts, and a window's directional light.
- ``degrade = "video"``: what a real camera adds after the lens: white balance, saturation, a focus blur and
  compression artefacts (JPEG at quality 35-80 per frame), after the sensor noise SimFall always adds.
"""
from __future__ import annotations

import math

import numpy as np

from .. import seeding

LEVERS = ("camera", "people", "textures", "lighting", "degrade")
DEFAULTS = {"camera": "v1", "people": "v1", "textures": "v1", "lighting": "v1", "degrade": "none"}

# gmdcsa24: the real selection clips' grounding (camera height and tilt, person distance), docs/transfer.md §2
MATCHED_CAMERAS = {
    "gmdcsa24": {"mode": "level", "height": (0.9, 1.3), "hfov": (55.0, 65.0), "distance": (2.2, 3.6),
                 "pitch_deg": (4.0, 12.0)},
}


def look_of(simfall_cfg) -> dict:
    """The levers ``simfall_cfg`` moves from their defaults: ``{lever: value}`` (empty: SimFall as before)."""
    return {k: getattr(simfall_cfg, k, v) for k, v in DEFAULTS.items() if getattr(simfall_cfg, k, v) != v}


def look_rng(seed: int, lever: str, *keys) -> np.random.Generator:
    """The random stream of one lever (``seeding.rng(seed, "look", lever, *keys)``)."""
    return seeding.rng(seed, "look", lever, *keys)


def camera_spec(domain: str, dom: dict, look: dict | None) -> dict:
    """The camera spec a domain mounts with under ``look``."""
    if (look or {}).get("camera") == "matched" and domain in MATCHED_CAMERAS:
        return MATCHED_CAMERAS[domain]
    return dom["camera"]


def fovy_of(hfov_deg: float, aspect: float) -> float:
    """The vertical field of view (deg) of a horizontal one at ``aspect`` = width / height."""
    return math.degrees(2 * math.atan(math.tan(math.radians(hfov_deg) / 2) / aspect))


# ------------------------------------------------------------------------------------------------- people

_SHIRTS = [(0.9, 0.9, 0.88), (0.12, 0.12, 0.14), (0.45, 0.45, 0.47), (0.15, 0.2, 0.35), (0.25, 0.4, 0.6),
           (0.45, 0.15, 0.15), (0.35, 0.4, 0.25), (0.45, 0.32, 0.22), (0.75, 0.68, 0.55), (0.55, 0.3, 0.42),
           (0.2, 0.45, 0.45), (0.75, 0.68, 0.3), (0.6, 0.6, 0.62), (0.3, 0.3, 0.5)]
_PANTS = [(0.08, 0.08, 0.1), (0.13, 0.15, 0.25), (0.25, 0.25, 0.27), (0.22, 0.28, 0.42), (0.33, 0.26, 0.2),
          (0.52, 0.47, 0.36), (0.4, 0.4, 0.42)]
_PANTS_P = [0.25, 0.2, 0.15, 0.15, 0.1, 0.08, 0.07]
_SKIN_LIGHT, _SKIN_DARK = np.array([0.93, 0.78, 0.66]), np.array([0.33, 0.22, 0.16])


def everyday_person(rng: np.random.Generator) -> dict:
    """Clothing (RGBA per part) and build of one synthetic person: ``{"rgba": {...}, "girth": g}``."""
    def jit(c, a=0.04):
        return np.clip(np.asarray(c, float) + rng.uniform(-a, a, 3), 0.02, 0.98)

    t = float(rng.beta(2.0, 2.0))                       # light .. dark skin
    skin = jit(_SKIN_LIGHT + t * (_SKIN_DARK - _SKIN_LIGHT), 0.03)
    shirt = jit(_SHIRTS[int(rng.integers(len(_SHIRTS)))])
    pants = jit(_PANTS[int(rng.choice(len(_PANTS), p=_PANTS_P))])
    shoes = skin if rng.random() < 0.5 else jit((0.12, 0.1, 0.09))   # bare feet at home, or dark shoes
    rgba = {k: [round(float(x), 3) for x in v] + [1.0] for k, v in
            (("skin", skin), ("shirt", shirt), ("pants", pants), ("shoes", shoes))}
    return {"rgba": rgba, "girth": round(float(rng.uniform(1.0, 1.3)), 3)}


# ----------------------------------------------------------------------------------------------- textures

def _noise(rng: np.random.Generator, n: int, scale: int) -> np.ndarray:
    """Smooth value noise in [0, 1], (n, n), features about ``n / scale`` px wide (tileable)."""
    import cv2

    g = rng.uniform(0, 1, (scale, scale)).astype(np.float32)
    big = cv2.resize(np.tile(g, (3, 3)), (3 * n, 3 * n), interpolation=cv2.INTER_CUBIC)[n:2 * n, n:2 * n]
    return np.clip(big, 0, 1)


def _colour(rng, lo=0.1, hi=0.95) -> np.ndarray:
    return rng.uniform(lo, hi, 3)


def floor_texture(rng: np.random.Generator, n: int = 128) -> tuple[np.ndarray, str, float]:
    """``(RGB uint8 (n, n, 3), kind, tile metres)`` of one procedural floor."""
    kind = str(rng.choice(["dotted_tiles", "tiles", "stripes", "planks", "terrazzo"], p=[0.2, 0.25, 0.2, 0.2, 0.15]))
    base = _colour(rng, 0.35, 0.95)
    alt = _colour(rng, 0.05, 0.9)
    yy, xx = np.mgrid[0:n, 0:n] / n
    img = np.ones((n, n, 3)) * base
    if kind in ("tiles", "dotted_tiles"):
        k = int(rng.integers(2, 5))
        grout = (np.minimum((xx * k) % 1, (yy * k) % 1) < 0.04)[..., None]
        img = np.where(grout, base * 0.7, img)
        if kind == "dotted_tiles":
            d = int(rng.integers(3, 7))
            cx, cy = (xx * d) % 1 - 0.5, (yy * d) % 1 - 0.5
            dot = (cx ** 2 + cy ** 2 < rng.uniform(0.03, 0.08))[..., None]
            img = np.where(dot, alt, img)
        tile = float(rng.uniform(0.5, 1.2))
    elif kind == "stripes":
        k = int(rng.integers(3, 9))
        band = ((xx * k) % 1 < rng.uniform(0.3, 0.6))[..., None]
        img = np.where(band, alt, img)
        tile = float(rng.uniform(0.6, 1.5))
    elif kind == "planks":
        k = int(rng.integers(4, 9))
        grain = _noise(rng, n, 24)[..., None]
        shade = (np.floor(yy * k) % 3)[..., None] * 0.05
        img = base * (0.8 + 0.3 * grain - shade)
        img = np.where(((yy * k) % 1 < 0.03)[..., None], base * 0.55, img)
        tile = float(rng.uniform(0.8, 1.6))
    else:                                   # terrazzo: speckles on a smooth ground
        img = base * (0.9 + 0.15 * _noise(rng, n, 6)[..., None])
        spk = rng.uniform(0, 1, (n, n)) < 0.08
        img[spk] = (alt * rng.uniform(0.5, 1.2, (spk.sum(), 1))).clip(0, 1)
        tile = float(rng.uniform(0.4, 0.9))
    return (np.clip(img, 0, 1) * 255).astype(np.uint8), kind, tile


def wall_texture(rng: np.random.Generator, n: int = 64) -> tuple[np.ndarray, str]:
    """``(RGB uint8 (n, n, 3), kind)`` of one painted wall (a colour cast, an optional darker dado)."""
    kind = str(rng.choice(["paint", "two_tone"], p=[0.6, 0.4]))
    palette = [(0.88, 0.88, 0.86), (0.55, 0.8, 0.85), (0.4, 0.65, 0.8), (0.85, 0.8, 0.65), (0.8, 0.65, 0.65),
               (0.6, 0.75, 0.6), (0.75, 0.75, 0.8), (0.35, 0.6, 0.65)]
    base = np.clip(np.asarray(palette[int(rng.integers(len(palette)))]) + rng.uniform(-0.06, 0.06, 3), 0, 1)
    img = base * (0.93 + 0.1 * _noise(rng, n, 4)[..., None])
    if kind == "two_tone":                # lower third (the texture maps once over the wall's height)
        lower = np.clip(base * rng.uniform(0.55, 0.85), 0, 1)
        img[int(n * 2 / 3):] = lower
    return (np.clip(img, 0, 1) * 255).astype(np.uint8), kind


def fabric_texture(rng: np.random.Generator, n: int = 64) -> tuple[np.ndarray, str]:
    """``(RGB uint8 (n, n, 3), kind)`` of a furniture or bed fabric."""
    kind = str(rng.choice(["checks", "stripes", "blotches", "plain"], p=[0.3, 0.25, 0.25, 0.2]))
    a, b = _colour(rng, 0.15, 0.9), _colour(rng, 0.05, 0.95)
    yy, xx = np.mgrid[0:n, 0:n] / n
    k = int(rng.integers(3, 9))
    if kind == "checks":
        m = (((xx * k) % 1 < 0.5) ^ ((yy * k) % 1 < 0.5))[..., None]
    elif kind == "stripes":
        m = ((yy * k) % 1 < 0.4)[..., None]
    elif kind == "blotches":
        m = (_noise(rng, n, int(rng.integers(4, 10))) > 0.6)[..., None]
    else:
        m = np.zeros((n, n, 1), bool)
    img = np.where(m, b, a) * (0.92 + 0.1 * _noise(rng, n, 16)[..., None])
    return (np.clip(img, 0, 1) * 255).astype(np.uint8), kind


def patterned_room(rng: np.random.Generator, n_furniture: int = 4) -> dict:
    """Every texture of one room: ``{"textures": {name: RGB uint8}, "info": {...}, "floor_tile_m": t}``."""
    floor, fkind, tile = floor_texture(rng)
    wall, wkind = wall_texture(rng)
    tex = {"tex_floor": floor, "tex_wall": wall}
    kinds = []
    for i in range(n_furniture):
        img, kind = fabric_texture(rng)
        tex[f"tex_furn{i}"] = img
        kinds.append(kind)
    return {"textures": tex, "floor_tile_m": tile,
            "info": {"floor": fkind, "wall": wkind, "fabrics": kinds}}


def patterned_assets(textures: dict, floor_tile_m: float, v1_assets: str) -> str:
    """Asset XML for a patterned room: the v1 materials' names (``mat_floor``, ``mat_wall``, ``mat_ceiling``,
    ``mat_furn<i>``), each bound to a placeholder texture of ``textures``' size (the pixels go in at compile,
    :func:`textured_model`). ``v1_assets`` is not used but to keep its ceiling material."""
    from .furnishing import mjcf_num, mjcf_vec

    def tex(name):
        h, w = textures[name].shape[:2]
        return f'<texture name="{name}" type="2d" builtin="flat" rgb1="0.5 0.5 0.5" width="{w}" height="{h}"/>'

    wall_mean = textures["tex_wall"].reshape(-1, 3).mean(0) / 255.0
    rep = mjcf_num(1.0 / floor_tile_m)
    xml = [tex("tex_floor"),
           f'<material name="mat_floor" texture="tex_floor" texrepeat="{rep} {rep}" texuniform="true" '
           f'reflectance="0" specular="0.1" shininess="0.1"/>',
           tex("tex_wall"),
           '<material name="mat_wall" texture="tex_wall" texrepeat="1 1" reflectance="0" specular="0.05"/>',
           f'<material name="mat_ceiling" rgba="{mjcf_vec(np.clip(wall_mean * 1.05, 0, 1))} 1" reflectance="0" '
           f'specular="0"/>']
    for name in sorted(k for k in textures if k.startswith("tex_furn")):
        i = name[len("tex_furn"):]
        xml += [tex(name), f'<material name="mat_furn{i}" texture="{name}" texrepeat="2 2" reflectance="0" '
                           f'specular="0.2"/>']
    return "\n".join(xml)


def wall_fittings(rng: np.random.Generator, hx: float, hy: float, wall_height: float) -> tuple[str, list[str]]:
    """``(asset XML, geom XML lines)``: a door, a curtained window and a frame on the walls, as thin boxes
    that never collide (contype and conaffinity 0), coloured from ``rng``."""
    from .furnishing import mjcf_vec

    geoms, mats = [], []
    walls = [(hx, 0.0, 0.0), (-hx, 0.0, math.pi), (0.0, hy, math.pi / 2), (0.0, -hy, -math.pi / 2)]
    picks = rng.permutation(4)
    items = [("door", 0.45, 1.0, 0.0), ("window", 0.6, 0.6, 1.5), ("frame", 0.3, 0.22, 1.55)]
    for k, (name, half_w, half_h, z0) in enumerate(items):
        wx, wy, yaw = walls[int(picks[k])]
        span = (hy if abs(wx) > 0 else hx) - half_w - 0.3
        along = float(rng.uniform(-span, span)) if span > 0 else 0.0
        x = wx - math.copysign(0.012, wx) if abs(wx) > 0 else along
        y = wy - math.copysign(0.012, wy) if abs(wy) > 0 else along
        zc = (half_h + 0.002) if name == "door" else z0
        c = rng.uniform(0.05, 0.9, 3) if name != "window" else rng.uniform(0.3, 0.95, 3)
        mats.append(f'<material name="mat_{name}" rgba="{mjcf_vec(c)} 1" reflectance="0" specular="0.1"/>')
        hx_, hy_ = (0.01, half_w) if abs(wx) > 0 else (half_w, 0.01)
        geoms.append(f'<geom name="fitting_{name}" type="box" pos="{mjcf_vec((x, y, zc))}" '
                     f'size="{mjcf_vec((hx_, hy_, half_h))}" material="mat_{name}" contype="0" conaffinity="0" '
                     f'group="1"/>')
    return "\n".join(mats), geoms


def textured_model(xml: str, textures: dict):
    """``MjModel`` of ``xml`` with the named 2D textures' pixels replaced by ``textures`` (RGB uint8 arrays,
    the size the XML declares), compiled on this thread."""
    import mujoco

    spec = mujoco.MjSpec.from_string(xml)
    spec.compiler.usethread = False
    for name, img in textures.items():
        t = spec.texture(name)
        if t is None:
            continue
        img = np.ascontiguousarray(img, np.uint8)
        t.builtin = mujoco.mjtBuiltin.mjBUILTIN_NONE
        t.width, t.height, t.nchannel = int(img.shape[1]), int(img.shape[0]), 3
        t.data = img.tobytes()
    return spec.compile()


# ----------------------------------------------------------------------------------------------- lighting

def varied_daylight(rng: np.random.Generator, hx: float, hy: float, wall_height: float) -> tuple[list[str], dict]:
    """``(light XML lines, headlight)`` of a day scene with a wide exposure range, a warm or cool cast and,
    in half the rooms, a window's directional light."""
    from .furnishing import mjcf_vec

    cast = rng.uniform(-0.15, 0.15)
    tint = np.array([1.0 + cast, 1.0 + 0.3 * cast, 1.0 - cast])
    level = float(rng.uniform(0.3, 0.95))
    n = int(rng.integers(1, 4))
    lights = []
    for i in range(n):
        lp = (rng.uniform(-hx, hx) * 0.6, rng.uniform(-hy, hy) * 0.6, wall_height - 0.05)
        lights.append(f'<light name="light{i}" pos="{mjcf_vec(lp)}" dir="0 0 -1" castshadow="false" cutoff="85" '
                      f'diffuse="{mjcf_vec(tint * level / n ** 0.5)}" specular="0.1 0.1 0.1" ambient="0.06 0.06 0.06"/>')
    if rng.random() < 0.5:                               # daylight through a window: a directional light
        az = float(rng.uniform(0, 2 * np.pi))
        d = np.array([math.cos(az), math.sin(az), -float(rng.uniform(0.3, 0.8))])
        d /= np.linalg.norm(d)
        sun = np.array([1.0, 0.97, 0.9]) * float(rng.uniform(0.15, 0.45))
        lights.append(f'<light name="window" directional="true" pos="0 0 {wall_height:.3g}" dir="{mjcf_vec(d)}" '
                      f'castshadow="false" diffuse="{mjcf_vec(sun)}" specular="0 0 0"/>')
    amb = float(rng.uniform(0.15, 0.5))
    headlight = {"active": 1, "ambient": (np.full(3, amb) * tint).clip(0, 1).round(4).tolist(),
                 "diffuse": [round(float(rng.uniform(0.15, 0.45)), 4)] * 3, "specular": [0.05, 0.05, 0.05]}
    return lights, headlight


# ------------------------------------------------------------------------------------------------ degrade

def degrade_video(frames: np.ndarray, rng: np.random.Generator) -> tuple[np.ndarray, dict]:
    """A camera's processing on RGB uint8 frames (T, H, W, 3): one white balance, saturation, blur and JPEG
    quality per trajectory, the compression per frame. Returns ``(frames, settings)``."""
    import cv2

    gains = rng.uniform(0.85, 1.15, 3)
    gains /= gains.mean()
    sat = float(rng.uniform(0.75, 1.25))
    sigma = float(rng.uniform(0.3, 1.0))
    quality = int(rng.integers(35, 81))
    out = np.empty_like(frames)
    luma = np.array([0.299, 0.587, 0.114], np.float32)
    for t, f in enumerate(frames):
        x = f.astype(np.float32) * gains.astype(np.float32)                     # (H, W, 3)
        g = (x @ luma)[..., None]
        x = np.clip(g + sat * (x - g), 0, 255)
        x = cv2.GaussianBlur(x, (0, 0), sigma)
        ok, buf = cv2.imencode(".jpg", x.astype(np.uint8)[..., ::-1], [cv2.IMWRITE_JPEG_QUALITY, quality])
        out[t] = cv2.imdecode(buf, cv2.IMREAD_COLOR)[..., ::-1] if ok else x.astype(np.uint8)
    return out, {"wb": gains.round(3).tolist(), "saturation": round(sat, 3), "blur_px": round(sigma, 3),
                 "jpeg_quality": quality}
