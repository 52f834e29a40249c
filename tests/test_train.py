"""Trainer: resume equals an uninterrupted run, weights_only checkpoints, NaN report, config-hash refusal."""
import json

import numpy as np
import pandas as pd
import pytest
import torch

from pharl_lib.config import load_config
from pharl_lib.learning.inference import embed_clips, load_encoder
from pharl_lib.learning.methods import METHODS, MethodSpec, get_method
from pharl_lib.learning.step import NonFiniteLoss, iter_views, pharl_loss
from pharl_lib.learning.train import RunDirMismatch, physics_chance_replay, train_run
from pharl_lib.learning.views import ViewConfig
from pharl_lib.seeding import torch_generator
from pharl_lib.seeding import rng
from roundoff import encoder_rho

TIME_KEYS = {"time_s", "windows_per_s"}


pytestmark = pytest.mark.usefixtures("restore_torch_globals")   # tests/conftest.py


def _cfg(**train):
    t = {"width_mult": 0.0625, "embed_dim": 16, "epochs": 3, "batch_size": 8, "bank_size": 24,
         "warmup_epochs": 1, "num_threads": 1, "seeds": [0]}
    t.update(train)
    return load_config("smoke", {"windows": {"fps": 2.0}, "clips": {"width": 16, "height": 16}, "train": t})


def _data(tmp_path, n_traj=8, per=4):
    g = rng(0, "train-test")
    n = n_traj * per
    path = tmp_path / "clips.npy"
    np.save(path, g.integers(0, 256, size=(n, 2, 16, 16, 3), dtype=np.uint8))
    clips = np.load(path, mmap_mode="r")
    traj = np.repeat([f"sim_{t:03d}" for t in range(n_traj)], per)
    label = np.zeros(n, np.int64)
    label[[1, 5, 9, 29]] = 2          # Head windows in trajectories 0, 1, 2 (train) and 7 (val)
    label[[2, 13, 17, 30]] = 1        # Trunk windows in trajectories 0, 3, 4 (train) and 7 (val)
    split = np.where(np.repeat(np.arange(n_traj), per) < 6, "train", "val")
    windows = pd.DataFrame({"window_id": [f"w{i:04d}" for i in range(n)], "traj_id": traj, "split": split,
                            "union": label})
    return clips, windows


def _history(res):
    return [{k: v for k, v in rec.items() if k not in TIME_KEYS} for rec in res["history"]]


def test_methods_registry():
    assert get_method("pharl").mask and get_method("pharl").physics and not get_method("pharl").binary
    assert get_method("pharl-binary").binary and get_method("pharl-binary").stratified
    v = get_method("vanilla")
    assert not (v.mask or v.physics or v.stratified or v.var)
    # Table 3's label-source ablations: full PHARL on one other label column each
    tcfg = _cfg().train
    full = {k: v for k, v in get_method("pharl").describe().items() if k not in ("name", "labels")}
    for mode in ("window", "continuation", "trajectory"):
        spec = get_method(f"pharl-{mode}")
        assert spec.label_column(tcfg) == mode and get_method("pharl").label_column(tcfg) == tcfg.label_mode
        assert {k: v for k, v in spec.describe().items() if k not in ("name", "labels")} == full
    with pytest.raises(KeyError, match="registered"):
        get_method("nope")


