"""Paper §4.4 encoder: ResNet-18 per frame, temporal average pooling, projection head, L2-normalised z.

The backbone's parameter and buffer names are exactly torchvision's ``resnet18`` names without ``fc``
(``conv1``, ``bn1``, ``layer1.0.conv1`` ... ``layer4.1.downsample.1``), so ImageNet weights saved with
``torch.save(torchvision.models.resnet18(weights=...).state_dict(), path)`` load through
:func:`load_backbone_weights` (standard width only). torchvision itself is not a dependency.

Shapes: B clips, F frames, C channels, D embedding size.
"""
from __future__ import annotations

from pathlib import Path

import torch
from torch import nn
from torch.nn import functional as F

IMAGENET_MEAN = (0.485, 0.456, 0.406)
IMAGENET_STD = (0.229, 0.224, 0.225)
BASE_WIDTHS = (64, 128, 256, 512)   # ResNet-18 stage widths at width_mult = 1.0


def stage_widths(width_mult: float) -> tuple[int, int, int, int]:
    """Channel count of each stage for a width multiplier (at least 1 channel each)."""
    return tuple(max(1, int(round(w * width_mult))) for w in BASE_WIDTHS)


class BasicBlock(nn.Module):
    """torchvision's ResNet BasicBlock (two 3x3 convs, identity or 1x1-conv shortcut)."""

    def __init__(self, c_in: int, c_out: int, stride: int = 1):
        super().__init__()
        self.conv1 = nn.Conv2d(c_in, c_out, 3, stride, 1, bias=False)
        self.bn1 = nn.BatchNorm2d(c_out)
        self.conv2 = nn.Conv2d(c_out, c_out, 3, 1, 1, bias=False)
        self.bn2 = nn.BatchNorm2d(c_out)
        self.downsample = None
        if stride != 1 or c_in != c_out:
            self.downsample = nn.Sequential(nn.Conv2d(c_in, c_out, 1, stride, bias=False), nn.BatchNorm2d(c_out))

    def forward(self, x: torch.Tensor) -> torch.Tensor:   # (N, C_in, H, W) -> (N, C_out, H/s, W/s)
        # in place: BatchNorm's backward reads its input, never its output, and ReLU's reads its result,
        # so the values and gradients are those of torchvision's out-of-place block
        out = F.relu(self.bn1(self.conv1(x)), inplace=True)
        out = self.bn2(self.conv2(out))
        identity = x if self.downsample is None else self.downsample(x)
        return F.relu(out + identity, inplace=True)


class ResNet18(nn.Module):
    """ResNet-18 trunk without ``fc``; ``forward`` returns globally pooled features (N, C4)."""

    def __init__(self, width_mult: float = 1.0):
        super().__init__()
        w1, w2, w3, w4 = stage_widths(width_mult)
        self.out_dim = w4
        self.conv1 = nn.Conv2d(3, w1, 7, 2, 3, bias=False)
        self.bn1 = nn.BatchNorm2d(w1)
        self.maxpool = nn.MaxPool2d(3, 2, 1)
        self.layer1 = nn.Sequential(BasicBlock(w1, w1), BasicBlock(w1, w1))
        self.layer2 = nn.Sequential(BasicBlock(w1, w2, 2), BasicBlock(w2, w2))
        self.layer3 = nn.Sequential(BasicBlock(w2, w3, 2), BasicBlock(w3, w3))
        self.layer4 = nn.Sequential(BasicBlock(w3, w4, 2), BasicBlock(w4, w4))
        # torchvision's initialisation: kaiming-normal convs (fan_out), BN weight 1 / bias 0
        for m in self.modules():
            if isinstance(m, nn.Conv2d):
                nn.init.kaiming_normal_(m.weight, mode="fan_out", nonlinearity="relu")
            elif isinstance(m, nn.BatchNorm2d):
                nn.init.ones_(m.weight)
                nn.init.zeros_(m.bias)

    def forward(self, x: torch.Tensor) -> torch.Tensor:   # (N, 3, H, W) -> (N, C4)
        # relu(maxpool(.)) == maxpool(relu(.)) exactly, gradients included (ReLU is monotone and both pick
        # the same element), on a 4x smaller tensor than torchvision's order
        x = F.relu(self.maxpool(self.bn1(self.conv1(x))), inplace=True)     # (N, C1, H/4, W/4)
        x = self.layer4(self.layer3(self.layer2(self.layer1(x))))
        return x.mean(dim=(2, 3))


