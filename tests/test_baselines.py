"""§4.3 baseline losses against plainly written loop references, and their invariants.

No library oracle: lightly (BarlowTwinsLoss, NegativeCosineSimilarity) cannot be installed beside
environment.lock without pulling torchvision and a second torch build, so the references are loops."""
import math

import pandas as pd
import pytest
import torch
from torch.nn import functional as F

from pharl_lib.learning.baselines.bt import barlow_twins_loss
from pharl_lib.learning.baselines.cd import feature_nce, normalised_entropy
from pharl_lib.learning.baselines.common import trajectory_partner
from pharl_lib.learning.baselines.hnm import hnm_loss, mix_hard_negatives
from pharl_lib.learning.baselines.mgc import local_global_loss
from pharl_lib.learning.baselines.simsiam import simsiam_loss
from pharl_lib.learning.objectives import Candidates, build_relations, motion_loss, similarity
from pharl_lib.learning.phase import phase_buckets, phase_partners
from pharl_lib.seeding import rng, torch_generator


# ------------------------------------------------------------------------------------ fixtures
def _batch(seed=0, n_win=6, d=8):
    """Two views of n_win windows of 3 trajectories (one of them with a single window), plus a bank
    holding same-trajectory entries, a stale copy of window 0, other trajectories and empty slots."""
    g = torch_generator(seed, "baseline-test")
    traj1 = torch.tensor([0, 0, 1, 1, 1, 2])[:n_win]
    win1 = torch.tensor([10, 11, 20, 22, 21, 30])[:n_win]
    traj, window = torch.cat([traj1, traj1]), torch.cat([win1, win1])
    label = torch.full_like(traj, -1)
    z = F.normalize(torch.randn(2 * n_win, d, generator=g), dim=1)
    p = torch.randn(2 * n_win, d, generator=g) * 2.0
    k = 7
    bank = Candidates(emb=F.normalize(torch.randn(k, d, generator=g), dim=1),
                      traj=torch.tensor([0, 1, 3, 3, 4, -1, -1]),
                      label=torch.full((k,), -1, dtype=torch.long),
                      window=torch.tensor([10, 23, 40, 41, 50, -1, -1]),   # slot 0: stale copy of window 10
                      valid=torch.tensor([True, True, True, True, True, False, False]))
    return z, p, traj, label, window, bank


def _cols(z, traj, window, bank):
    """Candidate list: (embedding, traj, window, valid, batch index or None)."""
    cols = [(z[k], int(traj[k]), int(window[k]), True, k) for k in range(len(z))]
    if bank is not None:
        cols += [(bank.emb[k], int(bank.traj[k]), int(bank.window[k]), bool(bank.valid[k]), None)
                 for k in range(len(bank.traj))]
    return cols


def _in_a(i, col, window):
    emb, t, w, valid, bidx = col
    if not valid:
        return False
    return bidx != i if bidx is not None else w != int(window[i])


def _perm_two_views(perm, *xs):
    b = len(perm)
    idx = torch.cat([perm, perm + b])
    return [x[idx] for x in xs]


# ------------------------------------------------------------------------- trajectory pairing
def ref_partner(traj, window):
    out = []
    for i in range(len(traj)):
        same = sorted(int(window[k]) for k in range(len(traj)) if int(traj[k]) == int(traj[i]))
        nxt = same[(same.index(int(window[i])) + 1) % len(same)]
        out.append(next(k for k in range(len(traj)) if int(traj[k]) == int(traj[i]) and int(window[k]) == nxt))
    return out


def test_trajectory_partner_matches_loop_and_follows_permutation():
    traj = torch.tensor([3, 1, 3, 1, 3, 7, 2, 2])
    window = torch.tensor([5, 9, 2, 4, 8, 0, 6, 1])
    part = trajectory_partner(traj, window)
    assert part.tolist() == ref_partner(traj, window)
    assert part[5] == 5                                                   # alone: its own partner
    assert all(int(traj[part[i]]) == int(traj[i]) for i in range(len(traj)))
    perm = torch.tensor([4, 0, 7, 2, 6, 1, 3, 5])
    part_p = trajectory_partner(traj[perm], window[perm])
    assert torch.equal(window[perm][part_p], window[part][perm])


# ----------------------------------------------------------------------------------- HNM (MoCHi)
def ref_hard_set(q, cols, traj, window, i, n):
    negs = [(float(torch.dot(q[i], c[0])), k) for k, c in enumerate(cols)
            if _in_a(i, c, window) and c[1] != int(traj[i])]
    negs.sort(reverse=True)
    return [k for _, k in negs[:n]]


