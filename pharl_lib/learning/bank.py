"""Shared memory bank (paper §4.4; docs/objectives.md §8): a FIFO ring buffer of detached embeddings.

Each slot stores the embedding and the metadata the relation masks need: trajectory code, physics
label, contact flag, window code, and a valid flag (empty slots are excluded from every set). The
trainer reads :meth:`MemoryBank.candidates` to build the masks **before** it enqueues the current
batch (after the optimiser step), so a batch is never compared with its own enqueued copy. Inside
``with bank.frozen():`` (validation) :meth:`enqueue` is a no-op. Its entries come from the online encoder
(they lag about ``size / (2 * batch)`` steps, mild at lr 1e-4), or, for a spec with a momentum encoder
(HNM, ``MethodSpec.momentum``), are that encoder's keys: then the bank is MoCo's queue (``learning/step.py``).
"""
from __future__ import annotations

from contextlib import contextmanager

import torch

from .objectives import Candidates, is_contact


class MemoryBank:
    def __init__(self, size: int, dim: int):
        self.size, self.dim = int(size), int(dim)
        self.emb = torch.zeros(self.size, self.dim)                        # (K, D)
        self.traj = torch.full((self.size,), -1, dtype=torch.long)         # (K,)
        self.label = torch.full((self.size,), -1, dtype=torch.long)        # (K,)
        self.window = torch.full((self.size,), -1, dtype=torch.long)       # (K,)
        self.contact = torch.zeros(self.size, dtype=torch.bool)            # (K,)
        self.valid = torch.zeros(self.size, dtype=torch.bool)              # (K,)
        self.ptr = 0            # next slot to write
        self.n_written = 0      # total entries ever enqueued
        self._frozen = False

    def __len__(self) -> int:
        return int(self.valid.sum())

    @property
    def is_frozen(self) -> bool:
        return self._frozen

    @contextmanager
    def frozen(self):
        """No enqueue inside the block (validation)."""
        prev, self._frozen = self._frozen, True
        try:
            yield self
        finally:
            self._frozen = prev

    def candidates(self) -> Candidates:
        """Snapshot (clones) of the bank as extra candidate columns for the objectives."""
        return Candidates(self.emb.clone(), self.traj.clone(), self.label.clone(), self.window.clone(),
                          self.valid.clone())

    @torch.no_grad()
    def enqueue(self, z: torch.Tensor, traj: torch.Tensor, label: torch.Tensor, window: torch.Tensor) -> None:
        """Write (n, D) embeddings and their (n,) metadata at the FIFO head (oldest slots overwritten)."""
        if self._frozen or self.size == 0:
            return
        n = n_in = z.shape[0]
        if z.shape[1] != self.dim:
            raise ValueError(f"bank holds {self.dim}-d embeddings, got {tuple(z.shape)}")
        z, traj, label, window = z.detach().float(), traj.long(), label.long(), window.long()
        if n > self.size:   # only the newest `size` entries survive
            z, traj, label, window = z[-self.size:], traj[-self.size:], label[-self.size:], window[-self.size:]
            self.ptr = (self.ptr + n - self.size) % self.size
            n = self.size
        slots = (self.ptr + torch.arange(n)) % self.size                   # (n,) wraps around
        self.emb[slots] = z
        self.traj[slots] = traj
        self.label[slots] = label
        self.window[slots] = window
        self.contact[slots] = is_contact(label)
        self.valid[slots] = True
        self.ptr = int((self.ptr + n) % self.size)
        self.n_written += int(n_in)

    def state_dict(self) -> dict:
        return {"emb": self.emb.clone(), "traj": self.traj.clone(), "label": self.label.clone(),
                "window": self.window.clone(), "contact": self.contact.clone(), "valid": self.valid.clone(),
                "ptr": int(self.ptr), "n_written": int(self.n_written)}

    def load_state_dict(self, state: dict) -> None:
        if tuple(state["emb"].shape) != (self.size, self.dim):
            raise ValueError(f"bank state has shape {tuple(state['emb'].shape)}, expected {(self.size, self.dim)}")
        for k in ("emb", "traj", "label", "window", "contact", "valid"):
            setattr(self, k, state[k].clone())
        self.ptr, self.n_written = int(state["ptr"]), int(state["n_written"])
