"""The baselines' own projection heads: the batch-norm projectors of SimSiam and Barlow Twins.

A method whose spec names a head here (``MethodSpec.head``) trains the encoder with that module as
``PHARLEncoder.head`` instead of the shared two-layer MLP (Linear - ReLU - Linear): ``p = head(h)`` is
the projection its loss reads and ``z = normalise(p)`` the embedding every table scores, as for every
method (``evaluation.features = "h"`` scores the backbone's features before any head). The checkpoint
records the head's name (``head`` in ``best.pt`` / ``final.pt``), so ``inference.load_encoder`` rebuilds it.

- ``simsiam``: Chen & He 2021 (their released builder): three Linear layers without bias, each followed
  by BatchNorm, the first two by ReLU, the output BatchNorm without affine parameters; widths
  C -> C -> C -> D (C the backbone width, as the original keeps its 2048, D = ``train.embed_dim``).
- ``barlow-twins``: Zbontar et al. 2021: Linear (no bias) - BN - ReLU twice, then a plain Linear (no
  bias); widths C -> D -> D -> D (the original's 8192-8192-8192), D = the run's ``train.embed_dim``
  (``train.bt_dim`` when set; ``learning/baselines/bt.py``).

BatchNorm's statistics are those of the whole stacked batch (every view in one forward pass, as the
backbone's are for every method), not of each view apart as in the originals; under ``torchrun`` they
are each rank's own (the projectors' BatchNorm1d is not synchronised).
"""
from __future__ import annotations

from typing import Callable

from torch import nn


def simsiam_projector(in_dim: int, out_dim: int) -> nn.Sequential:
    """(n, in_dim) -> (n, out_dim): SimSiam's 3-layer BN projector, output BN without affine."""
    c = int(in_dim)
    return nn.Sequential(nn.Linear(c, c, bias=False), nn.BatchNorm1d(c), nn.ReLU(inplace=True),
                         nn.Linear(c, c, bias=False), nn.BatchNorm1d(c), nn.ReLU(inplace=True),
                         nn.Linear(c, int(out_dim), bias=False), nn.BatchNorm1d(int(out_dim), affine=False))


def barlow_twins_projector(in_dim: int, out_dim: int) -> nn.Sequential:
    """(n, in_dim) -> (n, out_dim): Barlow Twins' projector, (Linear - BN - ReLU) x 2 then Linear."""
    d = int(out_dim)
    return nn.Sequential(nn.Linear(int(in_dim), d, bias=False), nn.BatchNorm1d(d), nn.ReLU(inplace=True),
                         nn.Linear(d, d, bias=False), nn.BatchNorm1d(d), nn.ReLU(inplace=True),
                         nn.Linear(d, d, bias=False))


HEADS: dict[str, Callable[[int, int], nn.Module]] = {"simsiam": simsiam_projector,
                                                      "barlow-twins": barlow_twins_projector}


def set_head(model: nn.Module, name: str | None) -> nn.Module:
    """``model`` (a ``PHARLEncoder``) with its projection head replaced by the head ``name`` of :data:`HEADS`
    (from the backbone's width to ``model.embed_dim``); ``None`` leaves the shared head. An unknown name
    raises ``ValueError`` listing the heads."""
    if name is None:
        return model
    if name not in HEADS:
        raise ValueError(f"unknown projection head {name!r}; heads: {sorted(HEADS)}")
    model.head = HEADS[name](model.backbone.out_dim, model.embed_dim)
    return model
