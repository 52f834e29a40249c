"""Augmented views of window clips (paper §3.3: "other views/windows from the same trajectory").

Batched torch code on uint8 clip batches (B, F, H, W, 3), the layout of ``clips.npy``. One random draw
per clip (the same crop, flip, colour change and temporal shift for every frame of a clip, different
across clips), all from a ``torch.Generator``. Output: float (B, F, 3, H, W), ImageNet-normalised,
ready for :class:`~pharl_lib.learning.model.PHARLEncoder`.

Order of operations: temporal jitter (shift by up to ``temporal_jitter`` frames, edges clamped) ->
random resized crop + horizontal flip (one ``affine_grid``/``grid_sample`` per clip, frames stacked as
channels) -> colour jitter (brightness, contrast, saturation; with probability ``p_jitter``) and random
grayscale, fused into one per-clip 3x3 colour map (no clamping between the jitter steps, unlike
torchvision; one clamp to [0, 1] at the end) -> normalisation. The fused form keeps augmentation a
few passes over the batch, so it is not the training bottleneck (benchmarks/bench_train.py).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import torch
from torch.nn import functional as F

from .model import IMAGENET_MEAN, IMAGENET_STD

_LUMA = (0.299, 0.587, 0.114)


@dataclass(frozen=True)
class ViewConfig:
    crop_scale: tuple = (0.4, 1.0)       # area fraction of the random resized crop
    crop_ratio: tuple = (3 / 4, 4 / 3)   # aspect-ratio range (relative to the clip's own aspect)
    p_flip: float = 0.5
    brightness: float = 0.4
    contrast: float = 0.4
    saturation: float = 0.4
    p_jitter: float = 0.8
    p_gray: float = 0.2
    temporal_jitter: int = 1             # max frame shift (each way), edges clamped
    hue: float = 0.0                     # max hue rotation, as a fraction of a turn (each way)
    p_blur: float = 0.0                  # probability of a Gaussian blur of the clip
    blur_sigma: tuple = (0.1, 1.5)       # its standard deviation range, in clip pixels


def n_params(cfg: ViewConfig) -> int:
    """How many random numbers one clip's view draws (11; 14 with hue rotation or blur)."""
    return 14 if (cfg.hue > 0 or cfg.p_blur > 0) else 11


# ``train.augment`` presets. "strong" widens colour and crop variety, so that two views of a window
# share less of the trajectory's appearance (room colours, lighting) and more of the body's motion.
# "posture" keeps the person crop's geometry: no aspect-ratio change and at most a 15 % smaller crop, so
# the views cannot teach invariance to how wide or tall the body is in the frame (lying vs upright).
VIEW_PRESETS = {
    "default": ViewConfig(),
    "strong": ViewConfig(crop_scale=(0.25, 1.0), brightness=0.8, contrast=0.8, saturation=0.8, p_gray=0.5),
    "posture": ViewConfig(crop_scale=(0.85, 1.0), crop_ratio=(1.0, 1.0)),
    # "posture-colour": posture's geometry, and the colour, hue and focus variety that separates SimFall's
    # renders from real video (the transfer study), so two views of a window agree on the body, not its look
    "posture-colour": ViewConfig(crop_scale=(0.85, 1.0), crop_ratio=(1.0, 1.0), brightness=0.6, contrast=0.6,
                                 saturation=0.7, p_gray=0.3, hue=0.15, p_blur=0.5),
}


def _as_tensor(clips) -> torch.Tensor:
    if isinstance(clips, np.ndarray):
        arr = np.ascontiguousarray(clips)
        clips = torch.from_numpy(arr if arr.flags.writeable else arr.copy())
    if clips.dtype != torch.uint8 or clips.dim() != 5 or clips.shape[-1] != 3:
        raise ValueError(f"expected uint8 clips (B, F, H, W, 3), got {clips.dtype} {tuple(clips.shape)}")
    return clips


def _normalise(x: torch.Tensor) -> torch.Tensor:   # (B, F, 3, H, W) in [0, 1] -> normalised
    mean = torch.tensor(IMAGENET_MEAN, dtype=x.dtype).view(1, 1, 3, 1, 1)
    std = torch.tensor(IMAGENET_STD, dtype=x.dtype).view(1, 1, 3, 1, 1)
    return (x - mean) / std


def to_model_input(clips) -> torch.Tensor:
    """No augmentation: uint8 (B, F, H, W, 3) -> float normalised (B, F, 3, H, W)."""
    x = _as_tensor(clips).permute(0, 1, 4, 2, 3).float().div_(255.0)   # (B, F, 3, H, W)
    return _normalise(x)


