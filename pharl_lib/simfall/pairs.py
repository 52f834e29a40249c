"""Same scenario, different protective response: a pair of SimFall falls whose outcome differs.

The pair shows the benchmark's central difficulty (visually similar motions, different physical
outcomes) and that the outcome comes from the physics: only the response changes between the two
simulations; which parts strike is measured by the contact sensors.
"""
from __future__ import annotations

import dataclasses

import numpy as np

from .. import seeding
from ..outcomes import CLASS_NAMES
from .stats import outcome_of

PAIR_RESPONSES = ("none", "early_strong")


def response_pair(cfg, domain: str = "urfd", responses=PAIR_RESPONSES, seed: int = 0, max_tries: int = 30,
                  initiations=("push", "trip", "slip", "collapse")) -> dict | None:
    """Search scenarios (seeded) until ``responses`` give different outcomes; simulate and render both.

    Returns ``{"scenario", "responses", "outcomes", "frames": [(T,H,W,3)...], "fps", "contacts": [...],
    "fall_interval": [...], "tries"}`` or None when no pair is found within ``max_tries``.
    """
    import mujoco

    from ..physics.render import FrameRenderer
    from .scenarios import sample_scenario
    from .episode import SimulationUnstable, simulate
    from .scene import sample_scene
    from ..physics.humanoid import load_model

    for attempt in range(max_tries):
        r = seeding.rng(seed, "response-pair", domain, attempt)
        scene = sample_scene(domain, cfg.simfall.width, r)
        scen = sample_scenario(domain, True, r, scene, duration_s=cfg.simfall.duration_s)
        if scen.initiation not in initiations:
            continue
        try:
            results = [simulate(dataclasses.replace(scen, response=resp), scene, sim_dt=cfg.simfall.sim_dt)
                       for resp in responses]
        except SimulationUnstable:
            continue
        outcomes = [outcome_of(res.contacts) for res in results]
        if len(set(outcomes)) < len(outcomes):
            continue
        frames = []
        for res in results:
            model = load_model(res.model_xml)
            renderer = FrameRenderer(model, scene.width, scene.height, camera="cam")
            try:
                frames.append(renderer.render_trajectory(mujoco.MjData(model), np.asarray(res.qpos)))
            finally:
                renderer.close()
        return {"scenario": dataclasses.asdict(scen), "responses": list(responses),
                "outcomes": [CLASS_NAMES[o] for o in outcomes], "frames": frames, "fps": scene.fps,
                "contacts": [res.contacts for res in results],
                "fall_interval": [res.fall_interval for res in results], "tries": attempt + 1}
    return None
