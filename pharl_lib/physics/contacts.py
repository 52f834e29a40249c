"""Per-step body contact forces -> contact descriptors (docs/design.md §7; docs/physics.md §4 "Recipe").

Shared by the SimFall ground truth and the physics labeller. A record is one contact interval of one
body with the environment: the runs where its normal force exceeds ``eps`` (gaps shorter than
``merge_gap`` merged), [t_start, t_end) on the video clock, the whole-interval impulse sum(F dt), the
impact impulse over the first ``impact_window`` seconds, the approach speed at onset (body CoM speed
against the contact normal, m/s) and the peak force.
"""
from __future__ import annotations

import numpy as np

from ..outcomes import GROUPS, HEAD, SUPPORTED, TRUNK
from .humanoid import BODY_GROUP, sensor_layout

RECORD_KEYS = ("source", "boundary_frame", "group", "body", "t_start", "t_end", "impulse", "impact_impulse",
               "approach_speed", "peak_force")


def _runs(active: np.ndarray, gap_steps: int) -> list[tuple[int, int]]:
    """[start, end) runs of True in ``active``, merging gaps shorter than ``gap_steps``."""
    a = np.concatenate(([False], active, [False])).astype(np.int8)
    d = np.diff(a)
    starts, ends = np.flatnonzero(d == 1), np.flatnonzero(d == -1)
    if not starts.size:
        return []
    # a merged run starts at every run whose gap to the previous run's end is at least gap_steps
    new = np.flatnonzero(starts[1:] - ends[:-1] >= gap_steps) + 1
    first = np.concatenate((starts[:1], starts[new]))
    last = np.concatenate((ends[new - 1], ends[-1:]))
    return list(zip(first.tolist(), last.tolist()))


def contact_descriptors(forces: np.ndarray, bodies, dt: float, t_offset: float = 0.0, source: str = "window",
                        boundary_frame: int | None = None, velocities: np.ndarray | None = None,
                        directions: np.ndarray | None = None, eps: float = 1.0, merge_gap: float = 0.02,
                        impact_window: float = 0.1, groups: dict | None = None) -> list[dict]:
    """docs/design.md §7 records from per-step normal forces.

    forces: (T_steps, n_bodies) normal contact force (N); row i covers [t_offset + i dt, t_offset + (i+1) dt).
    velocities: optional (T_steps, n_bodies, 3) body CoM velocity (m/s) for the approach speed.
    directions: optional (T_steps, n_bodies, 3) net contact force on each body (its direction is the
    contact normal); without it the normal is +z (floor). ``groups`` maps body -> group (default
    BODY_GROUP). Records are sorted by (t_start, body).
    """
    gmap = groups or BODY_GROUP
    missing = [b for b in bodies if b not in gmap]
    if missing:
        raise ValueError(f"bodies without a group: {missing}")
    F = np.asarray(forces, dtype=np.float64)
    if F.ndim != 2 or F.shape[1] != len(bodies):
        raise ValueError(f"forces must be (T_steps, {len(bodies)}), got {F.shape}")
    if not np.isfinite(F).all():
        raise ValueError("forces contain NaN or inf")
    gap = max(1, int(round(merge_gap / dt)))
    n_imp = max(1, int(round(impact_window / dt)))
    recs = []
    active = F > eps
    names = list(bodies)
    for j in np.flatnonzero(active.any(axis=0)).tolist():     # the bodies with a contact, in order
        body, col = names[j], F[:, j]
        for s, e in _runs(active[:, j], gap):
            seg = col[s:e]
            speed = None
            if velocities is not None:
                v = np.asarray(velocities[max(s - 1, 0), j], dtype=np.float64)
                n = np.array([0.0, 0.0, 1.0])
                if directions is not None:
                    fd = np.asarray(directions[s, j], dtype=np.float64)
                    nn = np.linalg.norm(fd)
                    if nn > 1e-9:
                        n = fd / nn
                speed = float(max(0.0, -float(v @ n)))
            recs.append({
                "source": source,
                "boundary_frame": None if boundary_frame is None else int(boundary_frame),
                "group": gmap[body],
                "body": body,
                "t_start": float(t_offset + s * dt),
                "t_end": float(t_offset + e * dt),
                "impulse": float(seg.sum() * dt),
                "impact_impulse": float(seg[:n_imp].sum() * dt),
                "approach_speed": speed,
                "peak_force": float(seg.max()),
            })
    recs.sort(key=lambda r: (r["t_start"], r["body"]))
    return recs


