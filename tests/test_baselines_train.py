"""§4.3 baselines in the trainer: one step per method, bad options, the collapse monitor, the phase view."""
import json
import math

import numpy as np
import pandas as pd
import pytest
import torch

from pharl_lib.config import load_config
from pharl_lib.learning.bank import MemoryBank
from pharl_lib.learning.baselines import BASELINES, HNM, BarlowTwins, SimSiam
from pharl_lib.learning.model import PHARLEncoder
from pharl_lib.learning.monitor import DimStd
from pharl_lib.learning.methods import METHODS, MethodSpec, get_method
from pharl_lib.learning.distributed import Placement
from pharl_lib.learning.run_data import draw_third, prepare_data
from pharl_lib.learning.step import loss_on_views, make_views
from pharl_lib.learning.train import make_optimizer, train_run
from pharl_lib.learning.views import ViewConfig
from pharl_lib.seeding import rng, torch_generator

METHODS_UNDER_TEST = ["vanilla", "vanilla-out", "hnm", "bt", "simsiam", "cd", "mgc"]


pytestmark = pytest.mark.usefixtures("restore_torch_globals")   # tests/conftest.py


def _cfg(**train):
    t = {"width_mult": 0.125, "embed_dim": 16, "epochs": 1, "batch_size": 8, "bank_size": 24,
         "warmup_epochs": 1, "num_threads": 1, "seeds": [0]}
    t.update(train)
    return load_config("smoke", {"windows": {"fps": 2.0}, "clips": {"width": 16, "height": 16}, "train": t})


def _data(n_traj=6, per=4):
    g = rng(0, "baseline-train-test")
    n = n_traj * per
    clips = g.integers(0, 256, size=(n, 2, 16, 16, 3), dtype=np.uint8)
    tid = np.repeat(np.arange(n_traj), per)
    start = np.tile(np.arange(per) * 0.5, n_traj)
    windows = pd.DataFrame({"window_id": [f"w{i:04d}" for i in range(n)], "traj_id": [f"t{t}" for t in tid],
                            "split": np.where(tid < n_traj - 2, "train", "val"), "start_s": start,
                            "end_s": start + 1.0, "union": np.zeros(n, np.int64)})
    return clips, windows


def test_registry_holds_the_paper_baselines_and_unknown_names_list_them():
    assert set(BASELINES) <= set(METHODS) and "vanilla-out" in METHODS
    with pytest.raises(KeyError, match=r"unknown method 'simclr'.*'bt'.*'hnm'.*'mgc'.*'simsiam'"):
        get_method("simclr")
    assert not get_method("simsiam").bank and get_method("simsiam").phase_view
    assert not get_method("bt").bank and get_method("hnm").bank
    assert get_method("vanilla-out").form == "out"
    # hyper-parameters enter the run hash through the objective's repr; every field is described
    assert "n_hard=64" in get_method("hnm").describe()["objective"]
    assert get_method("pharl").describe()["bank"] is True and get_method("vanilla").describe()["phase_view"] is False
    assert get_method("bt").describe()["bank"] is False


def test_incompatible_options_are_refused_with_what_is_available():
    with pytest.raises(ValueError, match=r"bank=True \(SimSiam has no negatives.*Available for SimSiam: "
                                         r"bank=False, phase_view=True$"):
        MethodSpec("simsiam-bank", objective=SimSiam(), phase_view=True)
    with pytest.raises(ValueError, match="phase_view=False .*needs third"):
        MethodSpec("simsiam-2v", objective=SimSiam(), bank=False)
    with pytest.raises(ValueError, match="mask=True .*PHARL objective only"):
        MethodSpec("hnm-mask", objective=HNM(), mask=True)
    with pytest.raises(ValueError, match="form='out' .*BarlowTwins"):
        MethodSpec("bt-out", objective=BarlowTwins(), bank=False, form="out")
    with pytest.raises(ValueError, match="form must be"):
        MethodSpec("v", form="mean")
    MethodSpec("hnm-inbatch", objective=HNM(n_hard=8), bank=False)   # in-batch HNM is a valid choice


def test_cli_rejects_an_unknown_method_before_building_data(capsys):
    from pharl_lib.__main__ import main
    assert main(["train", "--profile", "smoke", "--method", "moco"]) == 2
    err = capsys.readouterr().err
    assert "unknown method 'moco'" in err and "simsiam" in err