def augment(clips, g: torch.Generator, cfg: ViewConfig = ViewConfig(), params: torch.Tensor | None = None) -> torch.Tensor:
    """One augmented view per clip: uint8 (B, F, H, W, 3) -> float normalised (B, F, 3, H, W).

    ``params`` (B, 11): the random numbers to use instead of drawing them from ``g`` (a rank of a
    distributed run applies its rows of the whole batch's draw; ``learning/distributed.py``)."""
    x = _as_tensor(clips)
    b, f, h, w, _ = x.shape
    # every random number in one draw (deterministic per generator): column j of r is one parameter
    r = torch.rand(b, n_params(cfg), generator=g) if params is None else params              # (B, 11 | 14)
    k = cfg.temporal_jitter
    shift = (r[:, 0] * (2 * k + 1)).floor().long().clamp_(max=2 * k) - k                      # (B,) in [-k, k]
    area = cfg.crop_scale[0] + (cfg.crop_scale[1] - cfg.crop_scale[0]) * r[:, 1]              # (B,)
    lr0, lr1 = math.log(cfg.crop_ratio[0]), math.log(cfg.crop_ratio[1])
    log_r = lr0 + (lr1 - lr0) * r[:, 2]                                                       # (B,)
    cx_u, cy_u = r[:, 3], r[:, 4]                                                             # (B,)
    flip = r[:, 5] < cfg.p_flip                                                               # (B,)
    do_jit = (r[:, 6] < cfg.p_jitter).float()                                                 # (B,)
    bri = 1 + do_jit * cfg.brightness * (2 * r[:, 7] - 1)                                     # (B,) 1 if no jitter
    con = 1 + do_jit * cfg.contrast * (2 * r[:, 8] - 1)                                       # (B,)
    sat = 1 + do_jit * cfg.saturation * (2 * r[:, 9] - 1)                                     # (B,)
    gray = r[:, 10] < cfg.p_gray                                                              # (B,)
    if r.shape[1] > 11:
        hue = cfg.hue * (2 * r[:, 11] - 1) * 2 * math.pi                                      # (B,) radians
        blur = r[:, 12] < cfg.p_blur                                                          # (B,)
        sigma = cfg.blur_sigma[0] + (cfg.blur_sigma[1] - cfg.blur_sigma[0]) * r[:, 13]        # (B,)
    else:
        hue = blur = sigma = None

    # temporal jitter: frame index t -> clamp(t + shift)
    if cfg.temporal_jitter > 0 and f > 1:
        t_idx = (torch.arange(f).view(1, f) + shift.view(b, 1)).clamp_(0, f - 1)              # (B, F)
        flat = (torch.arange(b).view(b, 1) * f + t_idx).view(-1)                              # (B*F,)
        x = x.reshape(b * f, h, w, 3).index_select(0, flat).view(b, f, h, w, 3)               # (B, F, H, W, 3)

    # uint8 channels-last -> float channels-first in one pass
    x = torch.empty(b, f, 3, h, w).copy_(x.permute(0, 1, 4, 2, 3))                            # (B, F, 3, H, W) 0..255

    # random resized crop + flip as one affine warp per clip (normalised coordinates in [-1, 1])
    ratio = torch.exp(log_r)
    sw = torch.sqrt(area * ratio).clamp(max=1.0)                                              # (B,) width fraction
    sh = torch.sqrt(area / ratio).clamp(max=1.0)                                              # (B,) height fraction
    cx = (2 * cx_u - 1) * (1 - sw)                                                            # (B,) centre x
    cy = (2 * cy_u - 1) * (1 - sh)                                                            # (B,) centre y
    sx = torch.where(flip, -sw, sw)
    theta = torch.zeros(b, 2, 3)
    theta[:, 0, 0], theta[:, 0, 2], theta[:, 1, 1], theta[:, 1, 2] = sx, cx, sh, cy          # (B, 2, 3)
    grid = F.affine_grid(theta, [b, f * 3, h, w], align_corners=False)                        # (B, H, W, 2)
    x = F.grid_sample(x.reshape(b, f * 3, h, w), grid, mode="bilinear", padding_mode="border",
                      align_corners=False)                                                    # (B, F*3, H, W)
    if blur is not None and bool(blur.any()):
        x = _blur(x, sigma, blur)
    x = x.view(b, f, 3, h * w)                                                                # (B, F, 3, HW)

    # colour jitter + grayscale as one affine colour map per clip (brightness b, contrast c, saturation
    # s; no clamping between the three): x -> c*b*S x + (1-c)*b*m0, with S = s*I + (1-s)*1 luma^T
    # (grayscale: S = 1 luma^T) and m0 the clip's mean gray level; then clamp to [0, 1].
    luma = torch.tensor(_LUMA)                                                                # (3,)
    gray_mat = torch.ones(3, 1) * luma.view(1, 3)                                             # (3, 3) rows = luma
    sat_mat = sat.view(b, 1, 1) * torch.eye(3) + (1 - sat).view(b, 1, 1) * gray_mat           # (B, 3, 3)
    if hue is not None:          # rotation about the gray axis, before saturation (a hue shift)
        sat_mat = sat_mat @ _hue_matrix(hue)                                                  # (B, 3, 3)
    sat_mat = torch.where(gray.view(b, 1, 1), gray_mat.expand(b, 3, 3), sat_mat)
    m0 = (x.mean(dim=(1, 3)) @ luma) / 255.0                                                  # (B,) mean gray in [0, 1]
    # fold the ImageNet normalisation in: rows of the map scaled by 1/std, bias shifted by -mean/std,
    # and the [0, 1] clamp becomes a per-channel clamp in normalised units (one baddbmm + one clamp)
    mean, std = torch.tensor(IMAGENET_MEAN), torch.tensor(IMAGENET_STD)                       # (3,)
    a = (con * bri / 255.0).view(b, 1, 1) * sat_mat / std.view(1, 3, 1)                       # (B, 3, 3) for 0..255
    bias = (((1 - con) * bri * m0).view(b, 1) - mean.view(1, 3)) / std.view(1, 3)             # (B, 3)
    a_f = a.view(b, 1, 3, 3).expand(b, f, 3, 3).reshape(b * f, 3, 3)                          # (B*F, 3, 3)
    bias_f = bias.view(b, 1, 3, 1).expand(b, f, 3, 1).reshape(b * f, 3, 1)                    # (B*F, 3, 1)
    x = torch.baddbmm(bias_f, a_f, x.reshape(b * f, 3, h * w))                                # (B*F, 3, HW)
    lo, hi = (-mean / std).tolist(), ((1 - mean) / std).tolist()
    for c in range(3):   # per-channel scalar clamps (a broadcast tensor clamp is ~2x slower on CPU)
        x[:, c].clamp_(lo[c], hi[c])
    return x.view(b, f, 3, h, w)                                                              # (B, F, 3, H, W)


