"""Each baseline's loss against its paper's algorithm box, written out plainly here: values and gradients to
float round-off (docs/objectives.md §1-4).

- InfoNCE (Oord et al. 2018; vanilla's Eq. 1): -log sum_pos exp(s / tau) / sum_cand exp(s / tau), per anchor;
- SimSiam (Chen & He 2021, Algorithm 1): L = D(p1, stopgrad(z2)) / 2 + D(p2, stopgrad(z1)) / 2,
  D(p, z) = -cos(p, z); its projector and predictor as its released builder has them;
- Barlow Twins (Zbontar et al. 2021, Algorithm 1): c = norm(z_a)^T norm(z_b) / N,
  loss = sum_i (1 - c_ii)^2 + lambda sum_{i != j} c_ij^2; its projector;
- MoCHi (Kalantidis et al. 2020, §4): the N hardest negatives of the query, h = normalise(a n_i + (1 - a) n_j)
  and h' = normalise(b q + (1 - b) n_j) appended to the denominator, on a momentum encoder's keys.
"""
import math
from types import SimpleNamespace

import pytest
import torch
from torch import nn
from torch.nn import functional as F

from pharl_lib.learning.baselines.bt import BarlowTwins, barlow_twins_loss
from pharl_lib.learning.baselines.heads import HEADS, barlow_twins_projector, set_head, simsiam_projector
from pharl_lib.learning.baselines.hnm import HNM, hnm_loss
from pharl_lib.learning.baselines.simsiam import SimSiam, predictor, simsiam_loss
from pharl_lib.learning.methods import get_method
from pharl_lib.learning.model import PHARLEncoder
from pharl_lib.learning.objectives import Candidates, build_relations
from pharl_lib.learning.step import pharl_loss
from pharl_lib.seeding import torch_generator


def _close(a, b, what=""):
    torch.testing.assert_close(a, b, rtol=1e-5, atol=1e-6, msg=lambda m: f"{what}: {m}")


def _grads(loss, *xs):
    return torch.autograd.grad(loss, xs, allow_unused=True, retain_graph=True)


def _metadata():
    """Two views of 6 windows of 3 trajectories, and a bank with positives, a stale copy of window 10, other
    trajectories and two empty slots."""
    traj1, win1 = torch.tensor([0, 0, 1, 1, 1, 2]), torch.tensor([10, 11, 20, 22, 21, 30])
    bank_meta = dict(traj=torch.tensor([0, 1, 3, 3, 4, -1, -1]), label=torch.full((7,), -1, dtype=torch.long),
                     window=torch.tensor([10, 23, 40, 41, 50, -1, -1]),
                     valid=torch.tensor([True, True, True, True, True, False, False]))
    return torch.cat([traj1, traj1]), torch.cat([win1, win1]), bank_meta


# ------------------------------------------------------------------------------- InfoNCE (vanilla)
def paper_infonce(z, cols, traj, window, c_traj, c_window, c_valid, tau):
    """Eq. (1) row by row: candidates are every valid column but the anchor itself (and a bank copy of its own
    window), positives the candidates of its trajectory; anchors without a positive are left out."""
    m, losses = len(z), []
    for i in range(m):
        num, den = [], []
        for k in range(len(cols)):
            if not c_valid[k] or k == i or (k >= m and int(c_window[k]) == int(window[i])):
                continue
            e = torch.exp(torch.dot(z[i], cols[k]) / tau)
            den.append(e)
            if int(c_traj[k]) == int(traj[i]):
                num.append(e)
        if num:
            losses.append(-torch.log(torch.stack(num).sum() / torch.stack(den).sum()))
    return torch.stack(losses).mean()