@pytest.mark.parametrize("method", METHODS_UNDER_TEST)
def test_one_training_step_changes_weights_and_stays_finite(method):
    cfg = _cfg()
    spec = get_method(method)
    clips, windows = _data()
    data = prepare_data(cfg, clips, windows, spec)
    torch.manual_seed(0)
    model = PHARLEncoder(cfg.train.width_mult, cfg.train.embed_dim)
    extra = spec.build_extra(cfg.train, model) if spec.build_extra else None
    opt = make_optimizer(model, cfg.train, extra)
    bank = MemoryBank(cfg.train.bank_size if spec.bank else 0, cfg.train.embed_dim)
    g = torch_generator(0, "step-test")
    third = draw_third(spec, data, data.train_rows, 0, "train", 0)
    rows = data.train_rows[:8]
    if spec.bank:   # a bank holding an earlier batch, so the bank columns take part
        earlier = data.train_rows[8:]
        with torch.no_grad():
            *_, z0, meta0 = loss_on_views(model, make_views(clips, earlier, g, ViewConfig(), third), earlier, data,
                                          None, spec, cfg.train, 1.0, extra, 1, third, place=Placement())
        bank.enqueue(z0, *meta0)
        assert len(bank) > 0
    views = make_views(clips, rows, g, ViewConfig(), third)
    assert views.shape[0] == (3 if spec.phase_view else 2) * len(rows)
    before = {k: v.detach().clone() for k, v in model.named_parameters()}
    extra_before = None if extra is None else [q.detach().clone() for q in extra.parameters()]
    total, terms, stats, z, _ = loss_on_views(model, views, rows, data, bank.candidates(), spec, cfg.train, 1.0,
                                              extra, epoch=1, third=third, place=Placement())   # epoch 1: HNM mixes
    assert torch.isfinite(total) and all(torch.isfinite(v).all() for v in terms.values())
    opt.zero_grad()
    total.backward()
    opt.step()
    changed = [k for k, v in model.named_parameters() if not torch.equal(v.detach(), before[k])]
    assert any(k.startswith("backbone.") for k in changed) and any(k.startswith("head.") for k in changed)
    if extra is not None:
        assert any(not torch.equal(a, b.detach()) for a, b in zip(extra_before, extra.parameters()))
    if method == "hnm":
        assert stats["mixing"] == 1


def test_simsiam_run_logs_collapse_monitor_and_uses_phase_views(tmp_path):
    cfg = _cfg(epochs=2)
    clips, windows = _data()
    res = train_run(cfg, clips, windows, "simsiam", 0, tmp_path / "run", progress=False)
    recs = [json.loads(line) for line in (tmp_path / "run" / "log.jsonl").read_text().splitlines()]
    epochs = [r for r in recs if "loss" in r]
    assert len(epochs) == 2
    for r in epochs:
        assert 0 < r["z_std"] < 1 and 0 < r["val_z_std"] < 1 and r["bank_fill"] == 0
        assert -1.0 <= r["simsiam"] <= 1.0
    col = res["collapse"]
    assert col["healthy_std"] == pytest.approx(1 / math.sqrt(16))
    assert col["best"]["val_z_std"] == epochs[res["best_epoch"]]["val_z_std"]
    assert col["best"]["ratio"] == pytest.approx(col["best"]["val_z_std"] * 4)
    best = torch.load(tmp_path / "run" / "best.pt", weights_only=True)
    assert best["val_z_std"] == col["best"]["val_z_std"] and best["extra"]   # predictor saved


def test_phase_view_partners_share_trajectory_and_bucket():
    cfg = _cfg()
    clips, windows = _data(n_traj=3, per=7)
    spec = get_method("simsiam")
    data = prepare_data(cfg, clips, windows, spec)
    table = draw_third(spec, data, data.train_rows, 0, "train", 0)
    rows = data.train_rows
    assert (data.traj[table[rows]] == data.traj[rows]).all() and (data.phase[table[rows]] == data.phase[rows]).all()
    assert (table[rows] != rows).mean() > 0.5
    assert not (table == draw_third(spec, data, data.train_rows, 0, "train", 1)).all()   # redrawn per epoch
    assert draw_third(get_method("bt"), data, rows, 0, "train", 0) is None


def test_dim_std_is_the_pooled_per_dimension_std():
    g = torch_generator(0, "dimstd")
    z = torch.randn(50, 4, generator=g)
    m = DimStd()
    for chunk in z.split(7):
        m.update(chunk)
    assert m.value() == pytest.approx(float(z.std(0).mean()), rel=1e-6)
    collapsed = DimStd()
    collapsed.update(torch.ones(10, 4))
    assert collapsed.value() == pytest.approx(0.0, abs=1e-9)
    assert DimStd().value() is None


@pytest.mark.parametrize("method", ["hnm", "simsiam"])
def test_random_baselines_resume_identically(tmp_path, method):
    """HNM's mixing draws (global torch RNG) and SimSiam's phase partners (per-epoch seed) survive a kill."""
    cfg = _cfg(epochs=2)
    clips, windows = _data()
    full = train_run(cfg, clips, windows, method, 0, tmp_path / "full", progress=False)
    train_run(cfg, clips, windows, method, 0, tmp_path / "res", stop_after_epoch=1, progress=False)
    resumed = train_run(cfg, clips, windows, method, 0, tmp_path / "res", progress=False)
    drop = {"time_s", "windows_per_s"}
    strip = lambda res: [{k: v for k, v in r.items() if k not in drop} for r in res["history"]]
    assert strip(full) == strip(resumed)
    if method == "hnm":
        assert [r["mixing"] for r in full["history"]] == [0, full["history"][1]["step"] - full["history"][0]["step"]]
