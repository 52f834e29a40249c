"""Collapse monitor: the per-dimension standard deviation of the L2-normalised embedding z.

An embedding spread evenly over the unit sphere in R^D has a per-dimension std of about 1/sqrt(D); a
collapsed one (every window mapped to nearly the same point) has a std near 0. Non-contrastive
objectives (SimSiam, Barlow Twins) can reach a low loss while collapsing, and checkpoint selection by
minimum validation loss would not notice (docs/objectives.md §4 pitfall), so the trainer logs, for
every method and epoch, ``z_std`` (training views) and ``val_z_std`` (validation views, eval mode) in
``log.jsonl``, and :func:`collapse_report` states them for the selected (``best``) and ``final``
checkpoints in ``result.json``.

The statistic is the mean over dimensions of the pooled std over all embeddings of the epoch (not the
mean of per-batch stds), so it does not depend on the batch size.
"""
from __future__ import annotations

import math

import torch


class DimStd:
    """Running mean over dimensions of the per-dimension std of row vectors (float64 sums)."""

    def __init__(self):
        self.n = 0
        self.s1: torch.Tensor | None = None   # (D,) sum of z
        self.s2: torch.Tensor | None = None   # (D,) sum of z^2

    @torch.no_grad()
    def update(self, z: torch.Tensor) -> None:
        z = z.detach().double()                                            # (M, D)
        if self.s1 is None:
            self.s1 = torch.zeros(z.shape[1], dtype=torch.float64, device=z.device)
            self.s2 = torch.zeros_like(self.s1)
        self.s1 += z.sum(0)
        self.s2 += (z * z).sum(0)
        self.n += z.shape[0]

    def value(self) -> float | None:
        """Mean over dimensions of the (unbiased) std; None before two rows were seen."""
        if self.s1 is None or self.n < 2:
            return None
        mean = self.s1 / self.n
        var = (self.s2 - self.n * mean * mean).clamp(min=0.0) / (self.n - 1)  # (D,)
        return float(var.sqrt().mean())


def collapse_report(history: list[dict], best_epoch: int, embed_dim: int) -> dict:
    """``z_std`` / ``val_z_std`` of the best and final epochs beside the healthy scale 1/sqrt(D).

    ``ratio`` = val_z_std * sqrt(D): about 1 for an isotropic embedding, near 0 under collapse.
    """
    healthy = 1.0 / math.sqrt(embed_dim)
    out: dict = {"healthy_std": healthy}
    for name, rec in (("best", history[best_epoch] if 0 <= best_epoch < len(history) else None),
                      ("final", history[-1] if history else None)):
        if rec is None:
            out[name] = None
            continue
        v = rec.get("val_z_std")
        out[name] = {"epoch": rec.get("epoch"), "z_std": rec.get("z_std"), "val_z_std": v,
                     "ratio": None if v is None else v / healthy}
    return out