def test_vanilla_is_infonce_in_value_and_gradient():
    g = torch_generator(0, "infonce")
    traj, window, bm = _metadata()
    label = torch.full_like(traj, -1)
    z = F.normalize(torch.randn(12, 8, generator=g), dim=1).requires_grad_(True)
    bank = Candidates(emb=F.normalize(torch.randn(7, 8, generator=g), dim=1), **bm)
    tcfg = SimpleNamespace(tau=0.2, tau_p=0.2, lambda_var=1.0, var_on="z", traj_pos_dt_s=0.0, phys_anchors="contact",
                           phys_form="sum")
    ours, terms, _ = pharl_loss(z=z, p=z, traj=traj, label=label, window=window, bank=bank, tcfg=tcfg, lambda_phys=1.0,
                                spec=get_method("vanilla"))
    cols = torch.cat([z, bank.emb])                                         # in-batch columns carry gradient
    c_meta = [torch.cat([traj, bank.traj]), torch.cat([window, bank.window]),
              torch.cat([torch.ones(12, dtype=torch.bool), bank.valid])]
    ref = paper_infonce(z, cols, traj, window, *c_meta, 0.2)
    _close(ours, ref, "value")
    _close(_grads(ours, z)[0], _grads(ref, z)[0], "gradient")
    # two views and no bank: one positive per anchor, the NT-Xent of SimCLR / CPC's InfoNCE
    two = F.normalize(torch.randn(8, 5, generator=g), dim=1).requires_grad_(True)
    t2, w2 = torch.tensor([0, 1, 2, 3] * 2), torch.tensor([0, 1, 2, 3] * 2)
    ours2 = pharl_loss(z=two, p=two, traj=t2, label=torch.full_like(t2, -1), window=w2, bank=None, tcfg=tcfg,
                       lambda_phys=1.0, spec=get_method("vanilla"))[0]
    logits = (two @ two.T / 0.2).masked_fill(torch.eye(8, dtype=torch.bool), float("-inf"))
    ntxent = F.cross_entropy(logits, torch.tensor([4, 5, 6, 7, 0, 1, 2, 3]))
    _close(ours2, ntxent, "NT-Xent")
    _close(_grads(ours2, two)[0], _grads(ntxent, two)[0], "NT-Xent gradient")


# -------------------------------------------------------------------------------------- SimSiam
def paper_D(p, z):
    """Algorithm 1's negative cosine similarity, with the stop-gradient on z."""
    z = z.detach()
    return -(F.normalize(p, dim=1) * F.normalize(z, dim=1)).sum(dim=1).mean()


def test_simsiam_loss_is_algorithm_1_in_value_and_gradient():
    g = torch_generator(1, "simsiam-paper")
    b, d = 6, 8
    h = predictor(d, 2)
    z = torch.randn(2 * b, d, generator=g).requires_grad_(True)            # projector outputs, view 1 then view 2
    p = h(z)
    ours = simsiam_loss(z, p, 2)
    ref = paper_D(p[:b], z[b:]) / 2 + paper_D(p[b:], z[:b]) / 2
    _close(ours, ref, "value")
    for a, r in zip(_grads(ours, z, *h.parameters()), _grads(ref, z, *h.parameters())):
        _close(a, r, "gradient")
    # three views (the phase-bucket view): Algorithm 1 over the 6 ordered pairs, averaged
    z3 = torch.randn(3 * b, d, generator=g).requires_grad_(True)
    p3 = h(z3)
    zs, ps = z3.split(b), p3.split(b)
    ref3 = sum(paper_D(ps[a], zs[c]) for a in range(3) for c in range(3) if a != c) / 6
    ours3 = SimSiam()(p=z3, extra=h)[0]
    _close(ours3, ref3, "three views")
    _close(_grads(ours3, z3)[0], _grads(ref3, z3)[0], "three views gradient")


