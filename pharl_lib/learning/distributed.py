"""Data-parallel training with ``torch.distributed`` (DDP), launched by ``torchrun``.

    torchrun --nproc-per-node N -m pharl_lib train --profile paper --device cuda

One *global* batch of ``cfg.train.batch_size`` windows is drawn per step, exactly as on one process
(the physics-stratified :class:`~pharl_lib.learning.sampler.TrajectoryBatchSampler` is a pure function
of ``(seed, epoch)``, so every rank computes the same batches); rank r encodes the contiguous slice
:func:`shard_bounds` of it. The step then equals the one-process step on the whole batch (checked by
``tests/test_distributed.py`` on CPU with gloo):

- augmentation: the random parameters of the whole batch are drawn from the epoch generator as on
  one process, and each rank applies its slice of them (``views.augment(..., params=)``);
- BatchNorm statistics are reduced over all ranks (:class:`SyncBatchNorm2d`), as over one batch;
- the contrastive objective needs every candidate of the batch: :func:`gather_batch` all-gathers the
  embeddings *with gradients* (:func:`all_gather`, whose backward sums the gradients of all ranks) and restores the one-process order (view 1 of every window, then view 2),
  so every rank evaluates the same full-batch loss L;
- gradients: the gather's backward gives rank r the gradient of ``n_ranks * L`` through its own samples,
  and DDP averages over ranks, so each rank holds dL/dtheta, the one-process gradient;
- the memory bank is filled with the gathered embeddings, so every rank holds the same bank and sees
  the same candidates.

Rank 0 writes the log, checkpoints and results and evaluates; every rank resumes from the same
``checkpoint.pt``. A rank that raises writes ``rank<R>.failed`` (its error) into the run folder before it
exits; the others, whose next collective fails, stop with :class:`RankFailed` naming it. ``torchrun``
then stops every worker and names the failed rank too; rerunning the same command resumes from the
last checkpoint. Gradient averaging and all-gather orders are fixed, so a run repeats itself on the same
hardware; it matches one process within float round-off (summation order), not bit for bit.
"""
from __future__ import annotations

import datetime as _dt
import os
import traceback
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
import torch.distributed as dist
from torch import nn
from torch.nn import functional as F

from ..errors import PharlError
from .views import n_params

DEFAULT_TIMEOUT_S = 2 * 3600   # rank 0 may build labels and clips while the others wait at a barrier


class RankFailed(PharlError, RuntimeError):
    """Another rank of the run stopped; the message names it and how to resume."""


@dataclass
class DistContext:
    rank: int
    n_ranks: int
    local_rank: int

    @property
    def is_main(self) -> bool:
        return self.rank == 0

    def barrier(self) -> None:
        dist.barrier()


def current() -> DistContext | None:
    """The running process group as a :class:`DistContext` (``None`` when not distributed or on one rank)."""
    if not (dist.is_available() and dist.is_initialized()) or dist.get_world_size() < 2:
        return None
    return DistContext(dist.get_rank(), dist.get_world_size(), int(os.environ.get("LOCAL_RANK", dist.get_rank())))


def is_main_process() -> bool:
    ctx = current()
    return ctx is None or ctx.is_main


def init_from_env(device_spec: str = "auto") -> DistContext | None:
    """Join the process group ``torchrun`` describes (``WORLD_SIZE`` > 1): NCCL when the run uses CUDA,
    gloo otherwise; each rank takes GPU ``LOCAL_RANK``. Returns ``None`` outside torchrun."""
    n_ranks = int(os.environ.get("WORLD_SIZE", "1"))
    if n_ranks < 2:
        return None
    if not dist.is_initialized():
        local = int(os.environ.get("LOCAL_RANK", "0"))
        use_cuda = device_spec.startswith("cuda") or (device_spec == "auto" and torch.cuda.is_available())
        if use_cuda:
            torch.cuda.set_device(local)
        timeout = _dt.timedelta(seconds=float(os.environ.get("PHARL_DIST_TIMEOUT_S", DEFAULT_TIMEOUT_S)))
        dist.init_process_group("nccl" if use_cuda else "gloo", timeout=timeout)
    return current()