def _hue_matrix(theta: torch.Tensor) -> torch.Tensor:
    """(B, 3, 3) rotations of RGB about the gray axis (1, 1, 1) by ``theta`` (B,) radians (Rodrigues)."""
    k = torch.full((3,), 1 / math.sqrt(3.0))
    K = torch.tensor([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])             # (3, 3)
    c, s = torch.cos(theta).view(-1, 1, 1), torch.sin(theta).view(-1, 1, 1)
    return torch.eye(3) + s * K + (1 - c) * (K @ K)                                           # (B, 3, 3)


def _blur(x: torch.Tensor, sigma: torch.Tensor, on: torch.Tensor) -> torch.Tensor:
    """Separable Gaussian blur of the clips ``x`` (B, C, H, W) where ``on`` (B,), each with its ``sigma``
    (B,) in pixels (a 7-tap kernel, edges replicated)."""
    b, c, h, w = x.shape
    t = torch.arange(-3, 4, dtype=x.dtype)                                                    # (7,)
    k = torch.exp(-0.5 * (t.view(1, 7) / sigma.clamp(min=1e-3).view(b, 1)) ** 2)            # (B, 7)
    k = torch.where(on.view(b, 1), k / k.sum(1, keepdim=True), (t == 0).to(x.dtype).expand(b, 7))
    y = F.pad(x.reshape(1, b * c, h, w), (3, 3, 3, 3), mode="replicate")                     # (1, BC, H+6, W+6)
    kk = k.repeat_interleave(c, 0)                                                            # (BC, 7)
    y = F.conv2d(y, kk.view(b * c, 1, 1, 7), groups=b * c)                                    # along W
    y = F.conv2d(y, kk.view(b * c, 1, 7, 1), groups=b * c)                                    # along H
    return y.view(b, c, h, w)


def two_views(clips, g: torch.Generator, cfg: ViewConfig = ViewConfig()) -> tuple[torch.Tensor, torch.Tensor]:
    """Two independently augmented views of each clip, each float (B, F, 3, H, W)."""
    x = _as_tensor(clips)
    v = augment(torch.cat([x, x]), g, cfg)                                                    # (2B, F, 3, H, W)
    return v[: x.shape[0]], v[x.shape[0]:]