@pytest.mark.numerics
def test_resume_after_kill_equals_uninterrupted_run(tmp_path, monkeypatch):
    cfg = _cfg()
    clips, windows = _data(tmp_path)
    full = train_run(cfg, clips, windows, "pharl", 0, tmp_path / "full", progress=False)
    stopped = train_run(cfg, clips, windows, "pharl", 0, tmp_path / "resumed", stop_after_epoch=1, progress=False)
    assert stopped["status"] == "stopped" and not (tmp_path / "resumed" / "final.pt").exists()
    resumed = train_run(cfg, clips, windows, "pharl", 0, tmp_path / "resumed", progress=False)
    assert _history(full) == _history(resumed)
    a = torch.load(tmp_path / "full" / "final.pt", weights_only=True)["model"]
    b = torch.load(tmp_path / "resumed" / "final.pt", weights_only=True)["model"]
    assert a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)
    events = [json.loads(line) for line in (tmp_path / "resumed" / "log.jsonl").read_text().splitlines()]
    assert [e.get("event") for e in events if "event" in e] == ["start", "resume"]
    rec = [e for e in events if "epoch" in e and "loss" in e][-1]
    for key in ("loss", "motion", "physics", "var", "val_loss", "lr", "lambda_phys", "skipped_motion",
                "skipped_physics", "time_s"):
        assert key in rec
    assert rec["lambda_phys"] == pytest.approx(cfg.train.lambda_phys)
    assert full["history"][0]["used_physics"] > 0
    # a kill in the middle of epoch 2 (after epoch 1's checkpoint) resumes identically as well
    import pharl_lib.learning.step as tr
    real, calls = tr.loss_on_views, {"n": 0}
    steps_per_epoch = full["history"][0]["step"]

    def dying(*a, **k):
        calls["n"] += 1
        if calls["n"] > steps_per_epoch + 1:
            raise KeyboardInterrupt("simulated kill")
        return real(*a, **k)

    monkeypatch.setattr(tr, "loss_on_views", dying)
    with pytest.raises(KeyboardInterrupt):
        train_run(cfg, clips, windows, "pharl", 0, tmp_path / "killed", progress=False)
    monkeypatch.undo()
    killed = train_run(cfg, clips, windows, "pharl", 0, tmp_path / "killed", progress=False)
    assert _history(killed) == _history(full)
    c = torch.load(tmp_path / "killed" / "final.pt", weights_only=True)["model"]
    assert all(torch.equal(a[k], c[k]) for k in a)
    # calling a finished run again returns its result without training
    assert train_run(cfg, clips, windows, "pharl", 0, tmp_path / "full", progress=False)["history"] == full["history"]


@pytest.mark.numerics
@pytest.mark.parametrize("method", ["vanilla", "pharl-binary"])
def test_checkpoints_load_weights_only_and_embed(tmp_path, method):
    cfg = _cfg(epochs=1)
    clips, windows = _data(tmp_path)
    res = train_run(cfg, clips, windows, method, 1, tmp_path / "run", progress=False)
    for name in ("best.pt", "final.pt", "checkpoint.pt"):
        obj = torch.load(tmp_path / "run" / name, weights_only=True)
        assert "model" in obj
    ck = torch.load(tmp_path / "run" / "checkpoint.pt", weights_only=True)
    assert {"optimizer", "bank", "torch_rng", "epoch"} <= set(ck)
    assert res["best"] == "best.pt" and res["best_epoch"] == 0
    model = load_encoder(tmp_path / "run" / res["best"])
    z = embed_clips(model, clips, batch_size=5)
    assert z.shape == (len(clips), 16) and z.dtype == np.float32
    np.testing.assert_allclose(np.linalg.norm(z, axis=1), 1.0, atol=1e-5)
    # no augmentation, eval mode (BatchNorm's running statistics): the batch size changes no value, only the
    # kernels' blocking of each sum (MKL / oneDNN pick it by batch shape), i.e. float32 round-off (measured
    # <= 1.2e-7 on an AVX-512 and an AVX2 CPU); batch statistics (train mode) would move z by 0.5
    np.testing.assert_allclose(z, embed_clips(model, clips, batch_size=32), rtol=0, atol=encoder_rho())
    # the backbone's features before the head (evaluation.features = "h"), against the plain forward pass
    h = embed_clips(model, clips, batch_size=5, features="h")
    with torch.no_grad():
        ref = torch.nn.functional.normalize(model.project(torch.from_numpy(np.array(clips)).permute(0, 1, 4, 2, 3))[0], dim=1)
    assert h.shape == (len(clips), model.head[0].in_features)
    np.testing.assert_allclose(h, ref.numpy(), atol=1e-5)
    assert not np.allclose(h[:, :16], z)
    with pytest.raises(ValueError, match="features"):
        embed_clips(model, clips, features="p")