def rank_device_spec(device_spec: str, ctx: DistContext | None) -> str:
    """Under torchrun ``cuda`` / ``auto`` mean this rank's GPU ``cuda:LOCAL_RANK``."""
    if ctx is not None and device_spec in ("cuda", "auto") and torch.cuda.is_available():
        return f"cuda:{ctx.local_rank}"
    return device_spec


# --------------------------------------------------------------------------------- batch sharding
def shard_bounds(n: int, n_ranks: int) -> list[tuple[int, int]]:
    """Contiguous ``[lo, hi)`` slices of a batch of ``n`` windows, one per rank (sizes differ by <= 1)."""
    if n < n_ranks:
        raise ValueError(f"a batch of {n} windows cannot be split over {n_ranks} ranks "
                         f"(raise train.batch_size or use fewer processes)")
    edges = np.linspace(0, n, n_ranks + 1).round().astype(int)
    return [(int(edges[r]), int(edges[r + 1])) for r in range(n_ranks)]


def shard_view_index(n: int, lo: int, hi: int, views: int = 2) -> torch.Tensor:
    """Indices of rank slice ``[lo, hi)`` in the one-process stacked views (view v rows v*n..(v+1)*n-1):
    (views*b,) = [lo..hi-1, n+lo..n+hi-1(, 2n+lo..2n+hi-1)]; ``views=3`` for a phase-view method."""
    return torch.cat([torch.arange(v * n + lo, v * n + hi) for v in range(views)])


class _AllGather(torch.autograd.Function):
    """``all_gather`` with gradients: backward gives each rank the sum over ranks of the gradients of its part."""

    @staticmethod
    def forward(ctx, x):   # (n, ...) -> n_ranks x (n, ...)
        out = [torch.empty_like(x) for _ in range(dist.get_world_size())]
        dist.all_gather(out, x.contiguous())
        return tuple(out)

    @staticmethod
    def backward(ctx, *grads):   # n_ranks x (n, ...) -> (n, ...)
        g = torch.stack([t.contiguous() for t in grads])                  # (n_ranks, n, ...)
        dist.all_reduce(g)                                                 # sum over the ranks' losses
        return g[dist.get_rank()]


class _AllReduce(torch.autograd.Function):
    """Sum over ranks with gradients: backward sums the ranks' gradients (the sum feeds every rank)."""

    @staticmethod
    def forward(ctx, x):
        y = x.clone()
        dist.all_reduce(y)
        return y

    @staticmethod
    def backward(ctx, grad):
        g = grad.clone()
        dist.all_reduce(g)
        return g


def all_gather(x: torch.Tensor) -> tuple[torch.Tensor, ...]:
    return _AllGather.apply(x)


def all_reduce(x: torch.Tensor) -> torch.Tensor:
    return _AllReduce.apply(x)


def gather_batch(x: torch.Tensor, bounds: list[tuple[int, int]], views: int = 2) -> torch.Tensor:
    """All-gather the ranks' stacked views with gradients and put them in one-process order.

    ``x`` (V*b_r, ...): this rank's [view 1; view 2(; view 3)] of its slice (``views`` = V = 2, or 3 for
    a phase-view method). Returns (V*B, ...): view 1 of every window of the global batch, then view 2
    (then view 3). Slices may differ in size: they are padded to the largest for the collective and cut
    back after it (the padding is at the end of the tensor, after the last view).
    """
    sizes = [hi - lo for lo, hi in bounds]
    m = max(sizes)
    b = x.shape[0] // views
    pad = [0, 0] * (x.dim() - 1) + [0, views * (m - b)]
    parts = all_gather(F.pad(x, pad) if m > b else x)                     # n_ranks x (V*m, ...)
    out = [p[v * s:(v + 1) * s] for v in range(views) for p, s in zip(parts, sizes)]   # view-major
    return torch.cat(out)                                                 # (V*B, ...)