def test_mochi_hard_set_excludes_positives_and_mixes_match_loop():
    z, p, traj, label, window, bank = _batch()
    # make the bank's same-trajectory entries the most similar candidates: they must still be excluded
    bank.emb[0] = F.normalize(z[0] + 0.02, dim=0)
    bank.emb[1] = F.normalize(z[2] + 0.01, dim=0)
    rel = build_relations(traj, label, window, bank)
    sim = similarity(z, bank)
    cols_t = torch.cat([z, bank.emb])
    neg = rel.cand & ~rel.pos_traj
    n_hard, s, s2 = 4, 5, 3
    mixed = mix_hard_negatives(z, cols_t, sim, neg, n_hard, s, s2, torch_generator(1, "mix"))
    cols = _cols(z, traj, window, bank)
    for i in range(len(z)):
        ref = ref_hard_set(z, cols, traj, window, i, n_hard)
        nv = int(mixed.n_hard[i])
        assert nv == len(ref)
        assert mixed.hard_idx[i, :nv].tolist() == ref
        assert all(cols[k][1] != int(traj[i]) for k in ref)               # no same-trajectory entry
        for m in range(s):
            a, bj, al = int(mixed.pair_i[i, m]), int(mixed.pair_j[i, m]), float(mixed.alpha[i, m])
            assert a != bj and a < nv and bj < nv
            h = al * cols[ref[a]][0] + (1 - al) * cols[ref[bj]][0]
            torch.testing.assert_close(mixed.emb[i, m], h / h.norm())
        for m in range(s2):
            j, be = int(mixed.query_j[i, m]), float(mixed.beta[i, m])
            assert 0 <= be < 0.5 and j < nv
            h = be * z[i] + (1 - be) * cols[ref[j]][0]
            torch.testing.assert_close(mixed.emb[i, s + m], h / h.norm())
    assert mixed.valid.all()


def ref_hnm(z, traj, window, bank, tau, syn, syn_valid):
    cols = _cols(z, traj, window, bank)
    losses, skipped = [], 0
    for i in range(len(z)):
        num = den = 0.0
        n_pos = 0
        for c in cols:
            if not _in_a(i, c, window):
                continue
            e = math.exp(float(torch.dot(z[i], c[0])) / tau)
            den += e
            if c[1] == int(traj[i]):
                num += e
                n_pos += 1
        for m in range(syn.shape[1]):
            if syn_valid[i, m]:
                den += math.exp(float(torch.dot(z[i], syn[i, m])) / tau)
        if n_pos == 0:
            skipped += 1
            continue
        losses.append(-math.log(num / den))
    return sum(losses) / len(losses), skipped


def test_hnm_loss_matches_loop_with_bank_and_skips_empty_positive_sets():
    z, p, traj, label, window, bank = _batch()
    # window 30 is trajectory 2's only window; give its view 1 another code: neither view has a positive
    traj = traj.clone()
    traj[5] = 9                                                            # view 1 of window 30: no positive
    out, hard_sim, mixed = hnm_loss(z, traj, label, window, bank, tau=0.2, n_hard=3, s=4, s_prime=2,
                                    g=torch_generator(2, "hnm"))
    ref, skipped = ref_hnm(z, traj, window, bank, 0.2, mixed.emb, mixed.valid)
    cols = _cols(z, traj, window, bank)
    for i in range(len(z)):   # the loss mixed each anchor's own hardest negatives, positives masked first
        nv = int(mixed.n_hard[i])
        assert mixed.hard_idx[i, :nv].tolist() == ref_hard_set(z, cols, traj, window, i, 3)
    assert out.loss.item() == pytest.approx(ref, rel=1e-5)
    assert out.n_skipped == skipped == 2 and out.n_used == len(z) - 2   # both views of window 30
    assert -1.0 <= float(hard_sim) <= 1.0


def test_hnm_without_mixing_is_eq1_and_gradient_skips_synthetics():
    z, p, traj, label, window, bank = _batch()
    plain, _, none = hnm_loss(z, traj, label, window, bank, tau=0.2, n_hard=4, s=4, s_prime=2, mix=False)
    assert none is None
    assert plain.loss.item() == pytest.approx(motion_loss(z, traj, label, window, bank, 0.2, mask=False).loss.item())
    zz = z.clone().requires_grad_(True)
    out, _, mixed = hnm_loss(zz, traj, label, window, bank, tau=0.2, n_hard=4, s=4, s_prime=2,
                             g=torch_generator(3, "hnm"))
    assert not mixed.emb.requires_grad
    out.loss.backward()
    assert torch.isfinite(zz.grad).all() and zz.grad.abs().sum() > 0
    # more (harder) negatives in the denominator only raise the loss
    assert out.loss.item() > plain.loss.item()