def test_simsiam_heads_are_the_released_builder():
    proj = simsiam_projector(16, 8)
    kinds = [type(m).__name__ for m in proj]
    assert kinds == ["Linear", "BatchNorm1d", "ReLU", "Linear", "BatchNorm1d", "ReLU", "Linear", "BatchNorm1d"]
    lin = [m for m in proj if isinstance(m, nn.Linear)]
    assert [(m.in_features, m.out_features) for m in lin] == [(16, 16), (16, 16), (16, 8)]
    assert all(m.bias is None for m in lin)                                 # every Linear is followed by BN
    assert proj[7].affine is False and proj[1].affine and proj[4].affine     # the output BN has no affine
    out = proj(torch.randn(32, 16, generator=torch_generator(2, "proj")))
    _close(out.mean(0), torch.zeros(8), "output BN mean")
    torch.testing.assert_close(out.var(0, unbiased=False), torch.ones(8), rtol=0, atol=1e-3)   # BN: unit variance
    pred = predictor(8, 2)                                                  # 2048-512-2048: a D/4 bottleneck
    assert [type(m).__name__ for m in pred] == ["Linear", "BatchNorm1d", "ReLU", "Linear"]
    assert SimSiam().build_extra(SimpleNamespace(embed_dim=128), None)[0].out_features == 32
    spec = get_method("simsiam")
    enc = set_head(PHARLEncoder(0.125, 16), spec.head)
    assert isinstance(enc.head[-1], nn.BatchNorm1d) and enc.head[0].in_features == enc.backbone.out_dim
    x = torch.randint(0, 256, (4, 2, 3, 16, 16), dtype=torch.uint8, generator=torch_generator(3, "x"))
    h_, p_, z_ = enc.project(x)                                             # z, what evaluation scores: normalise(p)
    _close(z_, F.normalize(p_, dim=1), "evaluated z")
    _close(p_, enc.head(h_), "p is the projector output")


# --------------------------------------------------------------------------------- Barlow Twins
def paper_barlow(z_a, z_b, lambd, eps=1e-5):
    """Algorithm 1 (norm along the batch as the released code's BatchNorm1d(affine=False): biased variance + eps)."""
    n, d = z_a.shape
    norm = lambda z: (z - z.mean(0)) / torch.sqrt(z.var(0, unbiased=False) + eps)
    c = norm(z_a).T @ norm(z_b) / n                                         # (D, D)
    c_diff = (c - torch.eye(d)).pow(2)
    off = ~torch.eye(d, dtype=torch.bool)
    c_diff = torch.where(off, c_diff * lambd, c_diff)                       # off_diagonal(c_diff).mul_(lambda)
    return c_diff.sum()


def test_barlow_twins_is_algorithm_1_in_value_and_gradient():
    g = torch_generator(4, "bt-paper")
    a = (torch.randn(10, 6, generator=g) * 3 + 1).requires_grad_(True)
    b = (a.detach() + torch.randn(10, 6, generator=g)).requires_grad_(True)
    for lambd in (1 / 6, 5e-3):
        ours = barlow_twins_loss(a, b, lambd)[0]
        ref = paper_barlow(a, b, lambd)
        _close(ours, ref, f"value at lambda {lambd}")
        for x, y in zip(_grads(ours, a, b), _grads(ref, a, b)):
            _close(x, y, f"gradient at lambda {lambd}")
    # the objective reads lambda from train.bt_lambda (0: 1/D) and pairs each window with a trajectory partner
    traj, window, _ = _metadata()
    p = torch.randn(12, 6, generator=g)
    j = torch.tensor([1, 0, 4, 2, 3, 5])                                    # next window (by code) of its trajectory
    for lam, want in ((0.0, 1 / 6), (5e-3, 5e-3)):
        got = BarlowTwins()(p=p, traj=traj, window=window, tcfg=SimpleNamespace(bt_lambda=lam))[0]
        _close(got, paper_barlow(p[:6], p[6:][j], want), f"objective, bt_lambda {lam}")


def test_barlow_twins_projector_is_the_papers():
    proj = barlow_twins_projector(16, 24)
    assert [type(m).__name__ for m in proj] == ["Linear", "BatchNorm1d", "ReLU", "Linear", "BatchNorm1d", "ReLU",
                                                "Linear"]
    lin = [m for m in proj if isinstance(m, nn.Linear)]
    assert [(m.in_features, m.out_features) for m in lin] == [(16, 24), (24, 24), (24, 24)]
    assert all(m.bias is None for m in lin)
    assert set(HEADS) == {"simsiam", "barlow-twins"} and get_method("bt").head == "barlow-twins"
    with pytest.raises(ValueError, match="unknown projection head 'mlp3'"):
        set_head(PHARLEncoder(0.125, 8), "mlp3")


