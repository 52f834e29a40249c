"""Contrastive Disentangling baseline (Jiang et al. 2024): instance- plus feature-level contrast.

What the paper fixes (§4.3): a "multi-head contrastive framework with auxiliary constraints promoting
feature diversity", on PHARL's encoder, data, trajectory positives and memory bank. No weights,
temperatures or head count.

What this project does (docs/objectives.md §5, following the released CD code's losses):

- instance level: Eq. (1), the shared multi-positive sum-inside-the-log InfoNCE over batch + bank with
  trajectory positives at the shared tau = 0.2 (CD's own 0.5 is replaced by the shared protocol);
- feature predictor (``build_extra``): p (D) -> Linear(D, C, no bias) - BN - ReLU - Linear(C, K, no
  bias) - BN(K) - Sigmoid, C = the backbone width, K = ``n_heads`` = 128 feature heads (CD's
  feature_num); it reads the pre-normalisation projection p, as CD's predictor reads the projector
  output. The BN before the sigmoid is kept: without it the heads saturate;
- feature level: f^A = heads of view 1 of window i, f^B = heads of view 2 of another window of the same
  trajectory (:func:`common.trajectory_partner`); the 2K head vectors (columns of f over the batch,
  length B) are L2-normalised and contrasted with NT-Xent at tau_F = 1.0: head k of A is positive with
  head k of B, the other 2K - 2 head vectors are negatives (in-batch only: the bank has no heads);
- normalised entropy NE = mean over all heads and rows of H_b(f)/log 2 (H_b the binary entropy, eps
  1e-12), **subtracted** as in the release: feature loss = CE_F - NE;
- total L = L_I + CE_F - NE, unweighted. It can be negative (NE <= 1).

Terms logged: ``instance``, ``feature`` (CE_F), ``entropy`` (NE).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import torch
from torch import nn
from torch.nn import functional as F

from ..objectives import motion_loss
from .common import Baseline, trajectory_partner


def feature_predictor(dim: int, hidden: int, n_heads: int) -> nn.Sequential:
    """CD's feature predictor: (n, dim) -> (n, n_heads) in (0, 1)."""
    return nn.Sequential(nn.Linear(dim, hidden, bias=False), nn.BatchNorm1d(hidden), nn.ReLU(inplace=True),
                         nn.Linear(hidden, n_heads, bias=False), nn.BatchNorm1d(n_heads), nn.Sigmoid())


def feature_nce(fa: torch.Tensor, fb: torch.Tensor, tau_f: float) -> torch.Tensor:
    """NT-Xent over head vectors. ``fa``, ``fb`` (B, K): head k of A <-> head k of B; mean over 2K rows."""
    k = fa.shape[1]
    x = F.normalize(torch.cat([fa.T, fb.T], 0), dim=1)                     # (2K, B) head vectors
    self_mask = torch.eye(2 * k, dtype=torch.bool, device=fa.device)
    logits = (x @ x.T / tau_f).masked_fill(self_mask, float("-inf"))       # (2K, 2K), self removed
    target = torch.cat([torch.arange(k, 2 * k), torch.arange(0, k)]).to(fa.device)   # (2K,) same head, other view
    return F.cross_entropy(logits, target)


def normalised_entropy(f: torch.Tensor, eps: float = 1e-12) -> torch.Tensor:
    """Mean binary entropy of ``f`` in (0, 1), in bits (1 at f = 0.5, 0 at saturation)."""
    h = -(f * torch.log(f + eps) + (1 - f) * torch.log(1 - f + eps))
    return h.mean() / math.log(2.0)


@dataclass(frozen=True)
class ContrastiveDisentangling(Baseline):
    """L_I (trajectory InfoNCE, bank) + feature-level NT-Xent - normalised entropy."""

    n_heads: int = 128
    tau_f: float = 1.0
    uses_form = True

    def build_extra(self, tcfg, model) -> nn.Module:
        return feature_predictor(int(tcfg.embed_dim), int(model.backbone.out_dim), self.n_heads)

    def __call__(self, *, z, p, traj, label, window, bank, tcfg, spec, extra, **_):
        inst = motion_loss(z, traj, label, window, bank, tau=tcfg.tau, mask=False, form=spec.form)
        b = p.shape[0] // 2
        f = extra(p)                                                       # (2B, K) in (0, 1)
        j = trajectory_partner(traj[:b], window[:b])                       # (B,)
        ce_f = feature_nce(f[:b], f[b:][j], self.tau_f)
        ne = normalised_entropy(f)
        total = inst.loss + ce_f - ne
        return total, {"instance": inst.loss, "feature": ce_f, "entropy": ne}, {
            "used_motion": inst.n_used, "skipped_motion": inst.n_skipped}