def average_gradients(params) -> None:
    """Average ``.grad`` over ranks in place (what DDP does for the encoder; used for extra modules)."""
    grads = [p.grad for p in params if p.grad is not None]
    if not grads:
        return
    flat = torch.cat([g.reshape(-1) for g in grads])
    dist.all_reduce(flat)
    flat /= dist.get_world_size()
    off = 0
    for g in grads:
        g.copy_(flat[off:off + g.numel()].view_as(g))
        off += g.numel()


# --------------------------------------------------------------------------------- BatchNorm
class SyncBatchNorm2d(nn.BatchNorm2d):
    """BatchNorm2d whose training statistics are those of the global batch (all ranks).

    Same parameters and buffers as ``nn.BatchNorm2d`` (checkpoints load into the plain encoder). Works
    on gloo (CPU) and NCCL: the per-channel sums go through autograd all-reduces (two passes, as a
    one-process BatchNorm computes mean and then variance). Outside a process group, or in eval mode,
    it is ``nn.BatchNorm2d``.
    """

    def forward(self, x: torch.Tensor) -> torch.Tensor:   # (N, C, H, W) -> (N, C, H, W)
        if not (self.training and dist.is_available() and dist.is_initialized() and dist.get_world_size() > 1):
            return super().forward(x)
        xf = x.float()
        c = xf.shape[1]
        count = torch.tensor([xf.numel() / c], device=xf.device, dtype=xf.dtype)
        s = all_reduce(torch.cat([xf.sum(dim=(0, 2, 3)), count]))         # (C + 1,) global sums, count
        n = s[c].detach()
        mean = s[:c] / n                                                   # (C,)
        centred = xf - mean.view(1, c, 1, 1)
        var = all_reduce(centred.pow(2).sum(dim=(0, 2, 3))) / n            # (C,) biased, for normalising
        if self.track_running_stats:
            with torch.no_grad():
                self.num_batches_tracked += 1
                mom = 1.0 / float(self.num_batches_tracked) if self.momentum is None else self.momentum
                self.running_mean.mul_(1 - mom).add_(mom * mean.detach().to(self.running_mean.dtype))
                unbiased = var.detach() * (n / (n - 1)).clamp(min=0)
                self.running_var.mul_(1 - mom).add_(mom * unbiased.to(self.running_var.dtype))
        y = centred * torch.rsqrt(var + self.eps).view(1, c, 1, 1)
        if self.affine:
            y = y * self.weight.view(1, c, 1, 1) + self.bias.view(1, c, 1, 1)
        return y.to(x.dtype)


def convert_sync_batchnorm(module: nn.Module) -> nn.Module:
    """Replace every ``nn.BatchNorm2d`` of ``module`` by :class:`SyncBatchNorm2d` (same tensors)."""
    for name, child in list(module.named_children()):
        if type(child) is nn.BatchNorm2d:
            new = SyncBatchNorm2d(child.num_features, child.eps, child.momentum, child.affine,
                                  child.track_running_stats)
            new.load_state_dict(child.state_dict())
            new.train(child.training)
            setattr(module, name, new)
        else:
            convert_sync_batchnorm(child)
    return module


class _Project(nn.Module):
    """``encoder.project`` as ``forward``, so DDP can wrap it (DDP reduces gradients of ``forward``)."""

    def __init__(self, encoder: nn.Module):
        super().__init__()
        self.encoder = encoder

    def forward(self, x: torch.Tensor):   # (2b, F, 3, H, W) -> h (2b, C), p (2b, D), z (2b, D)
        return self.encoder.project(x)


def wrap_ddp(model: nn.Module, device: torch.device) -> nn.Module:
    """The encoder's ``project`` under ``DistributedDataParallel`` (gradients averaged over ranks)."""
    from torch.nn.parallel import DistributedDataParallel

    ids = [device.index] if device.type == "cuda" else None
    return DistributedDataParallel(_Project(model), device_ids=ids, output_device=ids[0] if ids else None,
                                   forward_sync_buffers=False)   # SyncBatchNorm2d keeps buffers equal


# --------------------------------------------------------------------------------- failures
def failure_file(run_dir: Path, rank: int) -> Path:
    return Path(run_dir) / f"rank{rank}.failed"


