"""Memory bank (FIFO order, metadata, frozen mode, masks before enqueue) and batch samplers."""
import numpy as np
import pytest
import torch

from pharl_lib.learning.bank import MemoryBank
from pharl_lib.learning.objectives import build_relations
from pharl_lib.learning.sampler import TrajectoryBatchSampler
from pharl_lib.seeding import rng


def _enq(bank, start, n, dim=4):
    z = torch.arange(start, start + n, dtype=torch.float32).view(n, 1).expand(n, dim)   # row value = id
    ids = torch.arange(start, start + n)
    bank.enqueue(z, ids % 3, ids % 3, ids)
    return ids


def test_bank_fifo_order_and_wraparound():
    bank = MemoryBank(5, 4)
    assert len(bank) == 0 and not bank.valid.any()
    _enq(bank, 0, 3)
    assert len(bank) == 3 and bank.window[:3].tolist() == [0, 1, 2] and bank.ptr == 3
    _enq(bank, 3, 4)                        # wraps: slots 3, 4, 0, 1
    assert bank.window.tolist() == [5, 6, 2, 3, 4] and bank.ptr == 2 and len(bank) == 5
    # the oldest entry is overwritten first
    _enq(bank, 7, 1)
    assert bank.window.tolist() == [5, 6, 7, 3, 4]
    assert bank.emb[2, 0] == 7.0 and bank.label[2] == 7 % 3 and bool(bank.contact[2]) == (7 % 3 in (1, 2))
    # more than the bank holds: only the newest survive, in order
    _enq(bank, 100, 12)
    live = sorted(bank.window.tolist())
    assert live == list(range(107, 112))
    assert bank.n_written == 3 + 4 + 1 + 12


def test_bank_frozen_and_state_roundtrip():
    bank = MemoryBank(6, 4)
    _enq(bank, 0, 2)
    with bank.frozen():
        assert bank.is_frozen
        _enq(bank, 10, 3)                   # no-op
    assert not bank.is_frozen and bank.window[:3].tolist() == [0, 1, -1] and len(bank) == 2
    other = MemoryBank(6, 4)
    other.load_state_dict(bank.state_dict())
    assert torch.equal(other.emb, bank.emb) and other.ptr == bank.ptr and torch.equal(other.valid, bank.valid)
    with pytest.raises(ValueError):
        MemoryBank(7, 4).load_state_dict(bank.state_dict())


def test_masks_are_built_before_enqueue():
    bank = MemoryBank(8, 4)
    traj, label, window = torch.tensor([0, 0, 1, 1]), torch.tensor([2, 2, 0, 0]), torch.tensor([0, 0, 1, 1])
    rel = build_relations(traj, label, window, bank.candidates())
    assert rel.cand.shape == (4, 12) and not rel.cand[:, 4:].any()       # empty bank: no bank columns valid
    bank.enqueue(torch.ones(4, 4), traj, label, window)
    rel2 = build_relations(traj, label, window, bank.candidates())
    # the same windows seen again: an anchor's stale copies of its own window are excluded from every
    # set; the other windows' copies stay candidates
    assert rel2.cand[0, 4:8].tolist() == [False, False, True, True]
    assert rel2.cand[2, 4:8].tolist() == [True, True, False, False]
    assert not rel2.pos_traj[:, 4:8].any()
    rel3 = build_relations(traj, label, torch.tensor([5, 5, 6, 6]), bank.candidates())
    assert rel3.pos_traj[0, 4:8].tolist() == [True, True, False, False]


def _toy(n_traj=10, per=5, seed=0):
    g = rng(seed, "toy")
    traj = np.repeat(np.arange(n_traj), per)
    labels = np.zeros(len(traj), np.int64)
    for t in range(n_traj):                 # trajectories 0-2 have Head windows, 3-5 Trunk windows
        idx = np.flatnonzero(traj == t)
        if t < 3:
            labels[idx[g.integers(per)]] = 2
        elif t < 6:
            labels[idx[:2]] = 1
    rows = np.arange(len(traj)) + 1000      # global row ids differ from local positions
    return rows, traj, labels


def _check_common(batches, rows, traj, per_traj_ok=True):
    row_to_traj = dict(zip(rows, traj))
    for b in batches:
        assert len(set(b.tolist())) == len(b), "duplicate window in a batch"
        ts, counts = np.unique([row_to_traj[r] for r in b], return_counts=True)
        assert len(ts) >= 2
        if per_traj_ok:
            assert counts.min() >= 2, "a trajectory with a single window in a batch"


def test_plain_sampler_covers_each_window_once_and_is_deterministic():
    rows, traj, labels = _toy()
    s = TrajectoryBatchSampler(rows, traj, labels, batch_size=8, seed=3)
    b0 = s.batches(0)
    _check_common(b0, rows, traj)
    assert sorted(np.concatenate(b0).tolist()) == sorted(rows.tolist())
    assert all(len(b) <= 8 + 3 for b in b0)
    again = TrajectoryBatchSampler(rows, traj, labels, batch_size=8, seed=3).batches(0)
    assert all(np.array_equal(a, b) for a, b in zip(b0, again))
    assert not all(np.array_equal(a, b) for a, b in zip(b0, s.batches(1)))
    assert len(s) == len(b0)


def test_stratified_sampler_guarantees():
    rows, traj, labels = _toy()
    row_to = {r: (t, y) for r, t, y in zip(rows, traj, labels)}
    s = TrajectoryBatchSampler(rows, traj, labels, batch_size=12, seed=1, stratified=True)
    for epoch in range(3):
        batches = s.batches(epoch)
        assert len(batches) == len(TrajectoryBatchSampler(rows, traj, labels, batch_size=12, seed=1))
        _check_common(batches, rows, traj)
        for b in batches:
            assert len(b) <= 12
            head_traj = {row_to[r][0] for r in b if row_to[r][1] == 2}
            trunk_traj = {row_to[r][0] for r in b if row_to[r][1] == 1}
            assert len(head_traj) >= 2 and len(trunk_traj) >= 2
    b1 = TrajectoryBatchSampler(rows, traj, labels, batch_size=12, seed=1, stratified=True).batches(2)
    assert all(np.array_equal(a, b) for a, b in zip(s.batches(2), b1))


def test_stratified_with_a_single_head_trajectory():
    rows, traj, labels = _toy()
    labels = labels.copy()
    labels[(traj == 1) | (traj == 2)] = 0          # only trajectory 0 keeps a Head window
    s = TrajectoryBatchSampler(rows, traj, labels, batch_size=10, seed=0, stratified=True)
    for b in s.batches(0):
        assert any(labels[r - 1000] == 2 for r in b)   # the one Head trajectory is in every batch
        _check_common([b], rows, traj)
