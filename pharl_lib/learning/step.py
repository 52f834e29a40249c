"""One training step (paper §3.5): the batch's views -> encoder -> objective -> finite check -> backward
-> AdamW -> memory bank.

Every step runs through a :class:`~.distributed.Placement`, which says where the encoder runs and how a
batch is split over ``torchrun`` ranks; ``Placement()`` is one CPU process in float32, NCHW, and
``Placement.for_run`` is what ``train.train_run`` uses. The objective is the spec's own, or the PHARL
objective (:func:`pharl_loss`) for a spec without one.

A spec with ``momentum > 0`` (HNM) has a key encoder: :func:`momentum_copy` of the encoder, encoding the
same views without gradient (:func:`momentum_keys`; the objective gets them as ``keys``, the bank stores
them instead of the online ``z``) and moved towards the encoder after every optimiser step
(:func:`ema_update`, MoCo's ``theta_k <- m theta_k + (1 - m) theta_q`` on the parameters; its BatchNorm
buffers are its own, from its own forward passes). Without one every step is as before, value for value.
"""
from __future__ import annotations

import copy
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import torch

from ..errors import PharlError
from .bank import MemoryBank
from .distributed import Placement
from .methods import MethodSpec
from .model import PHARLEncoder
from .objectives import Candidates, pharl_objective, physics_chance
from .run_data import RunData, batch_meta
from .views import ViewConfig, augment


class NonFiniteLoss(PharlError, FloatingPointError):
    """A loss term became NaN/inf; the message names the step, the term and the batch's window ids."""


# ---------------------------------------------------------------------------------------- objective
def pharl_loss(*, z, p, traj, label, window, bank, tcfg, lambda_phys, spec, times=None, **_):
    """The PHARL objective (``objectives.pharl_objective``) of a spec without its own: the spec's switches,
    the config's tau and weights. Takes the keywords every objective takes; returns ``(total, terms, stats)``."""
    return pharl_objective(z, p, traj, label, window, bank, tau=tcfg.tau, tau_p=tcfg.tau_p, mask=spec.mask,
                           physics=spec.physics, binary=spec.binary, var=spec.var, lambda_phys=lambda_phys,
                           lambda_var=tcfg.lambda_var, form=spec.form, var_on=spec.var_on or tcfg.var_on,
                           phys_form=physics_form(spec, tcfg), times=times, dt_pos=tcfg.traj_pos_dt_s,
                           phys_anchors=tcfg.phys_anchors)


def physics_form(spec: MethodSpec, tcfg) -> str:
    """The InfoNCE form of L_physics: a spec in SupCon's L_out form keeps it, else ``train.phys_form``."""
    return "out" if spec.form == "out" else tcfg.phys_form


def has_physics_term(spec: MethodSpec) -> bool:
    """Whether ``spec`` trains the PHARL objective with its physics term (Eq. 7)."""
    return spec.physics and spec.objective is None


def chance_of(spec: MethodSpec, meta, bank: Candidates | None, tcfg) -> float | None:
    """The chance value of L_physics (``objectives.physics_chance``) on a batch's ``meta`` = (traj,
    label, window) against ``bank``, for a spec with the physics term (None otherwise)."""
    if not has_physics_term(spec):
        return None
    return float(physics_chance(*meta, bank=bank, binary=spec.binary, form=physics_form(spec, tcfg),
                                anchors=tcfg.phys_anchors).loss)


def check_finite(total, terms, step: int, epoch: int, rows: np.ndarray, data: RunData,
                 where: str = "training") -> None:
    """Raise :class:`NonFiniteLoss` when ``total`` or a term of ``terms`` is NaN/inf, naming the step
    (``where="validation"``: a validation batch), the term and the window ids of ``rows``."""
    for name, val in list(terms.items()) + [("total", total)]:
        if not bool(torch.isfinite(val.detach()).all()):
            ids = [str(i) for i in data.window_ids[rows]]
            at = f"step {step}" if where == "training" else "a validation batch"
            raise NonFiniteLoss(f"non-finite {where} loss at {at} (epoch {epoch}): term '{name}' = "
                                f"{float(val.detach())}; batch window ids: {ids}")


# -------------------------------------------------------------------------------------------- views
def make_views(clips, rows: np.ndarray, g: torch.Generator, view_cfg: ViewConfig,
               third: np.ndarray | None = None) -> torch.Tensor:
    """Memmap read + two augmented views (as ``views.two_views``, stacked): (2B, F, 3, H, W). With a
    partner table ``third`` (N,) (:func:`.run_data.draw_third`) a view of each anchor's partner window
    is appended: (3B, F, 3, H, W). One process's views of the whole batch (``Placement.make_views``
    gives a rank its slice of them)."""
    x = torch.from_numpy(np.ascontiguousarray(clips[rows]))                # (B, F, H, W, 3) uint8
    xs = [x, x] if third is None else [x, x, torch.from_numpy(np.ascontiguousarray(clips[third[rows]]))]
    return augment(torch.cat(xs), g, view_cfg)                             # (2B|3B, F, 3, H, W): view 1, view 2(, 3)


def iter_views(batches, clips, g: torch.Generator, view_cfg: ViewConfig, prefetch: bool = False,
               third: np.ndarray | None = None, make=None):
    """Yield ``(rows, views)`` per batch; with ``prefetch`` one worker thread prepares the next batch's
    views while the current step runs. The worker consumes ``g`` strictly in batch order, so the views
    are identical with and without prefetching. ``make`` replaces :func:`make_views` (a rank's slice:
    ``Placement.make_views``)."""
    build = make or make_views
    if not prefetch:
        for rows in batches:
            yield rows, build(clips, rows, g, view_cfg, third)
        return
    with ThreadPoolExecutor(max_workers=1) as pool:
        fut = pool.submit(build, clips, batches[0], g, view_cfg, third) if len(batches) else None
        for i, rows in enumerate(batches):
            views = fut.result()
            if i + 1 < len(batches):
                fut = pool.submit(build, clips, batches[i + 1], g, view_cfg, third)
            yield rows, views