def clear_failures(run_dir: Path, n_ranks: int) -> None:
    for r in range(n_ranks):
        failure_file(run_dir, r).unlink(missing_ok=True)


def record_failure(run_dir: Path, ctx: DistContext, exc: BaseException, where: str) -> None:
    """This rank failed: write its error where the other ranks (and the user) find it."""
    text = f"rank {ctx.rank} of {ctx.n_ranks} failed at {where}: {type(exc).__name__}: {exc}\n"
    text += "".join(traceback.format_exception(type(exc), exc, exc.__traceback__, limit=6))
    try:
        failure_file(run_dir, ctx.rank).write_text(text)
    except OSError:
        pass


def peer_failure(run_dir: Path, ctx: DistContext, exc: BaseException, where: str, resume_epoch: int) -> RankFailed:
    """The error a surviving rank raises when a collective fails because a peer stopped."""
    failed = [r for r in range(ctx.n_ranks) if r != ctx.rank and failure_file(run_dir, r).exists()]
    if failed:
        first = failure_file(run_dir, failed[0]).read_text().splitlines()[0]
        who = f"rank {', '.join(map(str, failed))} stopped ({first})"
    else:
        who = "another rank stopped without reporting (killed or out of memory; torchrun's summary names it)"
    return RankFailed(f"rank {ctx.rank}: {who}; this rank stops too at {where} "
                      f"[{type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''}]. "
                      f"Rerun the same command to resume from the last checkpoint (epoch {resume_epoch}).")


def _is_comm_error(exc: BaseException) -> bool:
    """A collective failed (a peer is gone), as opposed to this rank's own error."""
    dist_error = getattr(dist, "DistError", None)
    if dist_error is not None and isinstance(exc, dist_error):
        return True
    text = str(exc).lower()
    return any(k in text for k in ("connection closed", "connection reset", "broken pipe", "nccl", "gloo",
                                   "timed out", "peer"))


