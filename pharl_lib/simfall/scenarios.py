"""SimFall scenarios: what one trajectory acts out, drawn at random per domain (paper §4.1).

A :class:`Scenario` is a JSON-serialisable script: the person (body, clothing), the activity and, for a
fall, its direction, initiation, protective response and timing. :func:`sample_scenario` draws one for a
scene; :mod:`pharl_lib.simfall.scripts` turns it into keyframed motion, :mod:`pharl_lib.simfall.falls`
into fall dynamics, and :func:`pharl_lib.simfall.episode.simulate` runs it.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

FALL_DIRECTIONS = ("forward", "backward", "left", "right")
INITIATIONS = ("slip", "trip", "push", "collapse", "from_sitting", "from_chair", "from_bed")
RESPONSES = ("none", "late_weak", "early_strong", "knee_first")
ADL_ACTIVITIES = ("walk", "sit_down", "stand_up", "pick_up", "kneel", "crouch", "hop", "lie_down_floor",
                  "lie_down_bed", "sit_floor")
CAUCA_FALLS = ("forward", "backward", "left", "right", "from_sitting")
CAUCA_ADLS = ("walk", "hop", "pick_up", "sit_down", "kneel")
# Protective-response mix per fall direction, order RESPONSES (calibrated with pharl_lib/studies/simfall_outcomes.py).
RESPONSE_P = {"forward": (0.06, 0.27, 0.47, 0.20), "backward": (0.06, 0.32, 0.62, 0.0),
              "left": (0.06, 0.27, 0.52, 0.15), "right": (0.06, 0.27, 0.52, 0.15)}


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
    girth: float = 1.0              # render-only build: shell radius / collision radius (simfall.people)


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
