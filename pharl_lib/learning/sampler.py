"""Batch samplers (paper §4.4: "physics-stratified sampling is enabled only for PHARL variants").

Both samplers build batches from *units*: ``per_traj`` (>= 2) windows of one trajectory, so every
anchor has trajectory positives besides its own second view. Batches hold row indices into the clip
array (``windows.csv`` rows), never the same window twice, and are a pure function of
``(seed, key, epoch)`` through :func:`pharl_lib.seeding.rng`.

- :class:`TrajectoryBatchSampler` (``stratified=False``): each epoch every window appears exactly once;
  units shuffled and packed into batches of at most ``batch_size`` windows. A last batch with a single
  trajectory is merged into the previous one.
- ``stratified=True``: every batch first takes, for each contact class (Head, Trunk), units from
  ``min(min_traj_per_class, #trajectories having that class)`` different trajectories, each unit
  holding a window of that class plus another window of the same trajectory (exact-class
  cross-trajectory positives of Eq. 6 exist in-batch); the rest is filled from the plain unit stream.
  Contact windows are thus over-sampled; the epoch has the plain sampler's number of batches.

A batch exceeds ``batch_size`` only when the plain sampler merges a single-trajectory remainder into
the last batch, or when ``batch_size < 2 * min_traj_per_class * per_traj`` (the contact quota wins).
"""
from __future__ import annotations

import numpy as np

from ..seeding import rng
from ..outcomes import HEAD, TRUNK


class TrajectoryBatchSampler:
    def __init__(self, rows, traj, labels=None, *, batch_size: int, seed: int, per_traj: int = 2,
                 stratified: bool = False, min_traj_per_class: int = 2, key: str = "train"):
        self.rows = np.asarray(rows, dtype=np.int64)            # (n,) global row indices
        self.traj = np.asarray(traj, dtype=np.int64)            # (n,) trajectory codes
        self.labels = (np.full(len(self.rows), -1, np.int64) if labels is None
                       else np.asarray(labels, dtype=np.int64))  # (n,)
        if not (len(self.rows) == len(self.traj) == len(self.labels)):
            raise ValueError("rows, traj and labels must have the same length")
        if per_traj < 2:
            raise ValueError("per_traj must be >= 2 (trajectory positives)")
        self.batch_size, self.seed, self.per_traj = int(batch_size), int(seed), int(per_traj)
        self.stratified, self.min_traj_per_class, self.key = bool(stratified), int(min_traj_per_class), key
        self._by_traj = {int(t): np.flatnonzero(self.traj == t) for t in np.unique(self.traj)}  # local idx
        # contact class -> trajectory -> local indices of that class
        self._by_class = {c: {t: idx[self.labels[idx] == c] for t, idx in self._by_traj.items()
                              if (self.labels[idx] == c).any()} for c in (HEAD, TRUNK)}

    def __len__(self) -> int:
        return len(self._plain(0))

    # -- plain ---------------------------------------------------------------------------------
    def _units(self, g: np.random.Generator) -> list[np.ndarray]:
        units = []
        for t in sorted(self._by_traj):
            idx = g.permutation(self._by_traj[t])
            chunks = [idx[i:i + self.per_traj] for i in range(0, len(idx), self.per_traj)]
            if len(chunks) > 1 and len(chunks[-1]) < self.per_traj:
                tail = chunks.pop()
                chunks[-1] = np.concatenate([chunks[-1], tail])
            units.extend(chunks)
        return [units[i] for i in g.permutation(len(units))]

    def _plain(self, epoch: int) -> list[np.ndarray]:
        g = rng(self.seed, "sampler", self.key, "plain", epoch)
        batches, cur = [], []
        for u in self._units(g):
            if cur and sum(map(len, cur)) + len(u) > self.batch_size:
                batches.append(np.concatenate(cur))
                cur = []
            cur.append(u)
        if cur:
            last = np.concatenate(cur)
            if batches and len(np.unique(self.traj[last])) < 2:
                batches[-1] = np.concatenate([batches[-1], last])
            else:
                batches.append(last)
        return batches

    # -- stratified ----------------------------------------------------------------------------
    def _stratified(self, epoch: int) -> list[np.ndarray]:
        n_batches = len(self._plain(epoch))
        g = rng(self.seed, "sampler", self.key, "stratified", epoch)
        pools = {c: [int(t) for t in g.permutation(sorted(d))] for c, d in self._by_class.items()}
        ptr = {c: 0 for c in pools}
        fill, fill_ptr = self._units(g), 0
        batches = []
        for _ in range(n_batches):
            taken: list[int] = []
            seen: set[int] = set()
            trajs_in: set[int] = set()

            def add(idx):
                for i in idx:
                    if int(i) not in seen:
                        seen.add(int(i))
                        taken.append(int(i))
                        trajs_in.add(int(self.traj[i]))

            for c in (HEAD, TRUNK):
                pool = pools[c]
                want = min(self.min_traj_per_class, len(pool))
                picked: list[int] = []
                while len(picked) < want:
                    t = pool[ptr[c] % len(pool)]
                    ptr[c] += 1
                    if t not in picked:
                        picked.append(t)
                for t in picked:
                    cls_idx = [i for i in self._by_class[c][t] if int(i) not in seen]
                    if not cls_idx:
                        continue
                    first = int(cls_idx[g.integers(len(cls_idx))])
                    rest = [int(i) for i in self._by_traj[t] if int(i) not in seen and int(i) != first]
                    unit = [first] + ([int(rest[g.integers(len(rest))])] if rest else [])
                    add(unit)
            tries = 0
            while len(taken) < self.batch_size and tries < len(fill):
                if fill_ptr >= len(fill):
                    fill, fill_ptr = self._units(g), 0
                u = [int(i) for i in fill[fill_ptr] if int(i) not in seen]
                fill_ptr += 1
                tries += 1
                room = self.batch_size - len(taken)
                if not u:
                    continue
                t = int(self.traj[u[0]])
                if len(u) > room:
                    if room < 2 and t not in trajs_in:
                        continue
                    u = u[:room]
                if len(u) < 2 and t not in trajs_in and len(self._by_traj[t]) > 1:
                    continue
                add(u)
            batches.append(np.asarray(taken, dtype=np.int64))
        return batches

    def batches(self, epoch: int) -> list[np.ndarray]:
        """The epoch's batches as arrays of global row indices."""
        local = self._stratified(epoch) if self.stratified else self._plain(epoch)
        return [self.rows[b] for b in local]
