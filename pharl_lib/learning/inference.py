"""Inference with a trained encoder: rebuild it from a checkpoint, embed clips (paper §4.2's ``z``).

``load_encoder(path)`` reads ``best.pt`` / ``final.pt`` (plain data, ``weights_only=True``);
``embed_clips(model, clips)`` maps uint8 clips (N, F, H, W, 3) to L2-normalised embeddings (N, D), in eval
mode and without augmentation, batch by batch (on CUDA: pinned copies, channels-last, bf16 autocast).
``features="h"`` returns the backbone's pooled features before the projection head instead (N, C4), also
L2-normalised: where self-supervised methods are usually read out.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from ..config import EMBED_FEATURES
from .device import amp_dtype, autocast, resolve_device, to_device
from .baselines.heads import set_head
from .model import PHARLEncoder
from .views import to_model_input


def load_encoder(path: Path | str, device: str = "cpu") -> PHARLEncoder:
    """Rebuild the encoder stored in ``best.pt`` / ``final.pt`` (``weights_only=True``) on ``device``
    (a checkpoint written on a GPU loads on a CPU machine: tensors are mapped to ``device``)."""
    dev = resolve_device(device)
    ck = torch.load(path, map_location=dev, weights_only=True)
    model = set_head(PHARLEncoder(ck["width_mult"], ck["embed_dim"]), ck.get("head")).to(dev)   # a method's own head
    model.load_state_dict(ck["model"])
    return model.eval()


@torch.no_grad()
def embed_clips(model: PHARLEncoder, clips, batch_size: int = 64, device: str | None = None, amp: bool = True,
                features: str = "z") -> np.ndarray:
    """Embeddings (N, D) float32 of uint8 clips (N, F, H, W, 3): eval mode, no augmentation.

    ``features``: ``"z"`` the projection head's unit-norm output (N, D), or ``"h"`` the temporally pooled
    backbone features before the head (N, C4), scaled to unit norm. ``device`` (default: where ``model``
    is): on CUDA the uint8 batch is pinned, copied and normalised on the GPU, channels-last, under bf16
    autocast when ``amp``; the unit norm is taken in float32."""
    if features not in EMBED_FEATURES:
        raise ValueError(f"features must be one of {EMBED_FEATURES}, got {features!r}")
    dev = next(model.parameters()).device if device is None else resolve_device(device)
    was_training = model.training
    model.eval()
    out = []
    if dev.type == "cpu":
        for i in range(0, len(clips), batch_size):
            x = to_model_input(np.asarray(clips[i:i + batch_size]))        # (b, F, 3, H, W)
            h, _, z = model.project(x)                                     # (b, C4), (b, D) unit norm
            out.append((z if features == "z" else torch.nn.functional.normalize(h, dim=1)).numpy())
    else:
        model.to(dev)
        dtype = amp_dtype(dev, amp)
        for i in range(0, len(clips), batch_size):
            x = to_device(torch.from_numpy(np.ascontiguousarray(clips[i:i + batch_size])), dev)  # (b, F, H, W, 3)
            with autocast(dev, dtype):
                h, p, _ = model.project(x.permute(0, 1, 4, 2, 3))          # (b, C4), (b, D): NHWC frames, uint8 in
            v = p if features == "z" else h
            out.append(torch.nn.functional.normalize(v.float(), dim=1).cpu().numpy())
    model.train(was_training)
    if not out:
        width = model.embed_dim if features == "z" else model.head[0].in_features
        return np.zeros((0, width), np.float32)
    return np.concatenate(out).astype(np.float32, copy=False)