def test_hnm_too_few_negatives_gives_no_mixes():
    z = F.normalize(torch.randn(4, 5, generator=torch_generator(0, "few")), dim=1)
    traj, window = torch.tensor([0, 0, 0, 1]), torch.tensor([1, 2, 3, 4])
    label = torch.full((4,), -1)
    rel = build_relations(traj, label, window)
    neg = rel.cand & ~rel.pos_traj
    mixed = mix_hard_negatives(z, z, similarity(z), neg, 8, 3, 2)
    assert mixed.n_hard.tolist() == [1, 1, 1, 3]
    assert not mixed.valid[:3, :3].any() and mixed.valid[:3, 3:].all()   # one negative: query mixes only
    assert mixed.valid[3].all()
    assert torch.isfinite(mixed.emb).all()


# -------------------------------------------------------------------------------- Barlow Twins
def ref_bt(a, b, lambd, eps=1e-5):
    n, d = a.shape

    def std(x):
        out = torch.empty_like(x)
        for j in range(d):
            col = [float(x[r, j]) for r in range(n)]
            mu = sum(col) / n
            var = sum((v - mu) ** 2 for v in col) / n
            for r in range(n):
                out[r, j] = (col[r] - mu) / math.sqrt(var + eps)
        return out

    sa, sb = std(a), std(b)
    loss = 0.0
    for i in range(d):
        for j in range(d):
            c = sum(float(sa[r, i]) * float(sb[r, j]) for r in range(n)) / n
            loss += (1 - c) ** 2 if i == j else lambd * c * c
    return loss


def test_barlow_twins_matches_loop_and_pairs_trajectory_windows():
    from pharl_lib.learning.baselines.bt import BarlowTwins
    z, p, traj, label, window, bank = _batch()
    bt = BarlowTwins()
    loss, terms, _ = bt(p=p, traj=traj, window=window)
    b = len(p) // 2
    part = ref_partner(traj[:b], window[:b])
    ref = ref_bt(p[:b], p[b:][part], 1.0 / p.shape[1])
    assert loss.item() == pytest.approx(ref, rel=1e-5)
    assert terms["on_diag"].item() + terms["off_diag"].item() / p.shape[1] == pytest.approx(ref, rel=1e-5)
    # permuting the batch (both views alike) changes nothing
    perm = torch.tensor([3, 5, 0, 1, 4, 2])
    pp, tp, wp = _perm_two_views(perm, p, traj, window)
    assert bt(p=pp, traj=tp, window=wp)[0].item() == pytest.approx(loss.item(), rel=1e-5)


def test_barlow_twins_identical_decorrelated_views_reach_zero():
    h = torch.tensor([[1, 1, 1, 1, 1, 1, 1, 1], [1, -1, 1, -1, 1, -1, 1, -1], [1, 1, -1, -1, 1, 1, -1, -1],
                      [1, -1, -1, 1, 1, -1, -1, 1], [1, 1, 1, 1, -1, -1, -1, -1]], dtype=torch.float32).T
    a = h[:, 1:] * torch.tensor([3.0, 0.5, 2.0, 1.0]) + 7.0                # (8, 4) orthogonal columns, any scale
    loss, on, off = barlow_twins_loss(a, a.clone(), 1.0 / 4, eps=0.0)
    assert loss.item() == pytest.approx(0.0, abs=1e-6)
    noisy = barlow_twins_loss(a, a + torch.randn(8, 4, generator=torch_generator(0, "n")), 0.25)[0]
    assert noisy.item() > 0.01


