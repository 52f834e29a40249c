"""The SimFall generator's tasks: which trajectories a world holds, and how each one is seeded and sampled.

A world of ``simfall.counts`` is one task per trajectory (:func:`plan_tasks`). Trajectory ids are
``simfall-<domain>-NNNN`` (falls first, then daily activities); in CAUCAFall and GMDCSA-24 synthetic
subjects group 5 falls + 5 daily activities (like CAUCAFall) and share a room, while Le2i and URFD, which
record no subject identities, give every trajectory its own actor. Each attempt of a task is seeded by
``seeding.rng(simfall.seed, domain, index, attempt)``; its room (:func:`site_of`: one per subject, or one of
the domain's few rooms) is drawn from ``seeding.rng(seed, domain, "room", room)`` and its camera mount from
``seeding.rng(seed, domain, "mount", room, mount)``, so rooms and mounts recur as in the real datasets.
:func:`sample_task` gives one attempt's (scene, scenario) exactly as :mod:`.generate` makes it.
"""
from __future__ import annotations

import importlib
import inspect

from pharl_lib import seeding
from pharl_lib.simfall.scene import DOMAINS, aim_camera, focus_point, sample_scene

DEFAULT_BACKEND = "pharl_lib.simfall.backend"
SUBJECT_DOMAINS = ("caucafall", "gmdcsa24")
SUBJECT_GROUP = 5            # like CAUCAFall: 5 falls + 5 daily activities per subject


def resolve_backend(backend):
    """A backend given by module name, imported; any other backend as it is."""
    return importlib.import_module(backend) if isinstance(backend, str) else backend


def traj_id(domain: str, index: int) -> str:
    return f"simfall-{domain}-{index:04d}"


def plan_tasks(cfg) -> list[dict]:
    """One task per trajectory: falls get indices 0..n_fall-1, daily activities n_fall..n_fall+n_adl-1."""
    s = cfg.simfall
    tasks = []
    for domain in sorted(s.counts):
        n_fall, n_adl = s.counts[domain]
        for k in range(n_fall + n_adl):
            fall = k < n_fall
            j = k if fall else k - n_fall                # rank within its class
            # CAUCAFall and GMDCSA-24 film subjects (5 falls + 5 activities each here); Le2i and URFD
            # record no subject identities, so their twins give every trajectory its own actor
            subj = j // SUBJECT_GROUP if domain in SUBJECT_DOMAINS else k
            tasks.append({"traj_id": traj_id(domain, k), "domain": domain, "index": k, "fall": fall,
                          "subject": f"simfall-{domain}-s{subj:02d}", "subject_index": subj,
                          "slot": j % SUBJECT_GROUP})
    return tasks


def site_of(domain: str, task: dict, seed: int) -> tuple[int, int]:
    """(room, camera mount) of a trajectory: rooms recur across a domain's trajectories (or one per
    subject), and each room has a few fixed mounts, as in the real datasets."""
    dom = DOMAINS[domain]
    n_rooms = dom.get("n_rooms")
    room = task["subject_index"] if n_rooms is None else task["subject_index"] % int(n_rooms)
    mount = int(seeding.rng(seed, domain, "mount-pick", task["index"]).integers(int(dom.get("n_mounts", 1))))
    return int(room), mount


def _call_sample_scenario(fn, domain, fall, r, scene, optional: dict):
    """``fn(domain, fall, rng, scene, **those optional keywords its signature accepts)``.

    Optional keywords offered: ``duration_s`` (cfg.simfall.duration_s), ``subject_rng`` (a generator per
    synthetic subject, for a body that stays the same across the subject's trajectories) and ``slot``
    (the trajectory's rank within its subject and class, 0..4, e.g. CAUCAFall's five falls / five ADLs).
    """
    try:
        params = inspect.signature(fn).parameters
    except (TypeError, ValueError):
        params = {}
    kw = {k: v for k, v in optional.items() if k in params}
    return fn(domain, fall, r, scene, **kw)


def sample_task(task: dict, seed: int, width: int, duration_s: float, attempt: int = 0, backend=DEFAULT_BACKEND,
                look: dict | None = None):
    """(scene, scenario) of one task's attempt, seeded exactly as the generator seeds it.

    The room and camera mount come from :func:`site_of`; a person acting at a chair, bed or sofa gets
    the camera re-aimed at it. ``look`` (:func:`pharl_lib.simfall.looks.look_of`) moves the render levers:
    a room's textures are drawn per room, its lighting per attempt, a person's clothes and build per
    synthetic subject, each from its own stream (:func:`pharl_lib.simfall.looks.look_rng`)."""
    from .looks import everyday_person, look_rng

    backend = resolve_backend(backend)
    domain = task["domain"]
    look = look or {}
    r = seeding.rng(seed, domain, task["index"], attempt)
    room, mount = site_of(domain, task, seed)
    rngs = {"textures": look_rng(seed, "textures", domain, room),
            "lighting": look_rng(seed, "lighting", domain, task["index"], attempt)} if look else None
    scene = sample_scene(domain, width, r, room_rng=seeding.rng(seed, domain, "room", room),
                         camera_rng=seeding.rng(seed, domain, "mount", room, mount), look=look, look_rngs=rngs)
    scene.meta["duration_s"] = float(duration_s)
    optional = {"duration_s": float(duration_s), "slot": task["slot"],
                "subject_rng": seeding.rng(seed, domain, "subject", task["subject_index"])}
    scenario = _call_sample_scenario(backend.sample_scenario, domain, task["fall"], r, scene, optional)
    if look.get("people") == "everyday" and hasattr(scenario, "rgba"):
        person = everyday_person(look_rng(seed, "people", domain, task["subject_index"]))
        scenario.rgba, scenario.girth = person["rgba"], person["girth"]
    focus = focus_point(scene, getattr(scenario, "furniture", None))
    if focus is not None:                      # the person acts at a chair / bed / sofa: keep it in view
        aim_camera(scene, *focus)
    return scene, scenario
