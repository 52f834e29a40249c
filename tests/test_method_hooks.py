"""The trainer's method hooks: a momentum (EMA) key encoder, a method's own head, pinned train settings
(``pharl-paper``) and Barlow Twins' own D / B / lambda; the methods that use none of them keep their keys."""
import dataclasses
import json

import numpy as np
import pandas as pd
import pytest
import torch

from pharl_lib import pipeline
from pharl_lib.config import ConfigError, hashed_fields, load_config
from pharl_lib.learning.bank import MemoryBank
from pharl_lib.learning.distributed import Placement
from pharl_lib.learning.inference import embed_clips, load_encoder
from pharl_lib.learning.methods import ADDED_FIELDS, METHODS, get_method
from pharl_lib.learning.model import PHARLEncoder
from pharl_lib.learning.run_data import prepare_data
from pharl_lib.learning.sampler import TrajectoryBatchSampler
from pharl_lib.learning.step import ema_update, make_views, momentum_copy, momentum_keys, train_step
from pharl_lib.learning.train import make_optimizer, method_config, method_view, physics_chance_replay, train_run
from pharl_lib.learning.views import ViewConfig
from pharl_lib.seeding import rng, torch_generator

pytestmark = pytest.mark.usefixtures("restore_torch_globals")   # tests/conftest.py
NEW_TRAIN_FIELDS = ("bt_dim", "bt_batch_size", "bt_lambda", "spec_key")


def _cfg(profile="smoke", **train):
    t = {"width_mult": 0.125, "embed_dim": 16, "epochs": 2, "batch_size": 8, "bank_size": 24, "warmup_epochs": 1,
         "num_threads": 1, "seeds": [0]}
    t.update(train)
    return load_config(profile, {"windows": {"fps": 2.0}, "clips": {"width": 16, "height": 16}, "train": t})


def _data(n_traj=6, per=4):
    g = rng(0, "hooks-test")
    n = n_traj * per
    clips = g.integers(0, 256, size=(n, 2, 16, 16, 3), dtype=np.uint8)
    tid = np.repeat(np.arange(n_traj), per)
    label = np.zeros(n, np.int64)
    label[[1, 5, 9, 21]] = 2
    label[[2, 6, 13, 22]] = 1
    start = np.tile(np.arange(per) * 0.5, n_traj)
    windows = pd.DataFrame({"window_id": [f"w{i:04d}" for i in range(n)], "traj_id": [f"t{t}" for t in tid],
                            "split": np.where(tid < n_traj - 2, "train", "val"), "start_s": start,
                            "end_s": start + 1.0, "union": label})
    return clips, windows


# ------------------------------------------------------------------------------- momentum encoder
def test_ema_update_is_the_formula_and_leaves_buffers_alone():
    torch.manual_seed(0)
    online, key = PHARLEncoder(0.125, 8), momentum_copy(PHARLEncoder(0.125, 8))
    assert not any(p.requires_grad for p in key.parameters())
    before = [p.detach().clone() for p in key.parameters()]
    buffers = [b.clone() for b in key.buffers()]
    ema_update(key, online, 0.9)
    for k0, k1, q in zip(before, key.parameters(), online.parameters()):
        torch.testing.assert_close(k1, 0.9 * k0 + 0.1 * q.detach(), rtol=0, atol=1e-7)
    assert all(torch.equal(a, b) for a, b in zip(buffers, key.buffers()))
    copy = momentum_copy(online)
    assert all(torch.equal(a, b) for a, b in zip(copy.state_dict().values(), online.state_dict().values()))