# ------------------------------------------------------------------------------------- SimSiam
def test_simsiam_matches_loop_stops_gradient_and_minimum_is_minus_one():
    g = torch_generator(0, "simsiam")
    v, b, d = 3, 4, 6
    p = torch.randn(v * b, d, generator=g, requires_grad=True)
    q = torch.randn(v * b, d, generator=g, requires_grad=True)
    loss = simsiam_loss(p, q, v)
    terms = []
    for a in range(v):
        for c in range(v):
            if a != c:
                for i in range(b):
                    terms.append(-float(F.cosine_similarity(q[a * b + i].detach(), p[c * b + i].detach(), dim=0)))
    assert loss.item() == pytest.approx(sum(terms) / len(terms), rel=1e-5)
    loss.backward()
    assert p.grad is None or p.grad.abs().sum() == 0                      # targets are stop-gradient
    assert q.grad.abs().sum() > 0
    same = torch.randn(b, d, generator=g)
    assert simsiam_loss(same.repeat(v, 1), same.repeat(v, 1), v).item() == pytest.approx(-1.0, abs=1e-6)
    perm = torch.tensor([2, 0, 3, 1])
    idx = torch.cat([perm + k * b for k in range(v)])
    assert simsiam_loss(p[idx], q[idx], v).item() == pytest.approx(loss.item(), rel=1e-6)


def test_simsiam_objective_uses_its_predictor_on_three_views():
    from pharl_lib.learning.baselines.simsiam import SimSiam
    obj = SimSiam()
    p = torch.randn(9, 8, generator=torch_generator(1, "ss"))
    loss, terms, _ = obj(p=p, extra=torch.nn.Identity())
    assert loss.item() == pytest.approx(simsiam_loss(p, p, 3).item())
    with pytest.raises(ValueError, match="3 stacked views"):
        obj(p=p[:8], extra=torch.nn.Identity())


# ------------------------------------------------------------------------------------------ CD
def test_cd_feature_level_and_entropy_match_loops():
    g = torch_generator(0, "cd")
    b, k, tau = 5, 4, 1.0
    fa, fb = torch.rand(b, k, generator=g), torch.rand(b, k, generator=g)
    rows = [fa[:, j] for j in range(k)] + [fb[:, j] for j in range(k)]
    rows = [r / r.norm() for r in rows]
    ref = 0.0
    for r in range(2 * k):
        tgt = (r + k) % (2 * k)
        logits = [float(torch.dot(rows[r], rows[c])) / tau for c in range(2 * k) if c != r]
        pos = float(torch.dot(rows[r], rows[tgt])) / tau
        ref += -(pos - math.log(sum(math.exp(x) for x in logits)))
    assert feature_nce(fa, fb, tau).item() == pytest.approx(ref / (2 * k), rel=1e-5)
    f = torch.cat([fa, fb])
    ent = sum(-(x * math.log(x) + (1 - x) * math.log(1 - x)) / math.log(2) for x in f.flatten().tolist()) / f.numel()
    assert normalised_entropy(f).item() == pytest.approx(ent, rel=1e-5)
    assert normalised_entropy(torch.full((3, 2), 0.5)).item() == pytest.approx(1.0)   # its maximum
    perm = torch.tensor([4, 2, 0, 1, 3])
    assert feature_nce(fa[perm], fb[perm], tau).item() == pytest.approx(feature_nce(fa, fb, tau).item(), rel=1e-6)


def test_cd_objective_is_instance_plus_feature_minus_entropy():
    from types import SimpleNamespace
    from pharl_lib.learning.baselines.cd import ContrastiveDisentangling
    z, p, traj, label, window, bank = _batch()
    obj = ContrastiveDisentangling(n_heads=6)
    head = torch.nn.Sequential(torch.nn.Linear(p.shape[1], 6), torch.nn.Sigmoid())
    tcfg, spec = SimpleNamespace(tau=0.2), SimpleNamespace(form="sum")
    total, terms, stats = obj(z=z, p=p, traj=traj, label=label, window=window, bank=bank, tcfg=tcfg, spec=spec,
                              extra=head)
    inst = motion_loss(z, traj, label, window, bank, 0.2, mask=False).loss
    b = len(p) // 2
    f = head(p)
    part = ref_partner(traj[:b], window[:b])
    want = inst + feature_nce(f[:b], f[b:][part], 1.0) - normalised_entropy(f)
    assert total.item() == pytest.approx(want.item(), rel=1e-6)
    assert terms["instance"].item() == pytest.approx(inst.item())
    perm = torch.tensor([1, 0, 5, 3, 2, 4])
    zp, pp, tp, lp, wp = _perm_two_views(perm, z, p, traj, label, window)
    total_p = obj(z=zp, p=pp, traj=tp, label=lp, window=wp, bank=bank, tcfg=tcfg, spec=spec, extra=head)[0]
    assert total_p.item() == pytest.approx(total.item(), rel=1e-5)


