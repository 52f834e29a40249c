"""Where the encoder runs: device choice, bf16 autocast, channels-last, pinned host batches, host settings.

``--device cpu|cuda|cuda:N|auto`` (``cfg.train.device``; ``auto`` = the first CUDA GPU when torch sees
one, else the CPU). ``cfg.train.channels_last`` stores the convolution inputs and weights NHWC: faster
cuDNN kernels under autocast on CUDA, and oneDNN's NHWC kernels on the CPU (with them BatchNorm and
max-pooling vectorise over channels; benchmarks/README.md). On CUDA, ``cfg.train.amp`` runs the encoder
under bf16 autocast where the GPU supports bf16 (Ampere and newer; otherwise float32), and host batches
are pinned so their copy to the GPU overlaps compute. The CPU path stays float32 (``amp`` never applies
there: bf16 would change the numbers beyond round-off).

:func:`configure_host` applies two process-wide CPU settings that change speed and never a number
(``cfg.train.fill_uninitialized``, ``cfg.train.malloc_keep_mib``); like the thread count and the layout
they key no run (``config.NOT_HASHED``).

Determinism (what stays bit-identical):

- CPU: same seed, same machine, same thread count and layout -> same weights, losses and embeddings
  (``seeding.seed_torch`` turns on ``torch.use_deterministic_algorithms``); a resumed run equals an
  uninterrupted one bit for bit. NCHW and channels-last sum convolutions and batch-norm statistics in
  another order (and precision): the two layouts agree to float32 round-off (tests/test_fast_path.py),
  not bit for bit.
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
    """Whether the run's convolutions are channels-last: ``enabled`` on CUDA (cuDNN tensor cores) and on
    the CPU (oneDNN's NHWC kernels, batch norm and max-pooling vectorised over channels)."""
    return bool(enabled) and device.type in ("cuda", "cpu")


def prepare_model(model: torch.nn.Module, device: torch.device, channels_last: bool = False) -> torch.nn.Module:
    """Move ``model`` to ``device``; with ``channels_last`` every ``Conv2d`` weight is stored NHWC (only
    those: the encoder's 5-d normalisation buffers have no NHWC layout)."""
    model = model.to(device)
    if channels_last:
        for m in model.modules():
            if isinstance(m, torch.nn.Conv2d):
                m.to(memory_format=torch.channels_last)
    return model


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


# glibc mallopt parameters (malloc.h)
_M_TRIM_THRESHOLD, _M_MMAP_THRESHOLD = -1, -3
MALLOC_KEEP_MAX_MIB = 32   # glibc caps M_MMAP_THRESHOLD at 32 MiB on 64-bit systems


def malloc_keep(mib: int) -> bool:
    """Let glibc's malloc serve blocks up to ``mib`` MiB from its heap and never trim freed memory back to
    the OS, so the tensors of one step reuse the pages of the previous one. With glibc's defaults each
    step maps fresh pages for its large activations and gradients and takes a page fault per 4 KiB
    (3,000-12,000 per `cpu` training step, 5-8 % of its time). ``0`` leaves glibc's defaults. Process-wide
    and not undone (a training process keeps its peak heap). Returns whether the setting took effect
    (False without glibc, e.g. on macOS)."""
    if mib <= 0:
        return False
    import ctypes

    try:
        libc = ctypes.CDLL("libc.so.6")
    except OSError:
        return False
    ok = libc.mallopt(_M_MMAP_THRESHOLD, int(mib) << 20) == 1
    return bool(ok and libc.mallopt(_M_TRIM_THRESHOLD, 1 << 30) == 1)


def configure_host(tcfg) -> dict:
    """Process-wide CPU settings of a run, none of which changes a number (returns what the log records):

    - ``tcfg.fill_uninitialized``: under ``torch.use_deterministic_algorithms`` (``seeding.seed_torch``)
      torch fills every new tensor with NaN, a guard against kernels that read memory they never wrote;
      off (the default) no tensor is filled. The encoder's kernels write every element they return,
      so the numbers are bit-identical either way (tests/test_fast_path.py); the fill is 5-8 % of the
      `cpu` step's forward + backward (benchmarks/README.md).
    - ``tcfg.malloc_keep_mib``: :func:`malloc_keep`.
    """
    torch.utils.deterministic.fill_uninitialized_memory = bool(tcfg.fill_uninitialized)
    keep = malloc_keep(int(tcfg.malloc_keep_mib))
    return {"fill_uninitialized": bool(tcfg.fill_uninitialized),
            "malloc_keep_mib": int(tcfg.malloc_keep_mib) if keep else 0}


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
