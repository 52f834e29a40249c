"""The CPU fast path (channels-last, no NaN fill, malloc keeping freed memory, the encoder's exact op order)
against the plain path: one training step at the `cpu` encoder's settings, the same inputs and seed."""
import copy

import numpy as np
import pandas as pd
import pytest
import torch
from torch.nn import functional as F

from pharl_lib.config import ConfigError, load_config
from pharl_lib.learning.bank import MemoryBank
from pharl_lib.learning.device import configure_host, prepare_model
from pharl_lib.learning.distributed import Placement
from pharl_lib.learning.methods import get_method
from pharl_lib.learning.model import PHARLEncoder
from pharl_lib.learning.sampler import TrajectoryBatchSampler
from pharl_lib.learning.run_data import batch_meta, prepare_data
from pharl_lib.learning.step import pharl_loss, train_step
from pharl_lib.learning.train import make_optimizer, run_hash
from pharl_lib.learning.views import VIEW_PRESETS
from pharl_lib.seeding import rng, seed_torch, torch_generator
from roundoff import U32

pytestmark = [pytest.mark.usefixtures("restore_torch_globals"), pytest.mark.numerics]   # tests/conftest.py

PLAIN = {"channels_last": False, "fill_uninitialized": True, "malloc_keep_mib": 0}   # the path before the levers
FAST = {"channels_last": True, "fill_uninitialized": False, "malloc_keep_mib": 32}   # every lever on


def _cfg(levers):
    # the `cpu` encoder (width 1/4, D = 128, 4 frames of 48x64), a small batch and bank, and the objective the
    # round-off below was measured on: tau_p 0.2 and the paper's contact anchors of L_physics. The bound is
    # relative to the plain path's own error, which depends on the objective: with the `cpu` profile's tau_p
    # 0.1 the fast path's gradient error was 5.03x the plain path's instead of 3.5x; with its every-window
    # anchors the plain path lands 1e-4 (relative) from float64 while the fast path stays at 3.7e-3, as here
    # (both still round-off against float64). The fast path is an encoder layout; the loss is not part of it.
    return load_config("cpu", {"train": {**levers, "batch_size": 16, "bank_size": 64, "num_threads": 1,
                                         "tau_p": 0.2, "phys_anchors": "contact"}})


def _data(n_traj=12, per=4):
    g = rng(0, "fast-path")
    n = n_traj * per
    clips = g.integers(0, 256, size=(n, 4, 48, 64, 3), dtype=np.uint8)
    label = g.choice([0, 1, 2], size=n, p=[0.5, 0.25, 0.25])
    windows = pd.DataFrame({"window_id": np.arange(n), "traj_id": np.repeat(np.arange(n_traj), per),
                            "split": "train", "union": label})
    return clips, windows


def _inputs(levers):
    """The step's config, data, spec, batch rows, a bank half full (random unit embeddings) and place."""
    cfg = _cfg(levers)
    t = cfg.train
    clips, windows = _data()
    spec = get_method("pharl")
    data = prepare_data(cfg, clips, windows, spec)
    rows0, rows = TrajectoryBatchSampler(data.train_rows, data.traj, data.label, batch_size=t.batch_size, seed=0,
                                         stratified=True).batches(0)[:2]
    bank = MemoryBank(t.bank_size, t.embed_dim)
    meta0 = [torch.cat([m, m]) for m in batch_meta(rows0, data)]
    bank.enqueue(F.normalize(torch.randn(len(meta0[0]), t.embed_dim, generator=torch_generator(0, "bank")), dim=1),
                 *meta0)
    seed_torch(0, t.num_threads)
    configure_host(t)
    place = Placement.for_run(t, "cpu")
    views = place.make_views(clips, rows, torch_generator(0, "views"), VIEW_PRESETS[t.augment])
    return t, data, spec, rows, bank, place, views


def _step(levers):
    """One PHARL training step as the trainer takes it: loss, gradients, updated state."""
    t, data, spec, rows, bank, place, views = _inputs(levers)
    model = place.prepare(PHARLEncoder(t.width_mult, t.embed_dim)).train()   # seeded by seed_torch
    p0 = {n: p.detach().clone() for n, p in model.named_parameters()}
    opt = make_optimizer(model, t)
    total, terms, _, z, _ = train_step(model, opt, bank, views, rows, data, spec, t, 1.0, place=place)
    return {"loss": float(total.detach()), "terms": {k: float(v.detach()) for k, v in terms.items()}, "z": z.detach(),
            "p0": p0, "params": {n: p.detach().clone() for n, p in model.named_parameters()},
            "grads": {n: p.grad.detach().clone() for n, p in model.named_parameters()},
            "buffers": {n: b.detach().clone() for n, b in model.named_buffers()}, "lr": t.lr, "wd": t.weight_decay}


