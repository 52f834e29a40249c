"""Barlow Twins baseline (Zbontar et al. 2021): decorrelating the embedding dimensions.

What the paper fixes (§4.3): a Barlow Twins baseline ("decorrelation of embedding dimensions via a
cross-correlation objective") on PHARL's encoder, data and trajectory-consistent positives. Nothing
about lambda, the projector or where the loss is applied.

What Zbontar et al. fix (Algorithm 1 and §4 of their paper): a projector of three linear layers
(8192 units; BN and ReLU after the first two), the loss on the projector outputs of two views, each
dimension batch-normalised (BN without affine), C = Z_A^T Z_B / B, and
L = sum_i (1 - C_ii)^2 + lambda sum_{i != j} C_ij^2 with lambda = 5e-3 at D = 8192, B = 2048, LARS.

What this project does (docs/objectives.md §3):

- the projector is that of the paper (``heads.barlow_twins_projector``: C -> D -> D -> D, spec
  ``head="barlow-twins"``), in place of the shared two-layer head; the loss reads its output ``p``
  (before the L2 normalisation: normalising first would couple the dimensions); the evaluated embedding
  is z = normalise(p), D-dimensional, as for every method;
- the loss as the paper's: each dimension standardised over the batch (mean 0, biased variance, eps
  1e-5, the non-affine BatchNorm), C = (1/B) Zhat_A^T Zhat_B (D x D);
- A/B rows: view 1 of window i and view 2 of another window of the same trajectory
  (:func:`common.trajectory_partner`), so the positives are temporal, as for every baseline;
- D, B and lambda are settings (``train.bt_dim``, ``train.bt_batch_size``, ``train.bt_lambda``; the
  tuning study measures them, ``pharl_lib/studies/tuning.py``). Their defaults (0) keep what they were
  derived from: D = ``train.embed_dim`` (128), B = ``train.batch_size`` (32 in ``cpu``), **lambda = 1/D**.
  The original 5e-3 was tuned for D = 8192 with B = 2048. With B < D the off-diagonal entries cannot
  all vanish: for uncorrelated dimensions each C_ij^2 is ~1/B, so the redundancy term sits at a floor
  ~ lambda D(D-1)/B against a diagonal term of size up to D. The original's floor/diagonal ratio is
  5e-3 * 8191 / 2048 ~ 0.02; lambda = 1/D gives (D-1)/(D B) ~ 1/B ~ 0.016-0.03 at this project's batch
  sizes, the same balance, and is the 1/D heuristic of Tsai et al. 2021 (arXiv 2104.13712). Keeping
  5e-3 at D = 128 would weight redundancy ~1.6x less than 1/D;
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
    """Barlow Twins on its BN projector's output; lambda from ``train.bt_lambda`` (0: 1/D)."""

    eps: float = 1e-5
    uses_bank = False
    reads_train = ("bt_lambda",)

    @staticmethod
    def lambda_for(dim: int, tcfg=None) -> float:
        """lambda: ``tcfg.bt_lambda`` when positive, else 1/D (``tcfg`` None: 1/D)."""
        lam = float(getattr(tcfg, "bt_lambda", 0.0) or 0.0)
        return lam if lam > 0 else 1.0 / dim

    def train_settings(self, tcfg) -> dict:
        """The shared train settings a run of Barlow Twins takes from its own: ``embed_dim`` = D
        (``bt_dim``), ``batch_size`` = B (``bt_batch_size``), each only when set (non-zero)."""
        out = {}
        if tcfg.bt_dim:
            out["embed_dim"] = int(tcfg.bt_dim)
        if tcfg.bt_batch_size:
            out["batch_size"] = int(tcfg.bt_batch_size)
        return out

    def __call__(self, *, p, traj, window, tcfg=None, **_):
        b = p.shape[0] // 2
        j = trajectory_partner(traj[:b], window[:b])                       # (B,) same-trajectory partner
        loss, on, off = barlow_twins_loss(p[:b], p[b:][j], self.lambda_for(p.shape[1], tcfg), self.eps)
        return loss, {"bt": loss, "on_diag": on, "off_diag": off}, {}
