"""Barlow Twins baseline (Zbontar et al. 2021): decorrelating the embedding dimensions.

What the paper fixes (§4.3): a Barlow Twins baseline ("decorrelation of embedding dimensions via a
cross-correlation objective") on PHARL's encoder, data and trajectory-consistent positives. Nothing
about lambda, the projector or where the loss is applied.

What this project does (docs/objectives.md §3):

- the loss is computed on the **pre-normalisation** projection ``p`` (the encoder head's output):
  each dimension is standardised over the batch (mean 0, biased variance, eps 1e-5, as the non-affine
  BatchNorm of the original), C = (1/B) Zhat_A^T Zhat_B (D x D), and
  L = sum_i (1 - C_ii)^2 + lambda sum_{i != j} C_ij^2. L2-normalising first would couple the
  dimensions; the evaluated embedding is still the normalised z;
- A/B rows: view 1 of window i and view 2 of another window of the same trajectory
  (:func:`common.trajectory_partner`), so the positives are temporal, as for every baseline;
- **lambda = 1/D** (``lambd=None``; 1/128 for the default D = 128). The original 5e-3 was tuned for
  D = 8192 with B = 2048. With B < D the off-diagonal entries cannot all vanish: for uncorrelated
  dimensions each C_ij^2 is ~1/B, so the redundancy term sits at a floor ~ lambda D(D-1)/B against a
  diagonal term of size up to D. The original's floor/diagonal ratio is 5e-3 * 8191 / 2048 ~ 0.02;
  lambda = 1/D gives (D-1)/(D B) ~ 1/B ~ 0.016-0.03 at this project's batch sizes, the same balance,
  and is the 1/D heuristic of Tsai et al. 2021 (arXiv 2104.13712). Keeping 5e-3 at D = 128 would
  weight redundancy ~1.6x less than 1/D;
- no negatives: no memory bank (``bank=False``) and tau is unused. The trainer's AdamW at the shared
  lr replaces LARS (optimiser shared across methods).

Terms logged: ``on_diag`` and ``off_diag`` (unweighted), their sum with lambda being the loss.
"""
from __future__ import annotations

from dataclasses import dataclass

import torch

from .common import Baseline, trajectory_partner, zero_like


def standardise(x: torch.Tensor, eps: float = 1e-5) -> torch.Tensor:
    """Per-dimension batch standardisation (BatchNorm1d, affine=False, training statistics): (B, D)."""
    mean = x.mean(0, keepdim=True)                                         # (1, D)
    var = x.var(0, unbiased=False, keepdim=True)                           # (1, D)
    return (x - mean) / torch.sqrt(var + eps)


def barlow_twins_loss(a: torch.Tensor, b: torch.Tensor, lambd: float, eps: float = 1e-5):
    """Barlow Twins on paired rows ``a``, ``b`` (B, D). Returns ``(loss, on_diag, off_diag)``."""
    if a.shape[0] < 2:   # a batch of one has no variance to standardise
        z = zero_like(a) + zero_like(b)
        return z, z, z
    c = standardise(a, eps).T @ standardise(b, eps) / a.shape[0]           # (D, D) cross-correlation
    diag = torch.diagonal(c)                                               # (D,)
    on = (1 - diag).pow(2).sum()
    off = c.pow(2).sum() - diag.pow(2).sum()
    return on + lambd * off, on, off


@dataclass(frozen=True)
class BarlowTwins(Baseline):
    """Barlow Twins on the pre-normalisation projection; ``lambd=None`` means 1/D (module docstring)."""

    lambd: float | None = None
    eps: float = 1e-5
    uses_bank = False

    def lambda_for(self, dim: int) -> float:
        return 1.0 / dim if self.lambd is None else float(self.lambd)

    def __call__(self, *, p, traj, window, **_):
        b = p.shape[0] // 2
        j = trajectory_partner(traj[:b], window[:b])                       # (B,) same-trajectory partner
        loss, on, off = barlow_twins_loss(p[:b], p[b:][j], self.lambda_for(p.shape[1]), self.eps)
        return loss, {"bt": loss, "on_diag": on, "off_diag": off}, {}