def _float64_grads():
    """The gradients of the same step's objective (same weights, views and bank) in float64, NCHW."""
    t, data, spec, rows, bank, _, views = _inputs(PLAIN)
    model = PHARLEncoder(t.width_mult, t.embed_dim).train().double()
    c = bank.candidates()
    cands = type(c)(c.emb.double(), c.traj, c.label, c.window, c.valid)
    _, p, z = model.project(views.double())
    traj, label, window = (torch.cat([m, m]) for m in batch_meta(rows, data))
    total, _, _ = pharl_loss(z=z, p=p, traj=traj, label=label, window=window, bank=cands, tcfg=t, lambda_phys=1.0,
                             spec=spec)
    total.backward()
    return float(total.detach()), torch.cat([q.grad.flatten() for q in model.parameters()])


def test_fast_training_step_matches_the_plain_step_to_float32_round_off():
    plain, fast = _step(PLAIN), _step(FAST)
    # Loss: the same value to a few ulp (float32 spacing at ~3.4 is 2.4e-7; measured 1 ulp apart).
    assert fast["loss"] == pytest.approx(plain["loss"], rel=1e-6, abs=0)
    for k in plain["terms"]:
        assert fast["terms"][k] == pytest.approx(plain["terms"][k], rel=1e-5, abs=1e-6), k
    assert torch.allclose(fast["z"], plain["z"], rtol=0, atol=1e-5)   # unit vectors; measured 3.2e-6
    # BatchNorm running statistics (one momentum update of batch means/variances): measured 5e-6.
    for n, b in plain["buffers"].items():
        assert torch.allclose(fast["buffers"][n].double(), b.double(), rtol=1e-5, atol=1e-5), n
    # Gradients, against the same step in float64. The backward through the contrastive loss and 20 batch
    # norms amplifies float32 round-off, by how much depends on the CPU's kernels: the plain path's relative
    # error is 1.1e-3 on the CPU this bound was first measured on, 6e-6 on an AVX-512 one (1.1e-3 there
    # with ONEDNN_MAX_CPU_ISA=AVX2 or SSE41). The fast path's NHWC BatchNorm sums its statistics in float32,
    # which puts it at 1.4e-3 to 3.9e-3 on either CPU, whatever the setting. The bound, for both paths:
    # four sequential float32 sums of the first BatchNorm's n = 2B * F * H/2 * W/2 = 98304 values (mean
    # and variance forward, two reductions backward), each off by up to n * U32 = 5.9e-3 relative:
    # 4 n U32 = 2.3e-2 of the gradient's norm. Round-off, not a bit pattern; the batch-to-batch noise of
    # a gradient (what a wrong step would show) is of order 1.
    loss64, ref64 = _float64_grads()
    assert plain["loss"] == pytest.approx(loss64, rel=1e-6)
    g_plain = torch.cat([plain["grads"][n].double().flatten() for n in plain["grads"]])
    g_fast = torch.cat([fast["grads"][n].double().flatten() for n in plain["grads"]])
    n_first_bn = 2 * 16 * 4 * 24 * 32                                   # views x frames x conv1's 24 x 32 map
    bound = 4 * n_first_bn * U32 * float(ref64.norm())
    for path, g in (("plain", g_plain), ("fast", g_fast)):
        assert float((g - ref64).norm()) <= bound, path
    # Updated parameters. AdamW's first step is p0 (1 - lr wd) - lr g / (|g| + eps), about lr sign(g): both
    # paths take exactly that step from the same start, each with its own gradient, so the parameters
    # differ only through the gradients checked above. Where a gradient is within its round-off of zero
    # (or of eps = 1e-8) the step turns that into up to 2 lr; elsewhere they agree to a small fraction of lr.
    lr, wd = plain["lr"], plain["wd"]
    n_far = n_all = 0
    for n, p in plain["params"].items():
        for run in (plain, fast):
            g = run["grads"][n]
            step = run["p0"][n] * (1 - lr * wd) - lr * g / (g.abs() + 1e-8)
            assert torch.allclose(run["params"][n], step, rtol=0, atol=1e-6 * float(p.abs().max()) + 1e-9), n
        assert torch.equal(plain["p0"][n], fast["p0"][n].contiguous()), n   # the same seeded start
        d = (fast["params"][n] - p).abs()
        assert float(d.max()) <= 2 * lr * (1 + 1e-3), n
        n_far, n_all = n_far + int((d > 1e-3 * lr).sum()), n_all + p.numel()
    assert n_far < 0.01 * n_all                                # measured 0.16 % (0.03 % on an AVX-512 CPU)