def test_config_hash_mismatch_is_refused(tmp_path):
    clips, windows = _data(tmp_path)
    train_run(_cfg(epochs=1), clips, windows, "vanilla", 0, tmp_path / "run", stop_after_epoch=1, progress=False)
    with pytest.raises(RunDirMismatch, match="Refusing to resume"):
        train_run(_cfg(epochs=1, lr=3e-4), clips, windows, "vanilla", 0, tmp_path / "run", progress=False)
    with pytest.raises(RunDirMismatch):
        train_run(_cfg(epochs=1), clips, windows, "pharl", 0, tmp_path / "run", progress=False)
    with pytest.raises(RunDirMismatch):
        train_run(_cfg(epochs=1), clips, windows, "vanilla", 1, tmp_path / "run", progress=False)


def test_nan_loss_names_step_term_and_windows(tmp_path):
    def nan_objective(*, z, **_):
        motion = (z * 0).sum()
        physics = motion + float("nan")
        return motion + physics, {"motion": motion, "physics": physics}, {}

    spec = MethodSpec("test-nan", objective=nan_objective)
    clips, windows = _data(tmp_path)
    with pytest.raises(NonFiniteLoss, match=r"step 0 .*term 'physics'.*window ids: \['w00") as err:
        train_run(_cfg(epochs=1), clips, windows, spec, 0, tmp_path / "run", progress=False)
    assert "non_finite" in (tmp_path / "run" / "log.jsonl").read_text()
    assert not (tmp_path / "run" / "checkpoint.pt").exists()
    del err


def test_method_table_is_read_only():
    with pytest.raises(TypeError):
        METHODS["test-leak"] = MethodSpec("test-leak")          # no registration: a spec is passed instead
    assert "test-leak" not in METHODS and get_method("pharl").mask


def test_prefetched_views_equal_main_thread_views(tmp_path):
    clips, _ = _data(tmp_path)
    batches = [np.array([0, 1, 4, 5]), np.array([8, 9, 2, 3]), np.array([12, 13, 14])]
    a = list(iter_views(batches, clips, torch_generator(0, "p"), ViewConfig(), prefetch=False))
    b = list(iter_views(batches, clips, torch_generator(0, "p"), ViewConfig(), prefetch=True))
    assert len(a) == len(b) == 3
    for (ra, va), (rb, vb) in zip(a, b):
        assert np.array_equal(ra, rb) and torch.equal(va, vb) and va.shape == (2 * len(ra), 2, 3, 16, 16)


def test_method_hook_with_extra_module_trains_and_resumes(tmp_path):
    """A method with its own objective and trained extra module (as SimSiam's predictor), passed as a spec."""
    from pharl_lib.learning.objectives import motion_loss

    def build_extra(tcfg, model):
        return torch.nn.Linear(tcfg.embed_dim, tcfg.embed_dim)

    def objective(*, z, p, traj, label, window, bank, tcfg, extra, **_):
        q = torch.nn.functional.normalize(extra(p), dim=1)                 # (2B, D) predictor output
        out = motion_loss(q, traj, label, window, None, tau=tcfg.tau, mask=False)
        return out.loss, {"motion": out.loss}, {"used_motion": out.n_used}

    spec = MethodSpec("test-extra", objective=objective, build_extra=build_extra)
    cfg = _cfg(epochs=2)
    clips, windows = _data(tmp_path)
    full = train_run(cfg, clips, windows, spec, 0, tmp_path / "a", progress=False)
    train_run(cfg, clips, windows, spec, 0, tmp_path / "b", stop_after_epoch=1, progress=False)
    resumed = train_run(cfg, clips, windows, spec, 0, tmp_path / "b", progress=False)
    assert _history(full) == _history(resumed)
    ea = torch.load(tmp_path / "a" / "final.pt", weights_only=True)["extra"]
    eb = torch.load(tmp_path / "b" / "final.pt", weights_only=True)["extra"]
    assert set(ea) == {"weight", "bias"} and all(torch.equal(ea[k], eb[k]) for k in ea)


