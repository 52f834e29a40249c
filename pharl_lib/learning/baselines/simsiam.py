"""SimSiam baseline (Chen & He 2021): predictor + stop-gradient, with a third phase-bucket view.

What the paper fixes (§4.3): SimSiam with "two augmented views of the anchor window plus one additional
motion-equivalent view sampled from a coarse temporal-phase bucket (early/mid/late)", on PHARL's
encoder. Nothing about the predictor, how the three views are combined, or the bucket's definition.

What this project does (docs/objectives.md §4):

- views: the trainer's two augmentations of the window plus a view of another window of the same
  trajectory in the same tertile of its clock (``phase_view=True``; bucket and partner rules in
  ``learning/phase.py``), so z is (3B, D), stacked view 1, view 2, phase view;
- projector f = SimSiam's own (``heads.simsiam_projector``, spec ``head="simsiam"``: three Linear layers
  C -> C -> C -> D, BN after each, ReLU after the first two, the output BN without affine, as in Chen &
  He's released builder), in place of the shared two-layer head; its output ``p`` is the SimSiam z;
  predictor h = Linear(D, D/4) - BN - ReLU - Linear(D/4, D), the 2048-512-2048 bottleneck ratio of the
  original, trained with the encoder (``build_extra``);
- the evaluated embedding is the encoder's z = normalise(p), the normalised projector output, as for
  every method (the predictor output is never scored; ``evaluation.features = "h"`` scores the backbone
  features, where SimSiam's own linear evaluation reads);
- loss: D(a, b) = -cos(a, b); L = 1/(V(V-1)) sum_{a != b} mean_i D(h(p_a,i), sg(p_b,i)) over the
  6 ordered view pairs (V = 3), the symmetric two-view loss generalised; sg = ``detach``;
- no negatives, so no memory bank: ``bank=True`` is refused (``common.Baseline.validate``); tau unused;
  optimiser: the shared AdamW at the shared lr (no SGD / fixed-predictor-lr schedule).

A collapsed SimSiam reaches the minimum -1, so min-validation-loss selection can pick a collapsed
encoder: read the collapse monitor (``val_z_std`` in log.jsonl, ``collapse`` in result.json).
"""
from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import nn
from torch.nn import functional as F

from .common import Baseline


def predictor(dim: int, hidden: int) -> nn.Sequential:
    """SimSiam predictor h: (n, dim) -> (n, dim) through a BN-ReLU bottleneck of width ``hidden``."""
    return nn.Sequential(nn.Linear(dim, hidden, bias=False), nn.BatchNorm1d(hidden), nn.ReLU(inplace=True),
                         nn.Linear(hidden, dim))


def simsiam_loss(p: torch.Tensor, q: torch.Tensor, n_views: int) -> torch.Tensor:
    """Mean over ordered view pairs a != b of -cos(q_a, sg(p_b)).

    ``p`` (V*B, D) projections, ``q`` (V*B, D) predictions, both stacked view by view.
    """
    v = int(n_views)
    pv = F.normalize(p.detach(), dim=1).view(v, -1, p.shape[1])            # (V, B, D) stop-gradient targets
    qv = F.normalize(q, dim=1).view(v, -1, q.shape[1])                     # (V, B, D)
    cos = torch.einsum("abd,cbd->acb", qv, pv).mean(2)                     # (V, V) mean cos(q_a, p_c)
    off = ~torch.eye(v, dtype=torch.bool, device=p.device)
    return -cos[off].mean()


@dataclass(frozen=True)
class SimSiam(Baseline):
    """Predictor + stop-gradient over the two augmentations and the phase-bucket view."""

    hidden_ratio: int = 4     # predictor bottleneck D / hidden_ratio
    uses_bank = False
    phase_view = True

    def build_extra(self, tcfg, model) -> nn.Module:
        d = int(tcfg.embed_dim)
        return predictor(d, max(1, d // self.hidden_ratio))

    def __call__(self, *, p, extra, **_):
        n_views = 3
        if p.shape[0] % n_views:
            raise ValueError(f"SimSiam expects 3 stacked views (3B rows), got {p.shape[0]} rows: "
                             "register it with phase_view=True")
        loss = simsiam_loss(p, extra(p), n_views)
        return loss, {"simsiam": loss}, {}