def test_host_levers_change_no_number():
    """NaN fill and malloc keeping change speed only: bit-identical steps in NCHW (malloc, once set in a
    process, stays; an earlier test may have set it for both runs, and it cannot change a value anyway)."""
    a = _step({**PLAIN})
    b = _step({**PLAIN, "fill_uninitialized": False, "malloc_keep_mib": 32})
    assert a["loss"] == b["loss"] and torch.equal(a["z"], b["z"])
    assert all(torch.equal(a["grads"][n], b["grads"][n]) and torch.equal(a["params"][n], b["params"][n])
               for n in a["params"])


def test_encoder_op_order_is_torchvision_bit_for_bit():
    """The encoder's ReLU after max-pooling and in-place ReLUs give torchvision's values and gradients exactly."""
    def torchvision_order(m, x):   # (B, F, 3, H, W) -> (B, D)
        bb, (b, f) = m.backbone, x.shape[:2]
        y = bb.maxpool(F.relu(bb.bn1(bb.conv1(x.reshape(b * f, *x.shape[2:])))))
        for blk in (*bb.layer1, *bb.layer2, *bb.layer3, *bb.layer4):
            out = blk.bn2(blk.conv2(F.relu(blk.bn1(blk.conv1(y)))))
            y = F.relu(out + (y if blk.downsample is None else blk.downsample(y)))
        return F.normalize(m.head(y.mean(dim=(2, 3)).view(b, f, -1).mean(dim=1)), dim=1)

    torch.manual_seed(0)
    for cl in (False, True):
        m = prepare_model(PHARLEncoder(0.25, 32).train(), torch.device("cpu"), channels_last=cl)
        ref = copy.deepcopy(m)
        x = torch.randn(3, 2, 3, 48, 64)
        w = torch.arange(32.0)
        (m(x) * w).sum().backward()
        (torchvision_order(ref, x) * w).sum().backward()
        assert all(torch.equal(p.grad, q.grad) for p, q in zip(m.parameters(), ref.parameters()))
        assert all(torch.equal(p, q) for p, q in zip(m.buffers(), ref.buffers()))


def test_channels_last_stores_conv_weights_nhwc_only():
    m = prepare_model(PHARLEncoder(0.125, 16), torch.device("cpu"), channels_last=True)
    convs = [mod.weight for mod in m.modules() if isinstance(mod, torch.nn.Conv2d)]
    assert convs and all(w.is_contiguous(memory_format=torch.channels_last) for w in convs)
    assert m.mean.dim() == 5 and m.mean.is_contiguous()                  # the 5-d buffers are left as they are


def test_levers_key_no_run_and_bad_values_name_the_field():
    clips, windows = _data()
    spec = get_method("pharl")
    assert run_hash(_cfg(PLAIN), spec, 0, clips, windows) == run_hash(_cfg(FAST), spec, 0, clips, windows)
    cpu = load_config("cpu").train    # every lever on in every profile since the cpu results were re-made
    assert cpu.channels_last and not cpu.fill_uninitialized and cpu.malloc_keep_mib == 32
    assert load_config("smoke").train.channels_last and load_config("paper").train.channels_last
    for item, field in (("train.malloc_keep_mib=33", "train.malloc_keep_mib"),
                        ("train.malloc_keep_mib=-1", "train.malloc_keep_mib"),
                        ("train.num_threads=0", "train.num_threads"),
                        ("train.channels_last=maybe", "train.channels_last"),
                        ("train.fill_uninitialized=2", "train.fill_uninitialized")):
        with pytest.raises(ConfigError, match=field.replace(".", r"\.")):
            load_config("cpu", sets=[item])