def test_vanilla_var_is_pharl_without_physics_and_vanilla_with_the_variance_term():
    """The control row: PHARL - vanilla-var isolates the physics switches, vanilla-var - vanilla the L_var term."""
    pharl, vanilla, vv = (get_method(m) for m in ("pharl", "vanilla", "vanilla-var"))

    def differ(a, b):
        da, db = a.describe(), b.describe()
        return {k for k in da if da[k] != db[k]} - {"name", "reference"}

    assert differ(vv, pharl) == {"mask", "physics", "stratified"}       # the physics switches, nothing else
    assert differ(vv, vanilla) == {"var"}
    assert vv.reference and vv.var_on == pharl.var_on and not vv.uses_labels
    # on one batch: vanilla-var's total is vanilla's plus PHARL's own lambda_var * L_var (same var_on, weight)
    g = torch_generator(0, "vv")
    p = torch.randn(8, 16, generator=g)
    z = torch.nn.functional.normalize(p, dim=1)
    traj, label, window = torch.tensor([0, 0, 1, 1] * 2), torch.tensor([2, 0, 2, 1] * 2), torch.arange(8) % 4
    tcfg = _cfg().train
    out = {m.name: pharl_loss(z=z, p=p, traj=traj, label=label, window=window, bank=None, tcfg=tcfg,
                              lambda_phys=1.0, spec=m) for m in (pharl, vanilla, vv)}
    assert float(out["vanilla-var"][1]["var"]) == float(out["pharl"][1]["var"]) > 0
    assert float(out["vanilla-var"][0]) == pytest.approx(float(out["vanilla"][0])
                                                         + tcfg.lambda_var * float(out["pharl"][1]["var"]))


def test_physics_chance_is_logged_per_epoch_and_equals_the_replay(tmp_path):
    """train_run logs the chance value of L_physics beside the term (training and validation), and the
    metadata-only replay of the run's sampler and bank gives the same numbers; no physics term, no value."""
    from pharl_lib.evaluation import plots

    cfg = _cfg(epochs=2)
    clips, windows = _data(tmp_path)
    res = train_run(cfg, clips, windows, "pharl", 0, tmp_path / "run", progress=False)
    replay = physics_chance_replay(cfg, windows, "pharl", 0)
    assert [r["epoch"] for r in replay] == [0, 1]
    for rec, rep in zip(res["history"], replay):
        assert rec["physics_chance"] == pytest.approx(rep["physics_chance"], rel=1e-9)
        assert rec["val_physics_chance"] == pytest.approx(rep["val_physics_chance"], rel=1e-9)
        assert rec["physics_chance"] > 0 and rec["used_physics"] > 0
    fig = plots.plot_loss_curves(tmp_path / "run" / "log.jsonl")
    dashed = {line.get_label() for ax in fig.axes for line in ax.lines if line.get_linestyle() == "--"}
    assert dashed == {"physics at chance", "val_physics at chance"}
    plain = train_run(cfg, clips, windows, "vanilla", 0, tmp_path / "vanilla", progress=False)
    assert "physics_chance" not in plain["history"][0] and physics_chance_replay(cfg, windows, "vanilla", 0) == []
    fig = plots.plot_loss_curves(tmp_path / "vanilla" / "log.jsonl")   # a log without the value plots as before
    assert not [line for ax in fig.axes for line in ax.lines if line.get_linestyle() == "--"]
