"""SimFall outcome calibration: simulate falls (no rendering) and print the outcome mix and impact speeds.

Usage: python -m pharl_lib.studies.simfall_outcomes [--n 40] [--adl 10] [--seed 0] [--domains caucafall,gmdcsa24,le2i,urfd]
       python -m pharl_lib.studies.simfall_outcomes --generator [--profile cpu] [--adl 20] [--verbose]

``--generator`` simulates the profile's own fall tasks (and the first ``--adl`` daily activities) with
exactly the generator's seeding and scenes (generate.make_trajectory's first attempt, no rendering) and
scores them as stats.trajectory_outcomes does (all "window" records, impulse > 0; head speed = the max
approach speed of the head group, pelvis speed = the max of the pelvis body).

Outcome per fall from the ground-truth contacts after the onset (paper hierarchy, impulse > 0):
Head = a head contact, Trunk = a trunk (pelvis/abdomen/thorax) contact but no head, Supported = neither.
Impact speeds are the largest approach speeds of the head's and the pelvis's contacts after the onset.
"""
from __future__ import annotations

import argparse
import time
from collections import Counter

import numpy as np

from ..simfall.scenarios import sample_scenario
from ..simfall.scene import minimal_scene
from ..simfall.episode import SimulationUnstable, simulate
from ..outcomes import CLASS_NAMES, LABEL_GROUPS
from ..seeding import rng

NAMES = dict(enumerate(CLASS_NAMES))


def fall_outcome(sc, contacts):
    """(class, head speed, pelvis speed) from contacts starting after the onset; a body's impact speed is
    the largest approach speed of its contacts."""
    after = [c for c in contacts if c["t_start"] >= sc.onset_s]
    first = {}
    for c in after:
        if c["body"] not in first or c["approach_speed"] > first[c["body"]]["approach_speed"]:
            first[c["body"]] = c
    groups = {c["group"] for c in after}
    cls = 2 if "head" in groups else 1 if "trunk" in groups else 0
    hs = first["head"]["approach_speed"] if "head" in first else None
    ps = first["pelvis"]["approach_speed"] if "pelvis" in first else None
    return cls, hs, ps


def fall_direction(sc, r):
    """Where the thorax moved from the onset to the first trunk or head strike (the end without one),
    in the person's frame at the onset."""
    fps = r.fps
    f0 = min(int(sc.onset_s * fps), len(r.joints) - 1)
    hits = [c["t_start"] for c in r.contacts if c["group"] in LABEL_GROUPS and c["t_start"] >= sc.onset_s]
    f1 = min(int(min(hits) * fps), len(r.joints) - 1) if hits else len(r.joints) - 1
    dxy = r.joints[f1, 8, :2] - r.joints[f0, 8, :2]
    h = sc.start[2] if sc.activity in ("stand", "walk") else None
    if h is None:   # seated: heading from the pelvis-to-knee direction at the onset
        v = (r.joints[f0, 2, :2] + r.joints[f0, 5, :2]) / 2 - r.joints[f0, 0, :2]
        h = float(np.arctan2(v[1], v[0]))
    fwd = np.array([np.cos(h), np.sin(h)])
    left = np.array([-fwd[1], fwd[0]])
    a, b = float(dxy @ fwd), float(dxy @ left)
    if abs(a) >= abs(b):
        return "forward" if a > 0 else "backward"
    return "left" if b > 0 else "right"


def stats_outcome(contacts):
    """(class, head speed, pelvis speed) as stats.trajectory_outcomes scores a trajectory's records."""
    from ..simfall.stats import record_outcome  # noqa: PLC0415

    out = record_outcome(contacts)
    return out["class"], out["head_speed"], out["pelvis_speed"]


def fast_trunk_head_contact(contacts, limit: float = 1.0):
    """The fastest trunk or head contact after the start if it exceeds ``limit`` m/s (an ADL must have none)."""
    v = [c["approach_speed"] for c in contacts if c["group"] in LABEL_GROUPS and c["t_start"] > 0.05]
    return max(v) if v and max(v) > limit else None


class FallTally:
    """Outcome mix (overall and per protective response) and impact speeds over simulated falls."""

    def __init__(self):
        self.mix, self.by_resp, self.speeds = Counter(), {}, {"head": [], "pelvis": []}

    def add(self, response: str, cls: int, head, pelvis) -> None:
        self.mix[cls] += 1
        self.by_resp.setdefault(response, Counter())[cls] += 1
        for name, v in (("head", head), ("pelvis", pelvis)):
            if v is not None and v == v:                    # None or NaN: no such contact
                self.speeds[name].append(float(v))

    def report(self, header: str) -> None:
        n = sum(self.mix.values())
        print(f"{header}: falls simulated {n}")
        for k in (2, 1, 0):
            print(f"  {NAMES[k]:9s} {self.mix[k]:3d}  {100 * self.mix[k] / max(n, 1):5.1f} %")
        for resp, c in sorted(self.by_resp.items()):
            print(f"  response {resp:12s} " + "  ".join(f"{NAMES[k]} {c[k]}" for k in (2, 1, 0)))
        for name, v in self.speeds.items():
            if v:
                q = np.quantile(v, [0.1, 0.25, 0.5, 0.75, 0.9])
                inside = np.mean((np.array(v) >= 1.0) & (np.array(v) <= 5.0))
                print(f"  {name} impact speed m/s (n={len(v)}): q10 {q[0]:.2f} q25 {q[1]:.2f} median {q[2]:.2f} "
                      f"q75 {q[3]:.2f} q90 {q[4]:.2f}; in [1, 5]: {100 * inside:.0f} %")


