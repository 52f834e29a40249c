"""Multi-Grained Contrast baseline (Shen et al. 2025): window-local embeddings aligned with a
trajectory-global representation.

What the paper fixes (§4.3): one sentence, MGC "aligns local window embeddings with a global trajectory
representation", on PHARL's encoder, data, trajectory positives and memory bank. The original works on
image regions of several sizes; the temporal construction below is this project's interpretation
(docs/objectives.md §6, marked there as inferred).

What this project does:

- two granularities, as MGC contrasts a fine and a coarse level:
  - window level: Eq. (1), the shared multi-positive sum-inside-the-log InfoNCE over batch + bank;
  - trajectory level: the local embedding q_i = normalise(pred(p_i)) (online branch with a predictor,
    Linear(D, D) - BN - ReLU - Linear(D, D), ``build_extra``) is contrasted against trajectory globals
    g_T = normalise(sum of the detached embeddings of trajectory T's entries in batch + bank).
    The positive is the anchor's own trajectory global **without its own window** (both views of it and
    its stale bank copies left out), otherwise the alignment would be trivial; the negatives are the
    globals of every other trajectory present in batch or bank. Anchors whose trajectory has no other
    window among the candidates are skipped. Single-positive cross-entropy at the shared tau = 0.2;
- targets are stop-gradient copies of the online embeddings (no momentum encoder);
- L = (L_window + w_global L_global) / (1 + w_global) with ``w_global = 1``: the paper's description is
  the alignment itself, so the trajectory level gets the same weight as the window level.

How this departs from Shen et al. 2025 (their paper and released pre-training code; the same list is
in docs/deviations_baselines.md):

1. granularity: MGC contrasts image regions at three spatial levels of a ViT-S/16 (16 px patches,
   2 x 2-patch and 7 x 7-patch pooled regions in the released code; the paper lists c in {1, 2, 7, 14}
   patches [unverified]); here two temporal levels: the window and its trajectory;
2. correspondences: MGC matches regions of two crops of one image by their overlap and weights each
   pair's loss by its IoU; here the positives are temporal (Eq. 1's trajectory positives at the window
   level, the anchor's own-trajectory global at the trajectory level), all with weight 1;
3. loss: MGC's is a single-positive cross-entropy per level at temperature 0.1 between the online
   prediction of one view and the momentum target of the other, symmetrised, with the other regions
   of the batch as negatives and no memory bank; here the window level is Eq. (1) (several positives,
   sum inside the log, batch + shared bank) and the trajectory level a single-positive cross-entropy
   against the other trajectories' globals, both at the shared tau = 0.2;
4. targets: MGC's come from a momentum encoder and momentum projectors (m 0.996 rising to 1 on a
   cosine schedule); here from the online encoder under stop-gradient;
5. heads: MGC has a 3-layer BN projector (4096 hidden, 128 out, output BN without affine) and a
   2-layer predictor per level; here the shared two-layer head, and one BN predictor on the trajectory
   level only (the window level reads z directly);
6. weighting: MGC averages its levels with the weights 10 : 10 : 2 (the numbers of matched pairs it
   draws per level, patches : small regions : large regions); here 1 : 1;
7. optimisation: MGC pre-trains 800 epochs with AdamW (lr 1e-3 x batch / 256, weight decay 0.05,
   cosine, gradient clipping at 3.0); here the shared schedule of every method.

Terms logged: ``window``, ``global``.
"""
from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import nn
from torch.nn import functional as F

from ..objectives import Candidates, TermOut, build_relations, motion_loss
from .common import Baseline, candidate_embeddings

NEG_INF = float("-inf")


def global_predictor(dim: int) -> nn.Sequential:
    """Online-branch predictor of the local embedding: (n, dim) -> (n, dim)."""
    return nn.Sequential(nn.Linear(dim, dim, bias=False), nn.BatchNorm1d(dim), nn.ReLU(inplace=True),
                         nn.Linear(dim, dim))


def local_global_loss(q: torch.Tensor, z: torch.Tensor, traj, label, window, bank: Candidates | None,
                      tau: float) -> TermOut:
    """Trajectory-level term: ``q`` (M, D) normalised local predictions, ``z`` (M, D) the batch embeddings
    (detached here), ``traj``/``window`` (M,) codes; candidates = batch then valid bank slots."""
    m = q.shape[0]
    rel = build_relations(traj, label, window, bank)
    cols = candidate_embeddings(z, bank)                                   # (N, D) detached
    b_traj = traj if bank is None else torch.cat([traj, bank.traj])        # (N,)
    b_window = window if bank is None else torch.cat([window, bank.window])
    c_valid = torch.ones(cols.shape[0], dtype=torch.bool, device=cols.device)
    if bank is not None:
        c_valid[m:] = bank.valid
    # own global: same-trajectory candidates other than the anchor's own window (other view, stale copies)
    own = rel.pos_traj & (b_window.view(1, -1) != window.view(m, 1))       # (M, N)
    has = own.any(1)                                                       # (M,)
    n_used = int(has.sum())
    if n_used == 0:
        return TermOut(q.sum() * 0.0, 0, m)
    g_own = F.normalize(own.float() @ cols, dim=1)                         # (M, D)
    # every trajectory's global from all its valid candidates
    codes, inv = torch.unique(b_traj[c_valid], return_inverse=True)        # (U,), (N_valid,)
    sums = torch.zeros(len(codes), cols.shape[1], dtype=cols.dtype, device=cols.device)
    g_all = F.normalize(sums.index_add_(0, inv, cols[c_valid]), dim=1)    # (U, D) one global per trajectory
    other = codes.view(1, -1) != traj.view(m, 1)                           # (M, U)
    l_own = (q * g_own).sum(1, keepdim=True) / tau                         # (M, 1)
    l_other = (q @ g_all.T / tau).masked_fill(~other, NEG_INF)             # (M, U)
    logits = torch.cat([l_own, l_other], 1)[has]                           # (U', 1 + U)
    per = torch.logsumexp(logits, 1) - logits[:, 0]
    return TermOut(per.mean(), n_used, m - n_used)


@dataclass(frozen=True)
class MultiGrainedContrast(Baseline):
    """Window-level InfoNCE + local-to-trajectory-global alignment (module docstring)."""

    w_global: float = 1.0
    uses_form = True

    def build_extra(self, tcfg, model) -> nn.Module:
        return global_predictor(int(tcfg.embed_dim))

    def __call__(self, *, z, p, traj, label, window, bank, tcfg, spec, extra, **_):
        win = motion_loss(z, traj, label, window, bank, tau=tcfg.tau, mask=False, form=spec.form)
        q = F.normalize(extra(p), dim=1)                                   # (M, D) local predictions
        glob = local_global_loss(q, z, traj, label, window, bank, tcfg.tau)
        total = (win.loss + self.w_global * glob.loss) / (1.0 + self.w_global)
        return total, {"window": win.loss, "global": glob.loss}, {
            "used_motion": win.n_used, "skipped_motion": win.n_skipped,
            "used_global": glob.n_used, "skipped_global": glob.n_skipped}