def test_a_step_with_a_key_encoder_enqueues_its_keys_and_moves_it_towards_the_encoder():
    cfg = _cfg()
    spec = get_method("hnm")
    clips, windows = _data()
    data = prepare_data(cfg, clips, windows, spec)
    torch.manual_seed(0)
    model = PHARLEncoder(cfg.train.width_mult, cfg.train.embed_dim)
    key = momentum_copy(model)
    with torch.no_grad():                                                  # a key encoder that has drifted
        for p in key.parameters():
            p.add_(0.01 * torch.randn_like(p))
    opt = make_optimizer(model, cfg.train)
    bank = MemoryBank(cfg.train.bank_size, cfg.train.embed_dim)
    rows = data.train_rows[:8]
    views = make_views(clips, rows, torch_generator(0, "hooks"), ViewConfig())
    k0 = [p.detach().clone() for p in key.parameters()]
    want_keys = momentum_keys(key, views, len(rows), Placement())          # (16, D) what the bank must hold
    train_step(model, opt, bank, views, rows, data, spec, cfg.train, 1.0, place=Placement(), epoch=1,
               key_model=key)
    torch.testing.assert_close(bank.emb[:16], want_keys)
    m = spec.momentum
    for a, b, q in zip(k0, key.parameters(), model.parameters()):
        torch.testing.assert_close(b, m * a + (1 - m) * q.detach(), rtol=0, atol=1e-7)
    # without a key encoder the bank holds the online embeddings, as before
    plain = MemoryBank(cfg.train.bank_size, cfg.train.embed_dim)
    z = train_step(model, opt, plain, views, rows, data, get_method("vanilla"), cfg.train, 1.0, place=Placement())[3]
    torch.testing.assert_close(plain.emb[:16], z.detach())


def test_hnm_run_keeps_its_key_encoder_and_chooses_a_mixing_epoch(tmp_path):
    cfg = _cfg(epochs=3, checkpoint="min_val_loss")
    clips, windows = _data()
    res = train_run(cfg, clips, windows, "hnm", 0, tmp_path / "run", progress=False)
    start = get_method("hnm").objective.start_epoch(3)
    assert start == 1 and res["best_epoch"] >= start
    mixing = [r["mixing"] > 0 for r in res["history"]]
    assert mixing == [False, True, True]
    ck = torch.load(tmp_path / "run" / "checkpoint.pt", weights_only=True)
    assert set(ck["key_model"]) == set(ck["model"])
    assert not any(torch.equal(ck["key_model"][k], ck["model"][k]) for k in ck["model"] if k.endswith("weight"))
    best = torch.load(tmp_path / "run" / "best.pt", weights_only=True)
    assert "key_model" not in best and "head" not in best and best["epoch"] == res["best_epoch"]


# ------------------------------------------------------------------------------------- own heads
@pytest.mark.parametrize("method", ["simsiam", "bt"])
def test_a_method_with_its_own_head_trains_it_and_inference_rebuilds_it(tmp_path, method):
    cfg = _cfg(epochs=1)
    clips, windows = _data()
    res = train_run(cfg, clips, windows, method, 0, tmp_path / "run", progress=False)
    best = torch.load(tmp_path / "run" / res["best"], weights_only=True)
    assert best["head"] == get_method(method).head
    assert any(k.startswith("head.") and "running_mean" in k for k in best["model"])   # a BN projector
    model = load_encoder(tmp_path / "run" / res["best"])
    z = embed_clips(model, clips)
    assert z.shape == (len(clips), 16)
    np.testing.assert_allclose(np.linalg.norm(z, axis=1), 1.0, atol=1e-5)


def test_barlow_twins_settings_reach_its_run_only(tmp_path):
    cfg = _cfg(epochs=1, bt_dim=24, bt_batch_size=4, bt_lambda=0.01)
    bt, vanilla = get_method("bt"), get_method("vanilla")
    eff = method_config(cfg, bt).train
    assert (eff.embed_dim, eff.batch_size, eff.bt_lambda) == (24, 4, 0.01)
    assert method_config(cfg, vanilla) is cfg                              # nothing to change for another method
    clips, windows = _data()
    res = train_run(cfg, clips, windows, "bt", 0, tmp_path / "run", progress=False)
    data = prepare_data(cfg, clips, windows, bt)
    steps = {b: len(TrajectoryBatchSampler(data.train_rows, data.traj[data.train_rows], data.label[data.train_rows],
                                           batch_size=b, seed=0)) for b in (4, 8)}
    assert res["history"][0]["step"] == steps[4] != steps[8]               # the sampler drew batches of B = 4
    model = load_encoder(tmp_path / "run" / "final.pt")
    assert embed_clips(model, clips).shape == (len(clips), 24)             # D: the projector's output
    # the fields key bt alone; a value equal to what it was derived from keys nothing new
    base = _cfg(epochs=1)
    for m in METHODS:
        moved = pipeline.run_dir(base, m, 0) != pipeline.run_dir(cfg, m, 0)
        assert moved == (m == "bt"), m
    same = _cfg(epochs=1, bt_dim=16, bt_batch_size=8)
    assert pipeline.run_dir(base, "bt", 0) == pipeline.run_dir(same, "bt", 0)
    for bad, field in (({"bt_dim": -1}, "train.bt_dim"), ({"bt_batch_size": 2}, "train.bt_batch_size"),
                       ({"bt_lambda": -0.1}, "train.bt_lambda")):
        with pytest.raises(ConfigError, match=field):
            load_config("smoke", {"train": bad})


