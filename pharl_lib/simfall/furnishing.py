"""What a SimFall room is dressed in: floor, wall and furniture materials (MuJoCo builtin textures in random
colours) and the box geoms of each piece of furniture (chair, sofa, table, bed), as MJCF fragments.

A piece's local frame: +x is its *front*, facing the room (where a seated person faces); chair and sofa
back rests are at -x; a bed's long side runs along local y (headboard at -y), its free long side at +x.
Geoms are named ``<piece>_<part>`` (e.g. ``chair0_top``). :mod:`.scene` places the pieces in a room.
"""
from __future__ import annotations

import math

import numpy as np

# Half-extent ranges of each furniture type's main part, and its top-surface height range.
FURNITURE = {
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


def mjcf_num(x: float) -> str:
    """A number as the MJCF fragments write it (4 significant digits)."""
    return f"{float(x):.4g}"


def mjcf_vec(v) -> str:
    """A vector as the MJCF fragments write it (space-separated :func:`mjcf_num`)."""
    return " ".join(mjcf_num(x) for x in v)


def _jitter_colour(rng: np.random.Generator, base, amount: float = 0.06) -> np.ndarray:
    return np.clip(np.asarray(base, dtype=float) + rng.uniform(-amount, amount, 3), 0.02, 0.98)


def _yaw_quat(yaw: float) -> tuple:
    return (math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2))


def room_textures(rng: np.random.Generator) -> tuple[str, dict]:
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
        f'<texture name="tex_floor" type="2d" builtin="{floor_kind}" rgb1="{mjcf_vec(floor_base)}" '
        f'rgb2="{mjcf_vec(floor_alt)}" width="{tex_n}" height="{tex_n}"/>',
        f'<material name="mat_floor" texture="tex_floor" texrepeat="{mjcf_num(1 / tile)} {mjcf_num(1 / tile)}" texuniform="true" '
        f'reflectance="0" specular="0.1" shininess="0.1"/>',
        f'<texture name="tex_wall" type="2d" builtin="{wall_kind}" rgb1="{mjcf_vec(wall_base)}" '
        f'rgb2="{mjcf_vec(wall_base * 0.85)}" width="{tex_n}" height="{tex_n}"/>',
        f'<material name="mat_wall" texture="tex_wall" texrepeat="1 1" reflectance="0" specular="0.05"/>',
        f'<material name="mat_ceiling" rgba="{mjcf_vec(np.clip(wall_base * 1.05, 0, 1))} 1" reflectance="0" specular="0"/>',
    ]
    for i, c in enumerate(furn):
        xml.append(f'<material name="mat_furn{i}" rgba="{mjcf_vec(c)} 1" reflectance="0" specular="0.2"/>')
    info = {"floor": {"builtin": floor_kind, "rgb": floor_base.round(3).tolist(), "tile_m": round(tile, 3)},
            "wall": {"builtin": wall_kind, "rgb": wall_base.round(3).tolist()}}
    return "\n".join(xml), info


def box_geom(name: str, centre, half, yaw: float, material: str, collide: bool = True) -> str:
    flags = "" if collide else ' contype="0" conaffinity="0"'
    return (f'<geom name="{name}" type="box" pos="{mjcf_vec(centre)}" size="{mjcf_vec(half)}" '
            f'quat="{mjcf_vec(_yaw_quat(yaw))}" material="{material}"{flags}/>')


def furniture_geoms(name: str, kind: str, x: float, y: float, yaw: float, half: tuple, top: float,
                     material: str) -> list[str]:
    """Box geoms of one piece of furniture; ``half`` = (hx, hy) of its main part, ``top`` its surface height."""
    c, s = math.cos(yaw), math.sin(yaw)

    def world(lx, ly, z):
        return (x + c * lx - s * ly, y + s * lx + c * ly, z)

    hx, hy = half
    out = []
    if kind in ("chair", "table"):
        th = 0.025 if kind == "chair" else 0.02
        out.append(box_geom(f"{name}_top", world(0, 0, top - th), (hx, hy, th), yaw, material))
        leg = 0.02 if kind == "chair" else 0.025
        lh = (top - 2 * th) / 2
        for i, (sx, sy) in enumerate(((1, 1), (1, -1), (-1, 1), (-1, -1))):
            out.append(box_geom(f"{name}_leg{i}", world(sx * (hx - leg), sy * (hy - leg), lh), (leg, leg, lh), yaw, material))
        if kind == "chair":
            bh = 0.22
            out.append(box_geom(f"{name}_back", world(-hx + 0.015, 0, top + bh), (0.015, hy, bh), yaw, material))
    elif kind == "sofa":
        sh = top / 2
        out.append(box_geom(f"{name}_seat", world(0, 0, sh), (hx, hy, sh), yaw, material))
        bh = (top + 0.4) / 2
        out.append(box_geom(f"{name}_back", world(-hx - 0.08, 0, bh), (0.08, hy + 0.1, bh), yaw, material))
        ah = (top + 0.2) / 2
        for i, sy in enumerate((1, -1)):
            out.append(box_geom(f"{name}_arm{i}", world(0, sy * (hy + 0.05), ah), (hx, 0.05, ah), yaw, material))
    elif kind == "bed":
        sh = top / 2
        out.append(box_geom(f"{name}_base", world(0, 0, sh), (hx, hy, sh), yaw, material))
        hh = (top + 0.45) / 2
        out.append(box_geom(f"{name}_head", world(0, -hy - 0.03, hh), (hx, 0.03, hh), yaw, material))
    else:  # pragma: no cover - guarded by FURNITURE
        raise ValueError(f"unknown furniture type {kind!r}")
    return out
