"""Where the encoder runs: device choice, bf16 autocast, channels-last and pinned host batches.

``--device cpu|cuda|cuda:N|auto`` (``cfg.train.device``; ``auto`` = the first CUDA GPU when torch sees
one, else the CPU). On CUDA, ``cfg.train.amp`` runs the encoder under bf16 autocast where the GPU
supports bf16 (Ampere and newer; otherwise float32), ``cfg.train.channels_last`` stores the
convolution inputs and weights NHWC (faster cuDNN kernels under autocast), and host batches are
pinned so their copy to the GPU overlaps compute. On the CPU none of these apply: the CPU path is the
float32 path of ``pharl_lib/learning/train.py``, bit-identical for one seed on one machine.

Determinism (what stays bit-identical):

- CPU: same seed, same machine, same thread count -> same weights, losses and embeddings
  (``seeding.seed_torch`` turns on ``torch.use_deterministic_algorithms``); a resumed run equals an
  uninterrupted one bit for bit.
- CUDA: sampling, augmentation and bank order are the same as on CPU (they are drawn on the CPU from
  ``(seed, epoch)`` generators), and :func:`configure_determinism` selects deterministic cuDNN
  algorithms and sets ``CUBLAS_WORKSPACE_CONFIG``, so one GPU model with one torch/CUDA version repeats
  its own numbers and a resume equals an uninterrupted run. Numbers differ from the CPU's and between
  GPU models (other kernels, bf16 rounding), at the level of float round-off growing over training,
  not in the method; multi-GPU runs add all-reduce summation order (``learning/distributed.py``).
- Checkpoints are plain tensors saved from the CPU copy of the state (:func:`cpu_state`) and are loaded
  with ``map_location`` and ``weights_only=True``, so a checkpoint written on a GPU loads on a CPU
  machine and back.
"""
from __future__ import annotations

import os
from contextlib import nullcontext

import torch

from ..errors import PharlError


class DeviceUnavailable(PharlError, RuntimeError):
    """``--device cuda`` was asked for but torch sees no usable GPU; the message names ``--device cpu``."""


def resolve_device(spec: str | None = "auto") -> torch.device:
    """``cpu`` | ``cuda`` | ``cuda:N`` | ``auto`` -> a ``torch.device`` (raises :class:`DeviceUnavailable`)."""
    spec = (spec or "auto").strip().lower()
    if spec == "auto":
        return torch.device("cuda", torch.cuda.current_device()) if torch.cuda.is_available() else torch.device("cpu")
    if spec == "cpu":
        return torch.device("cpu")
    if spec == "cuda" or spec.startswith("cuda:"):
        if not torch.cuda.is_available():
            raise DeviceUnavailable(
                f"--device {spec}: torch {torch.__version__} sees no CUDA GPU on this machine "
                f"(torch.cuda.is_available() is False; CUDA build: {torch.version.cuda or 'none'}). "
                f"Use --device cpu (or --device auto).")
        dev = torch.device(spec)
        index = 0 if dev.index is None else dev.index
        if index >= torch.cuda.device_count():
            raise DeviceUnavailable(f"--device {spec}: only {torch.cuda.device_count()} CUDA device(s) visible; "
                                    f"use cuda:0..cuda:{torch.cuda.device_count() - 1} or --device cpu.")
        return torch.device("cuda", index)
    raise ValueError(f"unknown device {spec!r}: expected cpu, cuda, cuda:N or auto")


def configure_determinism(device: torch.device) -> None:
    """Deterministic kernels on CUDA (cuDNN without benchmarking, cuBLAS fixed workspace); no-op on CPU."""
    if device.type != "cuda":
        return
    os.environ.setdefault("CUBLAS_WORKSPACE_CONFIG", ":4096:8")
    torch.backends.cudnn.benchmark = False
    torch.backends.cudnn.deterministic = True


def amp_dtype(device: torch.device, amp: bool = True) -> torch.dtype | None:
    """bf16 on a CUDA device that supports it when ``amp``; ``None`` (float32) otherwise."""
    if amp and device.type == "cuda" and torch.cuda.is_bf16_supported():
        return torch.bfloat16
    return None


def autocast(device: torch.device, dtype: torch.dtype | None):
    """``torch.autocast`` for the forward pass on ``device`` at ``dtype``; a null context when ``dtype`` is None."""
    if dtype is None:
        return nullcontext()
    return torch.autocast(device_type=device.type, dtype=dtype)


def use_channels_last(device: torch.device, enabled: bool = True) -> bool:
    """Channels-last helps cuDNN convolutions (tensor cores); on the CPU it only reorders memory."""
    return bool(enabled) and device.type == "cuda"


def prepare_model(model: torch.nn.Module, device: torch.device, channels_last: bool = False) -> torch.nn.Module:
    """Move ``model`` to ``device`` (NHWC weights when ``channels_last``)."""
    model = model.to(device)
    return model.to(memory_format=torch.channels_last) if channels_last else model


def to_device(x: torch.Tensor, device: torch.device, channels_last: bool = False) -> torch.Tensor:
    """Host batch -> ``device``: pinned and copied asynchronously on CUDA; unchanged on the CPU.

    ``x`` (B, F, 3, H, W) (views) or any shape; channels-last is applied by the encoder's per-frame
    reshape (``channels_last_frames``), not here, because a 5-d tensor has no NHWC layout.
    """
    if device.type != "cuda":
        return x
    if not x.is_pinned():
        x = x.pin_memory()
    return x.to(device, non_blocking=True)


def channels_last_frames(x: torch.Tensor) -> torch.Tensor:
    """(B, F, 3, H, W) clips -> the same values with every frame stored NHWC, so the per-frame view
    (B*F, 3, H, W) the encoder takes is channels-last: (B, F, 3, H, W) -> (B, F, 3, H, W)."""
    return x.permute(0, 1, 3, 4, 2).contiguous().permute(0, 1, 4, 2, 3)   # storage (B, F, H, W, 3)


def cpu_state(state):
    """A (nested) state dict with every tensor moved to the CPU (portable checkpoints)."""
    if isinstance(state, torch.Tensor):
        return state.detach().cpu()
    if isinstance(state, dict):
        return {k: cpu_state(v) for k, v in state.items()}
    if isinstance(state, (list, tuple)):
        return type(state)(cpu_state(v) for v in state)
    return state


def describe(device: torch.device, dtype: torch.dtype | None, channels_last: bool) -> dict:
    """What the log records about where a run ran."""
    out = {"device": str(device), "precision": "bf16-autocast" if dtype is not None else "float32",
           "channels_last": bool(channels_last), "torch": torch.__version__}
    if device.type == "cuda":
        out["gpu"] = torch.cuda.get_device_name(device)
    return out
