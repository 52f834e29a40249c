"""The training levers of the learning study: lr schedule, time-limited trajectory positives, the physics
term's form, and the config refusing values outside their range."""
import math

import numpy as np
import pandas as pd
import pytest
import torch

from pharl_lib.config import ConfigError, load_config
from pharl_lib.learning.methods import get_method
from pharl_lib.learning.objectives import (Candidates, build_relations, pharl_objective, physics_chance,
                                           physics_loss)
from pharl_lib.learning.train import lr_at, method_view, run_hash, train_run
from pharl_lib.seeding import rng

pytestmark = pytest.mark.usefixtures("restore_torch_globals")   # tests/conftest.py


def _tcfg(**kw):
    return load_config("smoke", {"train": kw}).train


def test_lr_constant_is_the_base_lr_and_warm_up_is_linear():
    t = _tcfg(lr=1e-3)
    assert [lr_at(s, 100, t) for s in (0, 50, 99)] == [1e-3] * 3
    t = _tcfg(lr=1e-3, lr_warmup_frac=0.1)
    assert lr_at(0, 100, t) == pytest.approx(1e-4) and lr_at(9, 100, t) == pytest.approx(1e-3)
    assert lr_at(50, 100, t) == 1e-3


def test_lr_cosine_matches_the_formula_and_decays_to_zero():
    t = _tcfg(lr=2e-3, lr_schedule="cosine", lr_warmup_frac=0.2)
    total, warm = 50, 10
    lrs = [lr_at(s, total, t) for s in range(total)]
    for s in range(warm, total):   # plain reference
        assert lrs[s] == pytest.approx(2e-3 * 0.5 * (1 + math.cos(math.pi * (s - warm) / (total - warm))))
    assert max(lrs) == pytest.approx(2e-3) and np.argmax(lrs) in (warm - 1, warm)
    assert all(a >= b for a, b in zip(lrs[warm:], lrs[warm + 1:])) and lrs[-1] < 0.01 * 2e-3


