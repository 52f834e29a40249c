"""Objectives (paper Eq. 1, 4-7, variance term) against plainly written loop references."""
import math

import pytest
import torch

from pharl_lib.learning.objectives import (Candidates, build_relations, lambda_phys_at, motion_loss, pharl_objective,
                                           physics_chance, physics_loss, variance_loss)
from pharl_lib.seeding import torch_generator

CONTACT = (1, 2)


# ------------------------------------------------------------------ slow references (plain loops)
def _columns(z, traj, label, window, bank):
    """List of candidate dicts: batch entries then bank slots (valid or not)."""
    cols = [dict(emb=z[k], traj=int(traj[k]), label=int(label[k]), window=int(window[k]), valid=True, batch=k)
            for k in range(len(z))]
    if bank is not None:
        for k in range(len(bank.traj)):
            cols.append(dict(emb=bank.emb[k], traj=int(bank.traj[k]), label=int(bank.label[k]),
                             window=int(bank.window[k]), valid=bool(bank.valid[k]), batch=None))
    return cols


def _in_A(i, c, window):
    """Candidate set A_i: not self, valid, not a bank copy of the anchor's own window."""
    if not c["valid"]:
        return False
    if c["batch"] is not None:
        return c["batch"] != i
    return c["window"] != int(window[i])


def ref_motion(z, traj, label, window, bank, tau, mask):
    cols = _columns(z, traj, label, window, bank)
    losses, skipped = [], 0
    for i in range(len(z)):
        num, den = 0.0, 0.0
        n_pos = 0
        for c in cols:
            if not _in_A(i, c, window):
                continue
            e = math.exp(float(torch.dot(z[i], c["emb"])) / tau)
            same = c["traj"] == int(traj[i])
            masked = mask and int(label[i]) in CONTACT and c["label"] in CONTACT and not same
            if same:
                num += e
                n_pos += 1
            if not masked:
                den += e
        if n_pos == 0:
            skipped += 1
            continue
        losses.append(-math.log(num / den))
    return (sum(losses) / len(losses) if losses else 0.0), skipped


def ref_physics(z, traj, label, window, bank, tau_p, binary):
    cols = _columns(z, traj, label, window, bank)
    losses, skipped = [], 0
    for i in range(len(z)):
        yi = int(label[i])
        if yi not in CONTACT:
            continue
        num, den, n_pos = 0.0, 0.0, 0
        for c in cols:
            if not _in_A(i, c, window) or c["traj"] == int(traj[i]):
                continue
            e = math.exp(float(torch.dot(z[i], c["emb"])) / tau_p)
            den += e
            same_class = (c["label"] in CONTACT) if binary else (c["label"] == yi)
            if same_class:
                num += e
                n_pos += 1
        if n_pos == 0:
            skipped += 1
            continue
        losses.append(-math.log(num / den))
    return (sum(losses) / len(losses) if losses else 0.0), skipped


def ref_variance(x, gamma=1.0, eps=1e-4):
    n, d = x.shape
    total = 0.0
    for j in range(d):
        col = [float(x[b, j]) for b in range(n)]
        mean = sum(col) / n
        var = sum((v - mean) ** 2 for v in col) / (n - 1)
        total += max(0.0, gamma - math.sqrt(var + eps))
    return total / d