# --------------------------------------------------------------------------------- one run's placement
class Placement:
    """Where one run's steps execute: device, precision, layout and (optionally) the process group.

    The trainer asks it for the views of its slice of a batch (:meth:`make_views`), to encode them and
    return the whole batch's ``(h, p, z)`` (:meth:`project`), for device copies of metadata and bank
    (:meth:`to_device`, :meth:`candidates`) and to finish gradients (:meth:`after_backward`). One
    process is a placement too (``ctx`` None): ``Placement()`` is one CPU process in float32, NCHW, on
    which every method is the identity of the plain path; :meth:`for_run` reads a run's settings.
    """

    def __init__(self, device: torch.device = torch.device("cpu"), dtype=None, channels_last: bool = False,
                 ctx: DistContext | None = None):
        self.device, self.dtype, self.channels_last, self.ctx = device, dtype, bool(channels_last), ctx
        self.ddp: nn.Module | None = None

    @classmethod
    def for_run(cls, tcfg, device: str | None = None) -> "Placement":
        from .device import amp_dtype, configure_determinism, resolve_device, use_channels_last

        ctx = current()
        spec = rank_device_spec(device or getattr(tcfg, "device", "auto"), ctx)   # this rank's GPU under torchrun
        dev = resolve_device(spec)
        configure_determinism(dev)
        return cls(dev, amp_dtype(dev, getattr(tcfg, "amp", True)),
                   use_channels_last(dev, getattr(tcfg, "channels_last", True)), ctx)

    @property
    def is_main(self) -> bool:
        return self.ctx is None or self.ctx.is_main

    def describe(self) -> dict:
        from .device import describe

        return {**describe(self.device, self.dtype, self.channels_last), "world_size": 1 if self.ctx is None
                else self.ctx.n_ranks}

    def prepare(self, model: nn.Module) -> nn.Module:
        """Global-batch BatchNorm when distributed, then move to the device (NHWC on CUDA)."""
        from .device import prepare_model

        if self.ctx is not None:
            convert_sync_batchnorm(model)
        return prepare_model(model, self.device, self.channels_last)

    def wrap(self, model: nn.Module) -> None:
        """DDP around the encoder (after its weights are loaded), when distributed."""
        if self.ctx is not None:
            self.ddp = wrap_ddp(model, self.device)

    def make_views(self, clips, rows: np.ndarray, g: torch.Generator, view_cfg,
                   third: np.ndarray | None = None) -> torch.Tensor:
        """This rank's stacked views (2b, F, 3, H, W): its slice of the views one process would make.
        With a partner table ``third`` (N,) (a phase-view method) the partners' views follow: (3b, ...)."""
        from .views import augment

        def stack(r):   # [anchor, anchor(, partner)] clips of rows r: (V*len(r), F, H, W, 3) uint8
            x = torch.from_numpy(np.ascontiguousarray(clips[r]))
            xs = [x, x] if third is None else [x, x, torch.from_numpy(np.ascontiguousarray(clips[third[r]]))]
            return torch.cat(xs)

        if self.ctx is None:
            return augment(stack(rows), g, view_cfg)                       # (2B|3B, F, 3, H, W)
        n, v = len(rows), 2 if third is None else 3
        lo, hi = shard_bounds(n, self.ctx.n_ranks)[self.ctx.rank]
        r = torch.rand(v * n, n_params(view_cfg), generator=g)              # the whole batch's draw (VB, 11 | 14)
        return augment(stack(rows[lo:hi]), g, view_cfg, params=r[shard_view_index(n, lo, hi, v)])

    def project(self, model: nn.Module, views: torch.Tensor, n_rows: int):
        """Encode this rank's views; returns float32 ``(h, p, z)`` of the whole batch, each (2B, .)
        (3B for a phase-view method)."""
        from .device import autocast, channels_last_frames, to_device

        x = to_device(views, self.device)
        if self.channels_last:
            x = channels_last_frames(x)
        train_step = self.ddp is not None and model.training and torch.is_grad_enabled()
        with autocast(self.device, self.dtype):
            h, p, z = self.ddp(x) if train_step else model.project(x)
        if self.dtype is not None:   # loss in float32: unit norm recomputed from the float32 projection
            h, p = h.float(), p.float()
            z = F.normalize(p, dim=1)
        if self.ctx is not None:
            bounds = shard_bounds(n_rows, self.ctx.n_ranks)
            lo, hi = bounds[self.ctx.rank]
            v = x.shape[0] // (hi - lo)                                    # 2 views, or 3 (phase view)
            h, p, z = (gather_batch(t, bounds, v) for t in (h, p, z))      # (VB, .) one-process order
        return h, p, z

    def to_device(self, *tensors: torch.Tensor):
        return tuple(t.to(self.device) for t in tensors)

    def candidates(self, cands):
        """The bank snapshot on the run's device (the bank itself stays on the CPU, in checkpoints as is)."""
        if self.device.type == "cpu":
            return cands
        return type(cands)(*(t.to(self.device, non_blocking=True) for t in
                             (cands.emb, cands.traj, cands.label, cands.window, cands.valid)))

    def after_backward(self, extra: nn.Module | None) -> None:
        """Average the gradients of modules outside DDP (a baseline's extra head) over ranks."""
        if self.ctx is not None and extra is not None:
            average_gradients(list(extra.parameters()))

    def clear_failures(self, run_dir: Path) -> None:
        if self.ctx is not None and self.ctx.is_main:
            clear_failures(run_dir, self.ctx.n_ranks)

    def failed(self, run_dir: Path, exc: BaseException, where: str, resume_epoch: int) -> BaseException:
        """The exception to raise for ``exc``: :class:`RankFailed` naming the peer when a collective
        failed, else ``exc`` itself, recorded in ``rank<R>.failed`` for the others (one process: ``exc``)."""
        if self.ctx is None or isinstance(exc, RankFailed):
            return exc
        peers = [r for r in range(self.ctx.n_ranks) if r != self.ctx.rank and failure_file(run_dir, r).exists()]
        if peers or _is_comm_error(exc):
            return peer_failure(run_dir, self.ctx, exc, where, resume_epoch)
        record_failure(run_dir, self.ctx, exc, where)
        return exc
