"""HNM baseline: MoCHi hard-negative mixing (Kalantidis et al. 2020) on the trajectory InfoNCE.

What the paper fixes (§4.3): an HNM baseline citing Kalantidis et al. that "re-weights or emphasizes hard
negative samples", with PHARL's encoder, data, trajectory positives, memory bank, tau = 0.2 and lr.
It does not give MoCHi's N, s, s' nor the warm-up.

What Kalantidis et al. fix: MoCHi on MoCo-v2, i.e. queries q from the online encoder, keys from a
momentum (EMA) copy of it, a FIFO queue of keys as the negatives, tau = 0.2; per query the N hardest
queue negatives, s synthetic negatives mixed from pairs of them and s' from the query and one of them.

What this project does (docs/objectives.md §2):

- momentum encoder (the spec's ``momentum = 0.99``; ``learning/step.py``): an EMA copy of the encoder,
  theta_k <- m theta_k + (1 - m) theta_q after every optimiser step (parameters only; its BatchNorm
  keeps its own running statistics, as MoCo's), encodes the same views without gradient; its keys are
  the in-batch candidate columns (``keys``) and what the bank holds, so the bank is MoCo's queue with
  PHARL's metadata. MoCo's m = 0.999 is for ~10^5-10^6 steps; at the ``cpu`` scale (308 steps) it would
  leave the keys at the initial weights, so m = 0.99 (time constant 100 steps; MoCo's ablation found
  0.99 close to 0.999). Gradients flow through the queries only, as in MoCo;
- base loss: Eq. (1), the multi-positive sum-inside-the-log InfoNCE over batch + bank with trajectory
  positives (``objectives.motion_loss`` without the contact mask; against the keys);
- per anchor q, the hardest set = the top-``n_hard`` candidates by q . n among its **negatives** only:
  same-trajectory entries (the positives), the anchor itself, stale bank copies of its window and
  empty bank slots are masked to -inf *before* the top-N, otherwise false negatives would be mixed;
- ``s`` pair mixes h = normalise(a n_i + (1 - a) n_j), i != j from the hardest set, a ~ U(0, 1), and
  ``s_prime`` query mixes h' = normalise(b q + (1 - b) n_j), b ~ U(0, 0.5); computed without gradient
  (q detached inside the mix), per anchor, never enqueued; their logits q . h / tau are appended to the
  denominator only. Anchors with fewer than 2 (1) negatives get no pair (query) mixes;
- defaults MoCHi(N, s, s') = (64, 64, 32): the cpu bank holds 1024 slots, so N and s are ~6 % and s'
  ~3 % of the negatives, the proportions of MoCHi's ImageNet-100 settings (e.g. (256, 512, 256) on a
  16k queue) scaled to the smaller bank;
- warm-up: mixing starts at epoch ``ceil(warmup_frac * epochs)`` (10 %: epoch 10 of the paper's 100,
  SynCo's default; epoch 1 in ``smoke`` and ``cpu``), at the latest in the last epoch, because on a random
  encoder "hard" negatives are noise;
- checkpoint: ``best.pt`` is chosen only among the epochs that mix (``first_selectable_epoch``): under
  the minimum-validation-loss rule the warm-up's epoch 0 otherwise won every time, and HNM's rows were
  vanilla's;
- validation (the trainer validates under ``torch.no_grad``) always mixes, with a fixed generator, so
  the validation objective is the same function at every epoch and the min-validation-loss checkpoint
  is not biased towards the warm-up epochs (whose training loss has no synthetic negatives).

Terms logged: ``hnm`` (the loss), ``hard_sim`` (mean cosine of each anchor's hardest negative).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import torch
from torch.nn import functional as F

from ..objectives import Candidates, build_relations, multi_positive_nce, similarity
from .common import Baseline, candidate_embeddings

NEG_INF = float("-inf")


@dataclass
class Mixed:
    """Synthetic negatives of M anchors (S = s + s_prime per anchor) and the draws that made them."""

    emb: torch.Tensor         # (M, S, D) L2-normalised, no gradient
    valid: torch.Tensor       # (M, S) bool
    hard_idx: torch.Tensor    # (M, n) candidate columns of the hardest set, hardest first
    n_hard: torch.Tensor      # (M,) usable entries of hard_idx (= min(n, #negatives))
    pair_i: torch.Tensor      # (M, s) positions in the hardest set
    pair_j: torch.Tensor      # (M, s)
    alpha: torch.Tensor       # (M, s)
    query_j: torch.Tensor     # (M, s_prime)
    beta: torch.Tensor        # (M, s_prime)


@torch.no_grad()
def mix_hard_negatives(q: torch.Tensor, cols: torch.Tensor, sim: torch.Tensor, neg: torch.Tensor, n_hard: int,
                       s: int, s_prime: int, g: torch.Generator | None = None) -> Mixed:
    """MoCHi steps 1-3 for anchors ``q`` (M, D) against candidate columns ``cols`` (N, D).

    ``sim`` (M, N) cosine similarities, ``neg`` (M, N) bool: the negatives (positives, self, invalid
    slots already False). All random numbers come from one ``torch.rand`` call on ``g``.
    """
    q = q.detach()
    m, n_cols = sim.shape
    n = max(1, min(int(n_hard), n_cols))
    score = sim.detach().masked_fill(~neg, NEG_INF)                        # (M, N)
    hard_idx = score.topk(n, dim=1).indices                                # (M, n) hardest first
    n_valid = neg.sum(1).clamp(max=n)                                      # (M,)
    hard = cols.detach()[hard_idx]                                         # (M, n, D)
    r = torch.rand(m, 3 * s + 2 * s_prime, generator=g).to(sim.device)     # (M, 3s + 2s'), drawn on the CPU
    nv = n_valid.view(m, 1).float()
    pair_i = (r[:, :s] * nv).long().clamp(max=n - 1)                       # (M, s) in [0, n_valid)
    pair_j = (r[:, s:2 * s] * (nv - 1).clamp(min=0)).long()                # (M, s) in [0, n_valid - 1)
    pair_j = (pair_j + (pair_j >= pair_i).long()).clamp(max=n - 1)         # skip i: j != i
    alpha = r[:, 2 * s:3 * s]                                              # (M, s) ~ U(0, 1)
    query_j = (r[:, 3 * s:3 * s + s_prime] * nv).long().clamp(max=n - 1)   # (M, s')
    beta = 0.5 * r[:, 3 * s + s_prime:]                                    # (M, s') ~ U(0, 0.5)
    take = lambda idx: torch.gather(hard, 1, idx.unsqueeze(-1).expand(-1, -1, hard.shape[2]))  # (M, k, D)
    h = F.normalize(alpha.unsqueeze(-1) * take(pair_i) + (1 - alpha).unsqueeze(-1) * take(pair_j), dim=2)
    hq = F.normalize(beta.unsqueeze(-1) * q.unsqueeze(1) + (1 - beta).unsqueeze(-1) * take(query_j), dim=2)
    valid = torch.cat([(n_valid >= 2).view(m, 1).expand(m, s), (n_valid >= 1).view(m, 1).expand(m, s_prime)], 1)
    return Mixed(torch.cat([h, hq], 1), valid, hard_idx, n_valid, pair_i, pair_j, alpha, query_j, beta)


def hnm_loss(z: torch.Tensor, traj, label, window, bank: Candidates | None, *, tau: float, n_hard: int, s: int,
             s_prime: int, mix: bool = True, g: torch.Generator | None = None, form: str = "sum",
             keys: torch.Tensor | None = None):
    """Eq. (1) InfoNCE with MoCHi synthetic negatives in the denominator. ``z`` (M, D) normalised queries;
    ``keys`` (M, D) the momentum encoder's embeddings of the same rows, the in-batch columns (None: the
    queries themselves, with gradient through those columns too).

    Returns ``(TermOut, mean hardest-negative cosine (scalar tensor), Mixed | None)``.
    """
    rel = build_relations(traj, label, window, bank)
    cols = candidate_embeddings(z if keys is None else keys, bank)         # (N, D) detached
    sim = similarity(z, bank) if keys is None else z @ cols.T              # (M, N)
    neg = rel.cand & ~rel.pos_traj                                         # (M, N) negatives of each anchor
    hardest = sim.detach().masked_fill(~neg, NEG_INF).max(1).values        # (M,)
    hard_sim = hardest[torch.isfinite(hardest)].mean() if bool(neg.any()) else sim.new_zeros(())
    if not mix or s + s_prime == 0:
        return multi_positive_nce(sim / tau, rel.pos_traj, rel.cand, form=form), hard_sim, None
    mixed = mix_hard_negatives(z, cols, sim, neg, n_hard, s, s_prime, g)
    syn = torch.einsum("md,msd->ms", z, mixed.emb)                         # (M, S) gradient through z only
    logits = torch.cat([sim, syn], 1) / tau                                # (M, N + S)
    pos = torch.cat([rel.pos_traj, torch.zeros_like(mixed.valid)], 1)      # synthetic: never positives
    denom = torch.cat([rel.cand, mixed.valid], 1)
    return multi_positive_nce(logits, pos, denom, form=form), hard_sim, mixed


@dataclass(frozen=True)
class HNM(Baseline):
    """MoCHi(N, s, s') on the trajectory InfoNCE; see the module docstring."""

    n_hard: int = 64
    s: int = 64
    s_prime: int = 32
    warmup_frac: float = 0.1
    uses_form = True

    def start_epoch(self, epochs: int) -> int:
        """The first mixing epoch: ``ceil(warmup_frac * epochs)``, at the latest the last one."""
        return min(int(math.ceil(self.warmup_frac * epochs)), max(0, int(epochs) - 1))

    def first_selectable_epoch(self, epochs: int) -> int:
        return self.start_epoch(epochs)

    def __call__(self, *, z, traj, label, window, bank, tcfg, spec, epoch=0, keys=None, **_):
        training = torch.is_grad_enabled()
        mix = (epoch >= self.start_epoch(tcfg.epochs)) or not training
        g = None if training else torch.Generator().manual_seed(0)   # validation: the same draws every epoch
        out, hard_sim, _ = hnm_loss(z, traj, label, window, bank, tau=tcfg.tau, n_hard=self.n_hard, s=self.s,
                                    s_prime=self.s_prime, mix=mix, g=g, form=spec.form, keys=keys)
        return out.loss, {"hnm": out.loss, "hard_sim": hard_sim}, {"used_motion": out.n_used,
                                                                  "skipped_motion": out.n_skipped,
                                                                  "mixing": int(mix)}