# ------------------------------------------------------------------------------------ fixtures
def _batch(seed, m=12, d=8, n_traj=4, k=10, with_bank=True):
    g = torch_generator(seed, "obj-test")
    z = torch.nn.functional.normalize(torch.randn(m, d, generator=g, dtype=torch.float64), dim=1)
    traj = torch.randint(0, n_traj, (m,), generator=g)
    label = torch.randint(-1, 3, (m,), generator=g)
    window = torch.arange(m) // 2                      # two views per window
    bank = None
    if with_bank:
        emb = torch.nn.functional.normalize(torch.randn(k, d, generator=g, dtype=torch.float64), dim=1)
        btraj = torch.randint(0, n_traj + 2, (k,), generator=g)
        blab = torch.randint(0, 3, (k,), generator=g)
        bwin = torch.randint(0, m // 2 + 3, (k,), generator=g)   # some stale copies of batch windows
        valid = torch.rand(k, generator=g) < 0.7
        btraj[~valid] = -1
        bank = Candidates(emb, btraj, blab, bwin, valid)
    return z, traj, label, window, bank


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("mask", [True, False])
@pytest.mark.parametrize("with_bank", [True, False])
def test_motion_matches_reference(seed, mask, with_bank):
    z, traj, label, window, bank = _batch(seed, with_bank=with_bank)
    out = motion_loss(z, traj, label, window, bank, tau=0.2, mask=mask)
    ref, skipped = ref_motion(z, traj, label, window, bank, 0.2, mask)
    assert float(out.loss) == pytest.approx(ref, rel=1e-9, abs=1e-9)
    assert out.n_skipped == skipped


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("binary", [False, True])
@pytest.mark.parametrize("with_bank", [True, False])
def test_physics_matches_reference(seed, binary, with_bank):
    z, traj, label, window, bank = _batch(seed, with_bank=with_bank)
    out = physics_loss(z, traj, label, window, bank, tau_p=0.3, binary=binary)
    ref, skipped = ref_physics(z, traj, label, window, bank, 0.3, binary)
    assert float(out.loss) == pytest.approx(ref, rel=1e-9, abs=1e-9)
    assert out.n_skipped == skipped


def test_mask_semantics_small_case():
    # anchors: 0,1 traj A (Head), 2,3 traj B (Trunk), 4,5 traj C (Supported)
    traj = torch.tensor([0, 0, 1, 1, 2, 2])
    label = torch.tensor([2, 2, 1, 1, 0, 0])
    window = torch.tensor([0, 0, 1, 1, 2, 2])
    rel = build_relations(traj, label, window)
    # the contact anchor 0 does not see traj B's contact windows in its denominator ...
    assert rel.contact_mask[0].tolist() == [False, False, True, True, False, False]
    # ... a Supported anchor masks nothing
    assert not rel.contact_mask[4].any()
    assert rel.pos_traj[0].tolist() == [False, True, False, False, False, False]
    # exact class: Head anchor has no Head partner in another trajectory; binary grouping gives Trunk
    assert not rel.pos_phys[0].any()
    binary = build_relations(traj, label, window, binary=True)
    assert binary.pos_phys[0].tolist() == [False, False, True, True, False, False]
    assert rel.cross[0].tolist() == [False, False, True, True, True, True]


def test_empty_positive_sets_are_skipped_and_counted():
    z = torch.nn.functional.normalize(torch.randn(4, 5, generator=torch_generator(0, "e")), dim=1)
    traj = torch.tensor([0, 1, 2, 3])          # single view each: no trajectory positives at all
    label = torch.tensor([2, 1, 0, 0])         # Head and Trunk anchors without exact-class partners
    window = torch.arange(4)
    m = motion_loss(z, traj, label, window)
    p = physics_loss(z, traj, label, window)
    assert (m.n_used, m.n_skipped) == (0, 4) and float(m.loss) == 0.0
    assert (p.n_used, p.n_skipped) == (0, 2) and float(p.loss) == 0.0
    # the zero losses stay differentiable (no NaN gradients)
    zz = z.clone().requires_grad_(True)
    motion_loss(zz, traj, label, window).loss.backward()
    assert torch.isfinite(zz.grad).all()


def test_gradients_finite_and_bank_detached():
    z, traj, label, window, bank = _batch(3)
    z = z.float().requires_grad_(True)
    bank.emb = bank.emb.float().requires_grad_(True)
    total, terms, stats = pharl_objective(z, z * 3.0, traj, label, window, bank, tau=0.2, tau_p=0.2, mask=True,
                                          physics=True, binary=False, var=True, lambda_phys=1.0, lambda_var=1.0)
    total.backward()
    assert torch.isfinite(z.grad).all()
    assert bank.emb.grad is None                # bank columns carry no gradient
    assert set(terms) == {"motion", "physics", "var"} and stats["used_motion"] > 0


def test_variance_matches_reference_and_pitfall():
    x = torch.randn(9, 6, generator=torch_generator(1, "v"), dtype=torch.float64) * 0.5
    assert float(variance_loss(x)) == pytest.approx(ref_variance(x), rel=1e-9)
    # on unit-norm vectors the per-dimension std is <= 1/sqrt(D)-ish: gamma=1 never switches off
    z = torch.nn.functional.normalize(torch.randn(256, 64, generator=torch_generator(2, "v")), dim=1)
    assert float(variance_loss(z)) > 0.8
    # well-spread pre-normalisation projections satisfy it
    assert float(variance_loss(torch.randn(256, 64, generator=torch_generator(3, "v")) * 3)) < 0.01


def test_lambda_phys_warmup():
    assert lambda_phys_at(0, 10, 2.0, 2) == 0.0
    assert lambda_phys_at(10, 10, 2.0, 2) == pytest.approx(1.0)
    assert lambda_phys_at(20, 10, 2.0, 2) == 2.0 and lambda_phys_at(99, 10, 2.0, 2) == 2.0
    assert lambda_phys_at(0, 10, 2.0, 0) == 2.0


def test_out_form_against_reference():
    z, traj, label, window, _ = _batch(4, with_bank=False)
    out = motion_loss(z, traj, label, window, None, tau=0.2, mask=False, form="out")
    per = []
    for i in range(len(z)):
        pos = [k for k in range(len(z)) if k != i and traj[k] == traj[i]]
        if not pos:
            continue
        den = sum(math.exp(float(z[i] @ z[k]) / 0.2) for k in range(len(z)) if k != i)
        per.append(-sum(float(z[i] @ z[p]) / 0.2 - math.log(den) for p in pos) / len(pos))
    assert float(out.loss) == pytest.approx(sum(per) / len(per), rel=1e-9)


def test_variance_on_rescaled_sphere_option():
    from pharl_lib.learning.objectives import pharl_objective as po
    g = torch_generator(5, "vz")
    d = 32
    z_iso = torch.nn.functional.normalize(torch.randn(512, d, generator=g), dim=1)
    noise = 0.01 * torch.randn(512, d, generator=g)
    z_col = torch.nn.functional.normalize(torch.randn(1, d, generator=g) + noise, dim=1)
    traj, label, window = torch.arange(512) // 4, torch.zeros(512, dtype=torch.long), torch.arange(512) // 2
    kw = dict(tau=0.2, tau_p=0.2, mask=True, physics=False, binary=False, var=True, lambda_phys=0.0, lambda_var=1.0)
    v_iso = float(po(z_iso, z_iso, traj, label, window, None, var_on="z", **kw)[1]["var"])
    v_col = float(po(z_col, z_col, traj, label, window, None, var_on="z", **kw)[1]["var"])
    assert v_iso < 0.1 and v_col > 0.8
    with pytest.raises(ValueError):
        po(z_iso, z_iso, traj, label, window, None, var_on="q", **kw)


def test_physics_chance_is_the_hand_computed_value():
    """Six anchors of three trajectories and a bank (a Head slot, a Supported slot, an empty slot and a stale
    copy of anchor 0's window), by hand: Head anchor 0 has Q = 4 batch + 2 bank (the stale copy is out),
    P = {anchor 2, Head slot}: log(6/2); Head anchor 2: Q = 4 + 3, P = {0, Head slot, the copy}: log(7/3);
    Trunk anchors 3 and 4: Q = 7, P = 1: log 7 each. Mean = (log 3 + log 7/3 + 2 log 7) / 4 = 3/4 log 7."""
    traj, label = torch.tensor([0, 0, 1, 1, 2, 2]), torch.tensor([2, 0, 2, 1, 1, 0])
    window = torch.arange(6)
    bank = Candidates(torch.nn.functional.normalize(torch.randn(4, 3, generator=torch_generator(0, "c")), dim=1),
                      traj=torch.tensor([3, 3, -1, 5]), label=torch.tensor([2, 0, -1, 2]),
                      window=torch.tensor([10, 11, -1, 0]), valid=torch.tensor([True, True, False, True]))
    out = physics_chance(traj, label, window, bank)
    assert (out.n_used, out.n_skipped) == (4, 0)
    assert float(out.loss) == pytest.approx(0.75 * math.log(7), rel=1e-6)
    assert float(physics_chance(traj, label, window, bank, form="out").loss) == pytest.approx(
        (math.log(6) + 3 * math.log(7)) / 4, rel=1e-6)
    binary = physics_chance(traj, label, window, bank, binary=True)   # P: every contact window of another trajectory
    assert float(binary.loss) == pytest.approx((math.log(6 / 4) + 2 * math.log(7 / 4) + math.log(7 / 5)) / 4, rel=1e-6)
    # it is L_physics of an embedding without information (every similarity equal), at any temperature
    z = torch.ones(6, 3) / math.sqrt(3)
    flat = Candidates(torch.ones(4, 3) / math.sqrt(3), bank.traj, bank.label, bank.window, bank.valid)
    for tau_p in (0.05, 0.2, 1.0):
        assert float(physics_loss(z, traj, label, window, flat, tau_p=tau_p).loss) == pytest.approx(
            float(out.loss), rel=1e-5)
    # and a lower bound, on average, for embeddings that ignore the class (Jensen): classes shuffled
    g = torch_generator(0, "shuffle")
    zr = torch.nn.functional.normalize(torch.randn(6, 3, generator=g), dim=1)
    vals, chances = [], []
    for _ in range(200):
        lab = label[torch.randperm(6, generator=g)]
        blab = bank.label.clone()
        blab[bank.valid] = blab[bank.valid][torch.randperm(3, generator=g)]
        b = Candidates(bank.emb, bank.traj, blab, bank.window, bank.valid)
        p = physics_loss(zr, traj, lab, window, b)
        if p.n_used:
            vals.append(float(p.loss))
            chances.append(float(physics_chance(traj, lab, window, b).loss))
    assert sum(vals) / len(vals) >= sum(chances) / len(chances) - 1e-6
    # no anchor with a positive: 0 and nothing used, as the loss
    none = physics_chance(torch.tensor([0, 1]), torch.tensor([2, 1]), torch.tensor([0, 1]))
    assert (none.n_used, none.n_skipped, float(none.loss)) == (0, 2, 0.0)
