"""One training step (paper §3.5): the batch's views -> encoder -> objective -> finite check -> backward
-> AdamW -> memory bank.

Every step runs through a :class:`~.distributed.Placement`, which says where the encoder runs and how a
batch is split over ``torchrun`` ranks; ``Placement()`` is one CPU process in float32, NCHW, and
``Placement.for_run`` is what ``train.train_run`` uses. The objective is the spec's own, or the PHARL
objective (:func:`pharl_loss`) for a spec without one.
"""
from __future__ import annotations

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


# --------------------------------------------------------------------------------------------- step
def loss_on_views(model: PHARLEncoder, views: torch.Tensor, rows: np.ndarray, data: RunData,
                  bank: Candidates | None, spec: MethodSpec, tcfg, lambda_phys: float, extra=None, epoch: int = 0,
                  third: np.ndarray | None = None, *, place: Placement):
    """Encoder + objective on this process's stacked views (2b|3b, F, 3, H, W) of batch ``rows`` (3 views
    with a partner table ``third``): ``place`` encodes them on its device and returns the whole batch's
    embeddings (gathered over ranks under torchrun; ``learning/distributed.py``).

    Returns ``(total, terms, stats, z, (traj, label, window))``."""
    meta = [batch_meta(rows, data)] * 2 + ([] if third is None else [batch_meta(third[rows], data)])
    traj, label, window = (torch.cat(t) for t in zip(*meta))               # (VB,) each, V = 2 or 3
    h, p, z = place.project(model, views, len(rows))                       # (VB, C), (VB, D), (VB, D) whole batch
    traj, label, window = place.to_device(traj, label, window)
    objective = spec.objective or pharl_loss
    total, terms, stats = objective(z=z, p=p, h=h, traj=traj, label=label, window=window, bank=bank, tcfg=tcfg,
                                    lambda_phys=lambda_phys, spec=spec, extra=extra, epoch=epoch,
                                    times=data.times)
    return total, terms, stats, z, (traj, label, window)


def forward_loss(model: PHARLEncoder, clips, rows: np.ndarray, data: RunData, bank: Candidates | None,
                 g: torch.Generator, spec: MethodSpec, tcfg, lambda_phys: float, view_cfg: ViewConfig,
                 extra=None, epoch: int = 0, third: np.ndarray | None = None, *, place: Placement):
    """Sample -> two (or three) views -> encoder -> objective (no prefetching). Returns as :func:`loss_on_views`."""
    views = place.make_views(clips, rows, g, view_cfg, third)
    return loss_on_views(model, views, rows, data, bank, spec, tcfg, lambda_phys, extra, epoch, third, place=place)


def train_step(model: PHARLEncoder, opt: torch.optim.Optimizer, bank: MemoryBank, views: torch.Tensor,
               rows: np.ndarray, data: RunData, spec: MethodSpec, tcfg, lambda_phys: float, *, place: Placement,
               step: int = 0, epoch: int = 0, extra=None, third: np.ndarray | None = None):
    """One optimiser step as the trainer takes it, on views (2B|3B, F, 3, H, W) of batch ``rows``:
    objective against the bank's snapshot (masks built before the enqueue) -> finite check -> backward
    -> (rank gradient reduction) -> AdamW step -> enqueue of the batch's detached embeddings.

    Returns ``(total, terms, stats, z, chance)``; ``chance``: :func:`chance_of` for this batch (None
    for a spec without the physics term)."""
    cands = place.candidates(bank.candidates())
    total, terms, stats, z, meta = loss_on_views(model, views, rows, data, cands, spec, tcfg, lambda_phys, extra,
                                                 epoch, third, place=place)
    check_finite(total, terms, step, epoch, rows, data)
    chance = chance_of(spec, meta, cands, tcfg)
    opt.zero_grad(set_to_none=True)
    total.backward()
    place.after_backward(extra)
    opt.step()
    bank.enqueue(*(t.detach().cpu() for t in (z, *meta)))                 # after the masks and the step
    return total, terms, stats, z, chance