# ----------------------------------------------------------------------------------------- MGC
def ref_local_global(q, z, traj, window, bank, tau):
    cols = _cols(z, traj, window, bank)
    valid = [c for c in cols if c[3]]
    trajs = sorted({c[1] for c in valid})
    losses, skipped = [], 0
    for i in range(len(q)):
        own = [c[0] for c in cols if _in_a(i, c, window) and c[1] == int(traj[i]) and c[2] != int(window[i])]
        if not own:
            skipped += 1
            continue
        g_own = sum(own)
        pos = float(torch.dot(q[i], g_own / g_own.norm())) / tau
        den = math.exp(pos)
        for t in trajs:
            if t == int(traj[i]):
                continue
            gt = sum(c[0] for c in valid if c[1] == t)
            den += math.exp(float(torch.dot(q[i], gt / gt.norm())) / tau)
        losses.append(-(pos - math.log(den)))
    return sum(losses) / len(losses), skipped


def test_mgc_local_global_matches_loop_and_excludes_own_window():
    z, p, traj, label, window, bank = _batch()
    q = F.normalize(p, dim=1)
    out = local_global_loss(q, z, traj, label, window, bank, 0.2)
    ref, skipped = ref_local_global(q, z, traj, window, bank, 0.2)
    assert out.loss.item() == pytest.approx(ref, rel=1e-5)
    # window 30 (trajectory 2) has no other window anywhere: both of its views are skipped
    assert out.n_skipped == skipped == 2
    no_bank = local_global_loss(q, z, traj, label, window, None, 0.2)
    assert no_bank.loss.item() == pytest.approx(ref_local_global(q, z, traj, window, None, 0.2)[0], rel=1e-5)
    perm = torch.tensor([5, 3, 1, 0, 2, 4])
    qp, zp, tp, lp, wp = _perm_two_views(perm, q, z, traj, label, window)
    assert local_global_loss(qp, zp, tp, lp, wp, bank, 0.2).loss.item() == pytest.approx(out.loss.item(), rel=1e-5)


def test_mgc_gradient_reaches_only_the_local_side():
    z, p, traj, label, window, bank = _batch()
    zz = z.clone().requires_grad_(True)
    qq = F.normalize(p, dim=1).requires_grad_(True)
    local_global_loss(qq, zz, traj, label, window, bank, 0.2).loss.backward()
    assert zz.grad is None and qq.grad.abs().sum() > 0


# ------------------------------------------------------------------------ permutation: HNM base
def test_vanilla_and_hnm_unmixed_are_permutation_invariant():
    z, p, traj, label, window, bank = _batch()
    base = hnm_loss(z, traj, label, window, bank, tau=0.2, n_hard=4, s=0, s_prime=0)[0].loss
    perm = torch.tensor([2, 4, 0, 5, 1, 3])
    zp, tp, lp, wp = _perm_two_views(perm, z, traj, label, window)
    assert hnm_loss(zp, tp, lp, wp, bank, tau=0.2, n_hard=4, s=0, s_prime=0)[0].loss.item() == pytest.approx(
        base.item(), rel=1e-6)


# ------------------------------------------------------------------------- temporal-phase view
def test_phase_buckets_and_partners():
    starts = [0.0, 0.5, 1.0, 1.5, 2.0, 2.5, 3.0, 0.0]
    w = pd.DataFrame({"traj_id": ["a"] * 7 + ["b"], "start_s": starts, "end_s": [s + 1.0 for s in starts]})
    ph = phase_buckets(w)
    # trajectory a spans 0-4 s: centres 0.5..3.5 s -> u = 0.125..0.875
    assert ph.tolist() == [0, 0, 1, 1, 1, 2, 2, 1]
    traj = pd.factorize(w.traj_id)[0]
    rows = w.index.to_numpy()
    table = phase_partners(rows, traj, ph, rng(0, "t"))
    for r in rows:
        t = table[r]
        assert traj[t] == traj[r] and ph[t] == ph[r]
        assert t != r or ((traj == traj[r]) & (ph == ph[r])).sum() == 1
    assert table[7] == 7                                                   # alone in its trajectory
    assert (table == phase_partners(rows, traj, ph, rng(0, "t"))).all()    # a pure function of the seed
    part = phase_partners(rows[:4], traj, ph, rng(0, "t"))                 # restricted to a split's rows
    assert set(part[:4]) <= set(range(4)) and (part[4:] == -1).all()
    with pytest.raises(ValueError, match="start_s"):
        phase_buckets(w.drop(columns="start_s"))
