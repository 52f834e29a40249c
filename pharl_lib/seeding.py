"""The one seeding helper: every random choice takes a generator derived from (seed, *keys).

No global RNG is touched except by :func:`seed_torch`, which the trainer calls once per run.
"""
from __future__ import annotations

import hashlib

import numpy as np


def _key_ints(keys) -> list[int]:
    out = []
    for k in keys:
        if isinstance(k, (int, np.integer)):
            out.append(int(k) & 0xFFFFFFFF)
        else:
            out.append(int.from_bytes(hashlib.sha256(str(k).encode()).digest()[:4], "little"))
    return out


def rng(seed: int, *keys) -> np.random.Generator:
    """A numpy Generator determined by ``seed`` and any string/int ``keys`` (e.g. a trajectory id)."""
    return np.random.default_rng(np.random.SeedSequence([int(seed) & 0xFFFFFFFF, *_key_ints(keys)]))


def derive_seed(seed: int, *keys) -> int:
    """A 31-bit integer seed determined by ``seed`` and ``keys`` (for libraries that want an int)."""
    return int(np.random.SeedSequence([int(seed) & 0xFFFFFFFF, *_key_ints(keys)]).generate_state(1)[0] & 0x7FFFFFFF)


def torch_generator(seed: int, *keys):
    """A ``torch.Generator`` determined by ``seed`` and ``keys``."""
    import torch

    g = torch.Generator()
    g.manual_seed(derive_seed(seed, *keys))
    return g


def seed_torch(seed: int, num_threads: int | None = None) -> None:
    """Make torch deterministic on CPU for one run (global state: call once, from the trainer)."""
    import torch

    torch.manual_seed(derive_seed(seed, "torch"))
    torch.use_deterministic_algorithms(True, warn_only=True)
    if num_threads:
        torch.set_num_threads(int(num_threads))