# ------------------------------------------------------------------------------ pharl-paper
def test_pharl_paper_trains_the_papers_physics_settings_whatever_the_profile(tmp_path, monkeypatch):
    monkeypatch.delenv("PHARL_PROFILE", raising=False)
    paper_spec, cpu_variant = get_method("pharl-paper"), get_method("pharl")
    cpu, paper = load_config("cpu"), load_config("paper")
    t = method_config(cpu, paper_spec).train
    assert (t.phys_anchors, t.lambda_phys, t.tau_p, t.warmup_epochs) == ("contact", 1.0, 0.2, 1)
    assert (cpu.train.phys_anchors, cpu.train.lambda_phys, cpu.train.tau_p, cpu.train.warmup_epochs) == (
        "all", 25.0, 0.1, 0)                                               # the cpu variant, as `pharl` trains it
    assert method_config(cpu, cpu_variant) is cpu
    assert method_config(paper, paper_spec).train.warmup_epochs == 10      # 10 % of the paper profile's 100 epochs
    assert method_config(load_config("cpu", {"train": {"epochs": 6}}), paper_spec).train.warmup_epochs == 1
    # the rest of the profile (schedule, lr, checkpoint rule) is the profile's
    assert (t.lr, t.lr_schedule, t.checkpoint, t.epochs) == (cpu.train.lr, "cosine", "last_epoch", 2)
    assert pipeline.run_dir(cpu, "pharl-paper", 0).parent.parent != pipeline.run_dir(cpu, "pharl", 0).parent.parent
    # its training sees them: recorded in run.json, and the physics weight warms up over the first epoch
    cfg = _cfg("cpu", epochs=2)
    clips, windows = _data()
    res = train_run(cfg, clips, windows, "pharl-paper", 0, tmp_path / "run", progress=False)
    stored = json.loads((tmp_path / "run" / "run.json").read_text())["config"]["train"]
    assert (stored["phys_anchors"], stored["lambda_phys"], stored["tau_p"], stored["warmup_epochs"]) == (
        "contact", 1.0, 0.2, 1)
    lam = [r["lambda_phys"] for r in res["history"]]
    assert 0 < lam[0] < 1.0 and lam[1] == 1.0
    replay = physics_chance_replay(cfg, windows, "pharl-paper", 0)          # with its contact anchors too
    assert [r["physics_chance"] for r in replay] == pytest.approx([r["physics_chance"] for r in res["history"]])
    assert replay != physics_chance_replay(cfg, windows, "pharl", 0)        # the cpu variant: every anchor


# ------------------------------------------------------------------------------------ no re-key
def test_the_methods_without_hooks_keep_their_keys():
    cfg = load_config("cpu")
    assert not set(NEW_TRAIN_FIELDS) & set(hashed_fields(dataclasses.asdict(cfg.train)))
    assert len({hash(s) for s in METHODS.values()}) == len(METHODS)          # specs stay hashable
    hooked = {m for m, s in METHODS.items() if s.uses_hooks}
    assert hooked == {"pharl-paper", "hnm", "bt", "simsiam"}
    for name, spec in METHODS.items():
        view = method_view(cfg, spec).train
        assert (view.spec_key != "") == (name in hooked), name
        assert bool(set(ADDED_FIELDS) & set(spec.describe())) == (name in hooked), name
    # a spec_key given by hand is replaced: it is not a setting
    given = load_config("cpu", {"train": {"spec_key": "abc"}})
    assert pipeline.run_dir(given, "vanilla", 0) == pipeline.run_dir(cfg, "vanilla", 0)