def _fmt(v):
    return None if v is None or v != v else round(v, 2)


def main_generator(a):
    """The profile's generated falls (and ADLs), seeded as the generator seeds attempt 0 (an unstable one
    is retried with the next attempt, as the generator does)."""
    from ..config import load_config  # noqa: PLC0415
    from ..simfall.generate import plan_tasks, sample_task  # noqa: PLC0415

    cfg = load_config(a.profile)
    s = cfg.simfall
    tasks = plan_tasks(cfg)
    falls = [t for t in tasks if t["fall"]]
    all_adls = [t for t in tasks if not t["fall"]]
    adls = all_adls[:: max(1, len(all_adls) // max(a.adl, 1))][: a.adl]
    tally, walls, unstable = FallTally(), [], 0
    adl_fast, adl_trunk, n_adl = 0, 0, 0
    for task in falls + adls:
        res = None
        for attempt in range(int(s.max_retries) + 1):
            scene, sc = sample_task(task, int(s.seed), int(s.width), float(s.duration_s), attempt)
            try:
                res = simulate(sc, scene, sim_dt=float(s.sim_dt))
                break
            except SimulationUnstable as e:
                unstable += 1
                print(f"unstable: {task['traj_id']} attempt {attempt}: {e}")
        if res is None:
            continue
        walls.append(res.wall_seconds)
        cls, h, p = stats_outcome(res.contacts)
        if task["fall"]:
            tally.add(sc.response, cls, h, p)
            if a.verbose:
                print(f"{task['traj_id']} {sc.activity:9s} {sc.initiation:12s} {sc.direction:8s} {sc.response:12s} "
                      f"-> {NAMES[cls]:9s} head {_fmt(h)} pelvis {_fmt(p)}")
        else:
            n_adl += 1
            adl_trunk += cls > 0
            fast = fast_trunk_head_contact(res.contacts)
            if fast is not None:
                adl_fast += 1
                print(f"  ADL {task['traj_id']} {sc.activity}: trunk/head contact at {fast:.2f} m/s")
    tally.report(f"profile {cfg.profile} (unstable attempts {unstable})")
    print(f"ADLs simulated: {n_adl}; with a trunk/head contact: {adl_trunk}; faster than 1 m/s: {adl_fast}")
    print(f"wall time per trajectory: mean {np.mean(walls):.3f} s")


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--generator", action="store_true", help="the profile's generated tasks (generator seeding)")
    ap.add_argument("--profile", default="cpu")
    ap.add_argument("--n", type=int, default=40)
    ap.add_argument("--adl", type=int, default=10)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--domains", default="caucafall,gmdcsa24,le2i,urfd")
    ap.add_argument("--verbose", action="store_true")
    a = ap.parse_args(argv)
    if a.generator:
        return main_generator(a)
    doms = a.domains.split(",")
    tally, walls, unstable, dir_ok = FallTally(), [], 0, Counter()
    for i in range(a.n):
        dom = doms[i % len(doms)]
        scene = minimal_scene(dom)
        sc = sample_scenario(dom, True, rng(a.seed, "bench", dom, i), scene)
        try:
            r = simulate(sc, scene)
        except SimulationUnstable as e:
            unstable += 1
            print(f"unstable: {sc.initiation}/{sc.response}: {e}")
            continue
        walls.append(r.wall_seconds)
        cls, h, p = fall_outcome(sc, r.contacts)
        got = fall_direction(sc, r)
        dir_ok[sc.direction, got == sc.direction] += 1
        tally.add(sc.response, cls, h, p)
        if a.verbose:
            print(f"{i:3d} {dom:9s} {sc.activity:9s} {sc.initiation:12s} {sc.direction:8s} {sc.response:12s} "
                  f"-> {NAMES[cls]:9s} went {got:8s} head {_fmt(h)} pelvis {_fmt(p)}")
    tally.report(f"minimal scenes (unstable {unstable})")
    for dname in ("forward", "backward", "left", "right"):
        ok, bad = dir_ok[dname, True], dir_ok[dname, False]
        if ok + bad:
            print(f"  direction {dname:8s}: {ok}/{ok + bad} went that way")
    adl_fast = 0
    for i in range(a.adl):
        dom = doms[i % len(doms)]
        scene = minimal_scene(dom)
        sc = sample_scenario(dom, False, rng(a.seed, "bench-adl", dom, i), scene)
        r = simulate(sc, scene)
        walls.append(r.wall_seconds)
        fast = fast_trunk_head_contact(r.contacts)
        if fast is not None:
            adl_fast += 1
            print(f"  ADL {sc.activity}: trunk/head contact at {fast:.2f} m/s")
    print(f"ADLs simulated: {a.adl}; with a trunk/head contact faster than 1 m/s: {adl_fast}")
    print(f"wall time per trajectory: mean {np.mean(walls):.3f} s, max {np.max(walls):.3f} s "
          f"(6-s trajectories, dt 2 ms)")


if __name__ == "__main__":
    t0 = time.perf_counter()
    main()
    print(f"total {time.perf_counter() - t0:.1f} s")
