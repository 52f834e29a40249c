"""The ``supervised`` reference row's loss and head (docs/design.md §9): an upper reference, never one of the
paper's methods.

``supervised`` is the same encoder with a linear classifier on the pre-normalisation projection ``p``,
trained with class-weighted cross-entropy on the physics labels (weights ``n / (C n_c)`` over the batch's
labelled windows, so the rare Head class counts as much as Supported): what the labels can teach this
encoder on this data, where PHARL uses the same labels only as geometric constraints. The embedding
evaluated is always the normalised ``z``; the classifier is discarded after training.

The other reference rows need no code of their own: ``random`` is the untrained encoder (its seeded
initial weights: what the architecture and the input give with no learning at all), and ``pharl-gt`` is
PHARL trained on SimFall's ground-truth labels (``gt_union``: the distance to ``pharl`` is what label
noise costs). All three are rows of :data:`.methods.METHODS`.
"""
from __future__ import annotations

import torch
from torch import nn
from torch.nn import functional as F

from ..outcomes import CLASSES


def class_weighted_ce(logits: torch.Tensor, label: torch.Tensor) -> torch.Tensor:
    """Cross-entropy over labelled rows (label >= 0), each class weighted ``n / (C_present n_c)``.

    ``logits`` (M, C), ``label`` (M,) long with -1 for unknown. Zero (with a graph) when no row is labelled.
    """
    keep = label >= 0
    if not bool(keep.any()):
        return logits.sum() * 0.0
    y = label[keep]
    counts = torch.bincount(y, minlength=logits.shape[1]).float()             # (C,)
    present = counts > 0
    w = torch.where(present, y.numel() / (present.sum() * counts.clamp_min(1)), torch.zeros_like(counts))
    return F.cross_entropy(logits[keep], y, weight=w, reduction="sum") / w[y].sum()


def build_classifier(tcfg, model) -> nn.Module:
    return nn.Linear(int(tcfg.embed_dim), len(CLASSES))          # Supported, Trunk, Head


def supervised_objective(*, p, label, extra, **_):
    ce = class_weighted_ce(extra(p), label)                                   # extra: (M, D) -> (M, C)
    return ce, {"ce": ce}, {}