class PHARLEncoder(nn.Module):
    """Per-frame ResNet-18, temporal average pooling, MLP projection head, L2-normalised embedding.

    ``forward(x) -> z`` (B, D); ``features(x) -> h`` (B, C4) before the head; ``project(x)`` returns
    ``(h, p, z)`` with ``p`` the head output before L2 normalisation (where the variance regulariser is
    applied, see ``objectives.variance_loss``).

    ``x``: (B, F, 3, H, W), either uint8 RGB (normalised here with the ImageNet statistics) or float
    already normalised (what ``views.augment`` / ``views.to_model_input`` produce).
    """

    def __init__(self, width_mult: float = 1.0, embed_dim: int = 128, hidden_dim: int | None = None):
        super().__init__()
        self.backbone = ResNet18(width_mult)
        c = self.backbone.out_dim
        hidden = hidden_dim or c
        self.head = nn.Sequential(nn.Linear(c, hidden), nn.ReLU(inplace=True), nn.Linear(hidden, embed_dim))
        self.embed_dim = embed_dim
        self.width_mult = float(width_mult)
        self.register_buffer("mean", torch.tensor(IMAGENET_MEAN).view(1, 1, 3, 1, 1), persistent=False)
        self.register_buffer("std", torch.tensor(IMAGENET_STD).view(1, 1, 3, 1, 1), persistent=False)

    def _prepare(self, x: torch.Tensor) -> torch.Tensor:
        if x.dim() != 5 or x.shape[2] != 3:
            raise ValueError(f"expected clips (B, F, 3, H, W), got shape {tuple(x.shape)}")
        if x.dtype == torch.uint8:
            x = (x.float() / 255.0 - self.mean) / self.std         # (B, F, 3, H, W)
        return x

    def features(self, x: torch.Tensor) -> torch.Tensor:
        x = self._prepare(x)
        b, f = x.shape[:2]
        h = self.backbone(x.reshape(b * f, *x.shape[2:]))           # (B*F, C4)
        return h.view(b, f, -1).mean(dim=1)                          # temporal average pooling (B, C4)

    def project(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        h = self.features(x)                                         # (B, C4)
        p = self.head(h)                                             # (B, D) pre-normalisation
        z = F.normalize(p, dim=1)                                    # (B, D) unit norm
        return h, p, z

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.project(x)[2]


def load_backbone_weights(model: PHARLEncoder, path_or_state) -> PHARLEncoder:
    """Load a torchvision ``resnet18`` state dict (a file path or a dict) into ``model.backbone``.

    ``fc.*`` entries are ignored; every other key must match in name and shape (so only
    ``width_mult = 1.0`` accepts ImageNet weights). Raises ``ValueError`` naming what does not match.
    """
    if isinstance(path_or_state, (str, Path)):
        state = torch.load(path_or_state, map_location="cpu", weights_only=True)
        where = str(path_or_state)
    else:
        state, where = path_or_state, "state dict"
    if isinstance(state, dict) and "state_dict" in state and isinstance(state["state_dict"], dict):
        state = state["state_dict"]
    state = {k.removeprefix("module."): v for k, v in state.items() if not k.removeprefix("module.").startswith("fc.")}
    own = model.backbone.state_dict()
    missing = sorted(set(own) - set(state))
    unexpected = sorted(set(state) - set(own))
    bad_shape = [k for k in own if k in state and tuple(state[k].shape) != tuple(own[k].shape)]
    if missing or unexpected or bad_shape:
        raise ValueError(
            f"{where}: not a ResNet-18 state dict for this width (width_mult gives stage widths "
            f"{stage_widths_of(model)}): missing {missing[:5]}, unexpected {unexpected[:5]}, "
            f"shape mismatch {bad_shape[:5]}")
    model.backbone.load_state_dict(state, strict=True)
    return model


def stage_widths_of(model: PHARLEncoder) -> tuple[int, ...]:
    return tuple(getattr(model.backbone, f"layer{i}")[0].conv1.out_channels for i in range(1, 5))


def backbone_param_count(model: PHARLEncoder) -> int:
    return sum(p.numel() for p in model.backbone.parameters())
