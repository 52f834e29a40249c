"""What the six baselines share (paper §4.3: "all baselines use trajectory-consistent temporal positives").

- :class:`Baseline`: base of the baseline objectives. An objective is a frozen dataclass whose fields
  are its hyper-parameters, so ``MethodSpec.describe()`` (and with it the run hash) records them through
  the objective's repr. :meth:`Baseline.validate` is called by ``MethodSpec.__post_init__`` and refuses
  options the objective would silently ignore (the PHARL-only switches, a memory bank for a method
  without negatives, a missing phase view), naming what is available. Three hooks the trainer reads
  (``learning/train.py``): :attr:`Baseline.reads_train` (the method-owned train settings it reads, e.g.
  ``bt_lambda``; the others key none of its runs), :meth:`Baseline.train_settings` (shared train
  settings its own ones replace, e.g. Barlow Twins' batch size) and :meth:`Baseline.first_selectable_epoch`
  (the first epoch whose weights may become ``best.pt``, e.g. HNM's first mixing epoch).
- :func:`trajectory_partner`: row pairing for the objectives that need row-aligned A/B views (Barlow
  Twins, the feature level of CD): window i is paired with another window of its trajectory in the
  batch, so the A/B positives are temporal (different windows), not only two augmentations of one clip.
- :func:`candidate_embeddings`: the batch (detached) followed by the bank, the columns of ``similarity``.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import torch

from ..objectives import Candidates

# MethodSpec switches that only the PHARL objective reads (step.pharl_loss)
PHARL_ONLY = ("mask", "physics", "binary", "stratified", "var")
# train settings that belong to one baseline (config.TrainConfig): they key only the runs of an objective
# that reads them (Baseline.reads_train) or maps them onto shared ones (Baseline.train_settings)
METHOD_TRAIN_FIELDS = ("bt_dim", "bt_batch_size", "bt_lambda")


@dataclass(frozen=True)
class Baseline:
    """Base class of a baseline objective: ``__call__(**trainer_kwargs) -> (total, terms, stats)``."""

    uses_bank: ClassVar[bool] = True     # reads the shared memory bank's negatives
    uses_form: ClassVar[bool] = False    # reads MethodSpec.form (sum-inside-log vs L_out)
    phase_view: ClassVar[bool] = False   # needs the third, phase-bucket view
    reads_train: ClassVar[tuple[str, ...]] = ()   # method-owned train settings it reads (METHOD_TRAIN_FIELDS)

    def train_settings(self, tcfg) -> dict:
        """Shared train settings (name -> value) that this objective's own settings replace in its runs."""
        return {}

    def first_selectable_epoch(self, epochs: int) -> int:
        """The first epoch (0-based) whose weights the checkpoint rule may choose as ``best.pt``."""
        return 0

    def options(self) -> str:
        opts = [f"bank={'True|False' if self.uses_bank else 'False'}", f"phase_view={self.phase_view}"]
        if self.uses_form:
            opts.append("form='sum'|'out'")
        return ", ".join(opts)

    def validate(self, spec) -> None:
        """Raise ``ValueError`` for MethodSpec options this objective cannot honour."""
        bad = [f"{f}=True (an option of the PHARL objective only)" for f in PHARL_ONLY if getattr(spec, f)]
        if spec.var_on is not None:
            bad.append(f"var_on={spec.var_on!r} (an option of the PHARL objective only)")
        if spec.bank and not self.uses_bank:
            bad.append(f"bank=True ({type(self).__name__} has no negatives, so a memory bank has no role)")
        if spec.phase_view != self.phase_view:
            bad.append(f"phase_view={spec.phase_view} ({type(self).__name__} "
                       f"{'needs' if self.phase_view else 'takes no'} third phase-bucket view)")
        if spec.form != "sum" and not self.uses_form:
            bad.append(f"form={spec.form!r} ({type(self).__name__} has no multi-positive InfoNCE form to switch)")
        if bad:
            raise ValueError(f"method {spec.name!r} ({type(self).__name__}): incompatible options: "
                             f"{'; '.join(bad)}. Available for {type(self).__name__}: {self.options()}")


def trajectory_partner(traj: torch.Tensor, window: torch.Tensor) -> torch.Tensor:
    """Partner index (B,) per row: the next window (by window code, cyclically) of the same trajectory.

    ``traj``, ``window``: (B,) codes of one view's rows. A row alone with its trajectory is its own
    partner (its A/B pair is then two augmentations of the same window). The pairing depends only on
    the codes, so permuting the batch permutes the pairs with it.
    """
    b, dev = traj.shape[0], traj.device
    order = torch.argsort(traj * (int(window.max()) + 1 if b else 1) + window)   # (B,) sorted by (traj, window)
    t_sorted = traj[order]
    pos = torch.arange(b, device=dev)
    nxt = torch.roll(pos, -1)                                  # (B,) position of the next row
    # position of the first row of each row's trajectory group, for the cyclic wrap
    is_start = torch.ones(b, dtype=torch.bool, device=dev)
    is_start[1:] = t_sorted[1:] != t_sorted[:-1]
    start_pos = torch.cummax(torch.where(is_start, pos, torch.zeros_like(pos)), 0).values
    is_end = torch.ones(b, dtype=torch.bool, device=dev)
    is_end[:-1] = t_sorted[1:] != t_sorted[:-1]
    partner_pos = torch.where(is_end, start_pos, nxt)                      # (B,) in sorted positions
    partner = torch.empty(b, dtype=torch.long, device=dev)
    partner[order] = order[partner_pos]
    return partner


def candidate_embeddings(z: torch.Tensor, bank: Candidates | None) -> torch.Tensor:
    """(N, D) detached candidate columns: the batch's embeddings, then the bank's slots."""
    if bank is None or bank.emb.shape[0] == 0:
        return z.detach()
    return torch.cat([z.detach(), bank.emb.detach()], 0)


def zero_like(x: torch.Tensor) -> torch.Tensor:
    """A 0 that keeps the graph connected to ``x``."""
    return x.sum() * 0.0