# -------------------------------------------------------------------------------- momentum encoder
def momentum_copy(model: torch.nn.Module) -> torch.nn.Module:
    """The key encoder at its start: a copy of ``model`` (same weights, device and layout) that takes no
    gradient."""
    key = copy.deepcopy(model)
    for p in key.parameters():
        p.requires_grad_(False)
    return key


@torch.no_grad()
def ema_update(key_model: torch.nn.Module, model: torch.nn.Module, momentum: float) -> None:
    """``theta_k <- m theta_k + (1 - m) theta_q`` for every parameter of ``key_model`` and its twin in
    ``model`` (the online encoder, after its optimiser step)."""
    m = float(momentum)
    for pk, pq in zip(key_model.parameters(), model.parameters()):
        pk.mul_(m).add_(pq.detach(), alpha=1.0 - m)


@torch.no_grad()
def momentum_keys(key_model: torch.nn.Module, views: torch.Tensor, n_rows: int, place: Placement) -> torch.Tensor:
    """The key encoder's normalised embeddings (VB, D) of the views (whole batch, like ``Placement.project``)."""
    return place.project(key_model, views, n_rows)[2].detach()


# --------------------------------------------------------------------------------------------- step
def loss_on_views(model: PHARLEncoder, views: torch.Tensor, rows: np.ndarray, data: RunData,
                  bank: Candidates | None, spec: MethodSpec, tcfg, lambda_phys: float, extra=None, epoch: int = 0,
                  third: np.ndarray | None = None, *, place: Placement, keys: torch.Tensor | None = None):
    """Encoder + objective on this process's stacked views (2b|3b, F, 3, H, W) of batch ``rows`` (3 views
    with a partner table ``third``): ``place`` encodes them on its device and returns the whole batch's
    embeddings (gathered over ranks under torchrun; ``learning/distributed.py``). ``keys`` (VB, D): the
    key encoder's embeddings of the same views, passed to the objective (a spec with ``momentum``).

    Returns ``(total, terms, stats, z, (traj, label, window))``."""
    meta = [batch_meta(rows, data)] * 2 + ([] if third is None else [batch_meta(third[rows], data)])
    traj, label, window = (torch.cat(t) for t in zip(*meta))               # (VB,) each, V = 2 or 3
    h, p, z = place.project(model, views, len(rows))                       # (VB, C), (VB, D), (VB, D) whole batch
    traj, label, window = place.to_device(traj, label, window)
    objective = spec.objective or pharl_loss
    more = {} if keys is None else {"keys": keys}
    total, terms, stats = objective(z=z, p=p, h=h, traj=traj, label=label, window=window, bank=bank, tcfg=tcfg,
                                    lambda_phys=lambda_phys, spec=spec, extra=extra, epoch=epoch,
                                    times=data.times, **more)
    return total, terms, stats, z, (traj, label, window)


def forward_loss(model: PHARLEncoder, clips, rows: np.ndarray, data: RunData, bank: Candidates | None,
                 g: torch.Generator, spec: MethodSpec, tcfg, lambda_phys: float, view_cfg: ViewConfig,
                 extra=None, epoch: int = 0, third: np.ndarray | None = None, *, place: Placement, key_model=None):
    """Sample -> two (or three) views -> encoder (and key encoder) -> objective (no prefetching). Returns
    as :func:`loss_on_views`."""
    views = place.make_views(clips, rows, g, view_cfg, third)
    keys = None if key_model is None else momentum_keys(key_model, views, len(rows), place)
    return loss_on_views(model, views, rows, data, bank, spec, tcfg, lambda_phys, extra, epoch, third, place=place,
                         keys=keys)


def train_step(model: PHARLEncoder, opt: torch.optim.Optimizer, bank: MemoryBank, views: torch.Tensor,
               rows: np.ndarray, data: RunData, spec: MethodSpec, tcfg, lambda_phys: float, *, place: Placement,
               step: int = 0, epoch: int = 0, extra=None, third: np.ndarray | None = None, key_model=None):
    """One optimiser step as the trainer takes it, on views (2B|3B, F, 3, H, W) of batch ``rows``:
    (key encoder's keys ->) objective against the bank's snapshot (masks built before the enqueue) ->
    finite check -> backward -> (rank gradient reduction) -> AdamW step (-> EMA update of the key encoder)
    -> enqueue of the batch's detached embeddings (the keys, with a key encoder).

    Returns ``(total, terms, stats, z, chance)``; ``chance``: :func:`chance_of` for this batch (None
    for a spec without the physics term)."""
    cands = place.candidates(bank.candidates())
    keys = None if key_model is None else momentum_keys(key_model, views, len(rows), place)
    total, terms, stats, z, meta = loss_on_views(model, views, rows, data, cands, spec, tcfg, lambda_phys, extra,
                                                 epoch, third, place=place, keys=keys)
    check_finite(total, terms, step, epoch, rows, data)
    chance = chance_of(spec, meta, cands, tcfg)
    opt.zero_grad(set_to_none=True)
    total.backward()
    place.after_backward(extra)
    opt.step()
    if key_model is not None:
        ema_update(key_model, model, spec.momentum)
    bank.enqueue(*(t.detach().cpu() for t in (z if keys is None else keys, *meta)))   # after the masks and the step
    return total, terms, stats, z, chance