# --------------------------------------------------------------------------- MoCHi (momentum keys)
def paper_mochi(q, keys, bank, traj, window, mixed, tau, s, s_prime):
    """MoCHi written per query: candidates = keys of the batch (but the query's own row) and the valid bank
    slots (but a copy of its own window); the hardest n of its negatives by q . n; the pair mixes and query
    mixes of the draws in ``mixed`` (their points computed from the detached query: no gradient flows into
    them); -log sum_pos e^(q.k/tau) / (sum_cand e^(q.k/tau) + sum_synthetic e^(q.h/tau))."""
    m = len(q)
    cols = torch.cat([keys, bank.emb])
    c_traj, c_win = torch.cat([traj, bank.traj]), torch.cat([window, bank.window])
    c_valid = torch.cat([torch.ones(m, dtype=torch.bool), bank.valid])
    losses = []
    for i in range(m):
        cand = [k for k in range(len(cols)) if c_valid[k] and k != i and not (k >= m and c_win[k] == window[i])]
        pos = [k for k in cand if c_traj[k] == traj[i]]
        negs = sorted((k for k in cand if c_traj[k] != traj[i]), key=lambda k: -float(q[i].detach() @ cols[k]))
        hard = negs[:mixed.hard_idx.shape[1]]
        qd = q[i].detach()
        syn = []
        if len(hard) >= 2:
            for t in range(s):
                a_, b_, al = hard[int(mixed.pair_i[i, t])], hard[int(mixed.pair_j[i, t])], mixed.alpha[i, t]
                syn.append(F.normalize(al * cols[a_] + (1 - al) * cols[b_], dim=0))
        if len(hard) >= 1:
            for t in range(s_prime):
                j_, be = hard[int(mixed.query_j[i, t])], mixed.beta[i, t]
                syn.append(F.normalize(be * qd + (1 - be) * cols[j_], dim=0))
        if not pos:
            continue
        num = torch.stack([torch.exp(q[i] @ cols[k] / tau) for k in pos]).sum()
        den = torch.stack([torch.exp(q[i] @ cols[k] / tau) for k in cand] +
                          [torch.exp(q[i] @ h / tau) for h in syn]).sum()
        losses.append(-torch.log(num / den))
    return torch.stack(losses).mean()


def test_mochi_on_momentum_keys_is_the_papers_in_value_and_gradient():
    g = torch_generator(5, "mochi-paper")
    traj, window, bm = _metadata()
    label = torch.full_like(traj, -1)
    q = F.normalize(torch.randn(12, 8, generator=g), dim=1).requires_grad_(True)
    keys = F.normalize(q.detach() + 0.3 * torch.randn(12, 8, generator=g), dim=1).requires_grad_(True)
    bank = Candidates(emb=F.normalize(torch.randn(7, 8, generator=g), dim=1), **bm)
    s, s_prime = 4, 3
    out, _, mixed = hnm_loss(q, traj, label, window, bank, tau=0.2, n_hard=3, s=s, s_prime=s_prime,
                             g=torch_generator(6, "mix"), keys=keys)
    ref = paper_mochi(q, keys.detach(), bank, traj, window, mixed, 0.2, s, s_prime)
    _close(out.loss, ref, "value")
    gq, gk = _grads(out.loss, q, keys)
    _close(gq, _grads(ref, q)[0], "gradient")
    assert gk is None                                                       # keys are constants, as in MoCo
    # the synthetic points mix the hardest negatives of the *keys*, never a positive
    rel = build_relations(traj, label, window, bank)
    neg = (rel.cand & ~rel.pos_traj)
    for i in range(12):
        nv = int(mixed.n_hard[i])
        assert neg[i, mixed.hard_idx[i, :nv]].all()


def test_hnm_trains_on_a_momentum_encoder_and_chooses_among_mixing_epochs():
    spec = get_method("hnm")
    assert spec.momentum == 0.99 and spec.bank and "momentum" in spec.describe()
    hnm = HNM()
    assert [hnm.start_epoch(e) for e in (1, 2, 10, 100)] == [0, 1, 1, 10]   # at the latest the last epoch
    assert hnm.first_selectable_epoch(100) == 10
    assert math.isclose(hnm.warmup_frac, 0.1)