def _meta(n_traj=3, per=5, bank=6, seed=0):
    g = rng(seed, "lever-test")
    m = n_traj * per
    traj = torch.arange(n_traj).repeat_interleave(per)
    window = torch.arange(m)
    label = torch.from_numpy(g.integers(-1, 3, m))
    times = torch.from_numpy(np.tile(np.arange(per) * 0.5, n_traj + 2))                   # (R,) rows' start times
    bw = torch.from_numpy(g.integers(0, m + 2 * per, bank))
    bw[0] = -1                                                                             # an empty slot
    bk = Candidates(torch.nn.functional.normalize(torch.randn(bank, 4), dim=1),
                    torch.where(bw >= 0, bw // per, -1), torch.from_numpy(g.integers(-1, 3, bank)), bw, bw >= 0)
    return traj, label, window, times, bk


@pytest.mark.parametrize("dt", [0.0, 0.5, 1.0])
def test_time_limited_positives_match_a_plain_loop(dt):
    traj, label, window, times, bank = _meta()
    rel = build_relations(traj, label, window, bank, times=times, dt_pos=dt)
    full = build_relations(traj, label, window, bank)
    c_traj = torch.cat([traj, bank.traj]).tolist()
    c_win = torch.cat([window, bank.window]).tolist()
    for i in range(len(traj)):
        for k in range(len(c_traj)):
            expect = bool(full.cand[i, k]) and c_traj[k] == int(traj[i])
            if dt > 0 and expect:
                expect = abs(float(times[window[i]]) - float(times[c_win[k]])) <= dt + 1e-6
            assert bool(rel.pos_traj[i, k]) == expect, (i, k)
    # the trajectory's far windows stay candidates (negatives); nothing else changes
    assert torch.equal(rel.cand, full.cand) and torch.equal(rel.pos_phys, full.pos_phys)
    assert torch.equal(rel.contact_mask, full.contact_mask)
    if dt == 0:
        assert torch.equal(rel.pos_traj, full.pos_traj)
    else:
        assert rel.pos_traj.sum() < full.pos_traj.sum()


def test_time_limited_positives_need_times():
    traj, label, window, _, bank = _meta()
    with pytest.raises(ValueError, match="times"):
        build_relations(traj, label, window, bank, dt_pos=1.0)


def test_phys_form_changes_only_the_physics_term():
    traj, label, window, _, bank = _meta()
    z = torch.nn.functional.normalize(torch.randn(len(traj), 4), dim=1)
    kw = dict(tau=0.2, tau_p=0.2, mask=True, physics=True, binary=False, var=False, lambda_phys=1.0,
              lambda_var=1.0)
    _, sum_terms, _ = pharl_objective(z, z, traj, label, window, bank, **kw)
    _, out_terms, _ = pharl_objective(z, z, traj, label, window, bank, phys_form="out", **kw)
    assert torch.equal(sum_terms["motion"], out_terms["motion"])
    ref = physics_loss(z, traj, label, window, bank, tau_p=0.2, form="out").loss
    assert torch.allclose(out_terms["physics"], ref) and not torch.allclose(out_terms["physics"],
                                                                            sum_terms["physics"])


@pytest.mark.parametrize("binary", [False, True])
def test_physics_anchors_all_match_a_plain_loop(binary):
    traj, label, window, _, bank = _meta()
    rel = build_relations(traj, label, window, bank, binary=binary, anchors="all")
    lit = build_relations(traj, label, window, bank, binary=binary)
    c_traj, c_lab = torch.cat([traj, bank.traj]).tolist(), torch.cat([label, bank.label]).tolist()
    group = (lambda y: y in (1, 2)) if binary else (lambda y: y)
    for i in range(len(traj)):
        a = int(label[i])
        assert bool(rel.phys_anchor[i]) == (a >= 0) and bool(lit.phys_anchor[i]) == (a in (1, 2))
        for k in range(len(c_traj)):
            cross = bool(lit.cand[i, k]) and c_traj[k] != int(traj[i])
            expect = cross and a >= 0 and c_lab[k] >= 0 and group(c_lab[k]) == group(a)
            assert bool(rel.pos_phys[i, k]) == expect, (i, k)
            assert bool(lit.pos_phys[i, k]) == (expect and a in (1, 2)), (i, k)
    # the motion term's sets (Eq. 1/4/5) do not move; the paper's contact anchors are a subset
    for name in ("cand", "pos_traj", "contact_mask", "cross"):
        assert torch.equal(getattr(rel, name), getattr(lit, name)), name
    assert (rel.pos_phys | lit.pos_phys).equal(rel.pos_phys) and rel.phys_anchor.sum() > lit.phys_anchor.sum()


def test_physics_anchors_all_reach_the_loss_and_its_chance():
    traj, label, window, _, bank = _meta()
    z = torch.nn.functional.normalize(torch.randn(len(traj), 4), dim=1)
    kw = dict(tau=0.2, tau_p=0.2, mask=True, physics=True, binary=False, var=False, lambda_phys=1.0, lambda_var=1.0)
    _, lit, st_lit = pharl_objective(z, z, traj, label, window, bank, **kw)
    _, all_, st_all = pharl_objective(z, z, traj, label, window, bank, phys_anchors="all", **kw)
    assert torch.equal(lit["motion"], all_["motion"]) and st_all["used_physics"] > st_lit["used_physics"]
    ref = physics_loss(z, traj, label, window, bank, tau_p=0.2, anchors="all")
    assert torch.equal(all_["physics"], ref.loss) and ref.n_used == st_all["used_physics"]
    # the chance value: each used anchor contributes log|Q_i| - log|P_i| over its own sets
    rel = build_relations(traj, label, window, bank, anchors="all")
    used = rel.pos_phys.any(1) & rel.phys_anchor
    per = [math.log(int((rel.cross[i] | rel.pos_phys[i]).sum())) - math.log(int(rel.pos_phys[i].sum()))
           for i in range(len(traj)) if used[i]]
    assert physics_chance(traj, label, window, bank, anchors="all").loss.item() == pytest.approx(np.mean(per))
    with pytest.raises(ValueError, match="anchors"):
        build_relations(traj, label, window, bank, anchors="some")


def test_physics_anchors_key_only_the_methods_with_the_physics_term():
    lit, dev = load_config("smoke"), load_config("smoke", {"train": {"phys_anchors": "all"}})
    assert method_view(dev, get_method("vanilla-var")).train.phys_anchors == "contact"
    assert method_view(dev, get_method("pharl")).train.phys_anchors == "all"
    assert method_view(lit, get_method("pharl")) is lit


@pytest.mark.parametrize("field, value, why", [
    ("lr", 0.0, "must be > 0"), ("lr", -1e-4, "must be > 0"),
    ("traj_pos_dt_s", -0.5, "must be >= 0"),
    ("phys_form", "cosh", "is not one of"), ("lr_schedule", "step", "is not one of"),
    ("phys_anchors", "supported", "is not one of"),
    ("lr_warmup_frac", 1.0, "must be in"), ("warmup_epochs", -1, "must be >= 0"),
    ("lambda_phys", -1.0, "must be >= 0"), ("tau_p", 0.0, "must be > 0"),
])
def test_lever_out_of_range_is_refused_naming_the_field(field, value, why):
    with pytest.raises(ConfigError, match=f"train.{field}.*{why}"):
        load_config("smoke", {"train": {field: value}})


def _tiny(tmp_path, n_traj=8, per=4):
    g = rng(0, "lever-train")
    n = n_traj * per
    np.save(tmp_path / "clips.npy", g.integers(0, 256, size=(n, 2, 16, 16, 3), dtype=np.uint8))
    label = np.zeros(n, np.int64)
    label[[1, 5, 9, 29]], label[[2, 13, 17, 30]] = 2, 1
    windows = pd.DataFrame({"window_id": [f"w{i:04d}" for i in range(n)],
                            "traj_id": np.repeat([f"t{t}" for t in range(n_traj)], per),
                            "split": np.where(np.repeat(np.arange(n_traj), per) < 6, "train", "val"),
                            "start_s": np.tile(np.arange(per) * 0.5, n_traj), "union": label})
    return np.load(tmp_path / "clips.npy", mmap_mode="r"), windows


def test_a_cosine_run_logs_the_decaying_lr_and_time_limited_positives_train(tmp_path):
    clips, windows = _tiny(tmp_path)
    train = {"width_mult": 0.0625, "embed_dim": 16, "epochs": 3, "batch_size": 8, "bank_size": 24,
             "num_threads": 1, "lr": 1e-3, "lr_schedule": "cosine", "traj_pos_dt_s": 0.5}
    cfg = load_config("smoke", {"windows": {"fps": 2.0}, "clips": {"width": 16, "height": 16}, "train": train})
    res = train_run(cfg, clips, windows, "pharl", 0, tmp_path / "run", progress=False)
    lrs = [h["lr"] for h in res["history"]]
    assert lrs[0] > lrs[1] > lrs[2] > 0 and all(np.isfinite(h["loss"]) for h in res["history"])
    # a baseline with its own objective never reads the positives' window: it keys no run of it
    other = load_config("smoke", {"windows": {"fps": 2.0}, "clips": {"width": 16, "height": 16},
                                  "train": {**train, "traj_pos_dt_s": 0.0}})
    hnm = get_method("hnm")
    assert method_view(cfg, hnm).train.traj_pos_dt_s == 0.0
    assert run_hash(cfg, hnm, 0, clips, windows) == run_hash(other, hnm, 0, clips, windows)
    assert run_hash(cfg, get_method("pharl"), 0, clips, windows) != run_hash(other, get_method("pharl"), 0, clips,
                                                                              windows)