def group_impulses(records, key: str = "impulse", reduce: str = "sum") -> dict:
    """Per group (``outcomes.GROUPS``) the sum (or max) of ``key`` over records (0.0 if none)."""
    out = {g: 0.0 for g in GROUPS}
    for r in records:
        v = float(r[key] or 0.0)
        out[r["group"]] = out[r["group"]] + v if reduce == "sum" else max(out[r["group"]], v)
    return out


def outcome_class(records, threshold: float = 0.0, key: str = "impact_impulse") -> int:
    """Outcome hierarchy: 2 Head if a head ``key`` exceeds ``threshold``, else 1 Trunk if a trunk one does,
    else 0 Supported (paper §3.4; the paper's threshold is 0.0 N·s)."""
    g = group_impulses(records, key, reduce="max")
    if g["head"] > threshold:
        return HEAD
    if g["trunk"] > threshold:
        return TRUNK
    return SUPPORTED


class ContactRecorder:
    """Records per-step body contact forces and velocities from a composed humanoid model's sensors.

    Call :meth:`record` after every ``mj_step``; one row is a vectorised copy from ``data.sensordata``.
    """

    def __init__(self, model, capacity: int = 4096):
        self.layout = sensor_layout(model)
        self.bodies = list(self.layout.bodies)
        self.dt = float(model.opt.timestep)
        lay = self.layout
        self._idx = np.concatenate([lay.normal.ravel(), lay.net.ravel(), lay.vel.ravel()])
        self._n = len(self.bodies)
        self._buf = np.zeros((capacity, self._idx.size))
        self.n_steps = 0

    def reset(self) -> None:
        """Forget the recorded steps (e.g. before a continuation)."""
        self.n_steps = 0

    def record(self, data) -> None:
        """Append this step's forces and velocities."""
        if self.n_steps == len(self._buf):
            self._buf = np.concatenate([self._buf, np.zeros_like(self._buf)])
        self._buf[self.n_steps] = data.sensordata[self._idx]
        self.n_steps += 1

    def last_speed(self) -> float:
        """Largest body speed (m/s) at the last recorded step (0.0 before any)."""
        if not self.n_steps:
            return 0.0
        n = self._n
        v = self._buf[self.n_steps - 1, 7 * n:].reshape(n, 3)
        return float(np.sqrt((v * v).sum(axis=1)).max())

    @property
    def forces(self) -> np.ndarray:
        """(T_steps, n_bodies) normal force (N)."""
        n = self._n
        return self._buf[:self.n_steps, :4 * n].reshape(-1, n, 4).sum(axis=2)

    @property
    def net_forces(self) -> np.ndarray:
        """(T_steps, n_bodies, 3) net contact force on each body (world frame, N)."""
        n = self._n
        return -self._buf[:self.n_steps, 4 * n:7 * n].reshape(-1, n, 3)

    @property
    def velocities(self) -> np.ndarray:
        """(T_steps, n_bodies, 3) body CoM linear velocity (m/s)."""
        n = self._n
        return self._buf[:self.n_steps, 7 * n:].reshape(-1, n, 3)

    def descriptors(self, source: str = "window", t_offset: float = 0.0, boundary_frame: int | None = None,
                    **kw) -> list[dict]:
        """docs/design.md §7 records of everything recorded so far (``t_offset``: video-clock time of step 0)."""
        return contact_descriptors(self.forces, self.bodies, self.dt, t_offset, source, boundary_frame,
                                   velocities=self.velocities, directions=self.net_forces, **kw)
