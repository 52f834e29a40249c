"""Device handling: --device cuda without a GPU names --device cpu, portable CPU-side checkpoints,
channels-last frames, global-batch BatchNorm equal to BatchNorm outside a process group."""
import numpy as np
import pytest
import torch

from pharl_lib.__main__ import main
from pharl_lib.learning import device as DV
from pharl_lib.learning.distributed import SyncBatchNorm2d, convert_sync_batchnorm
from pharl_lib.learning.model import PHARLEncoder
from pharl_lib.learning.inference import embed_clips, load_encoder


@pytest.fixture
def no_gpu(monkeypatch):
    monkeypatch.setattr(torch.cuda, "is_available", lambda: False)


def test_resolve_device_without_gpu(no_gpu):
    assert DV.resolve_device("cpu") == torch.device("cpu")
    assert DV.resolve_device("auto") == torch.device("cpu")
    for spec in ("cuda", "cuda:1"):
        with pytest.raises(DV.DeviceUnavailable, match="sees no CUDA GPU.*Use --device cpu"):
            DV.resolve_device(spec)
    with pytest.raises(ValueError, match="unknown device"):
        DV.resolve_device("tpu")
    cpu = torch.device("cpu")
    assert DV.amp_dtype(cpu, True) is None   # the CPU stays float32
    assert DV.use_channels_last(cpu, True) and not DV.use_channels_last(cpu, False)


def test_cli_device_cuda_without_gpu_names_cpu(no_gpu, capsys, artifacts):
    assert main(["train", "--profile", "smoke", "--device", "cuda"]) == 2
    err = capsys.readouterr().err
    assert "no CUDA GPU" in err and "--device cpu" in err
    assert main(["train", "--profile", "smoke", "--device", "gpu0"]) == 2
    assert "train.device" in capsys.readouterr().err


def test_channels_last_frames_keep_values_and_make_frames_nhwc():
    x = torch.randn(2, 3, 3, 5, 4)                                        # (B, F, 3, H, W)
    y = DV.channels_last_frames(x)
    assert torch.equal(x, y)
    assert y.reshape(6, 3, 5, 4).is_contiguous(memory_format=torch.channels_last)


def test_cpu_state_and_checkpoint_round_trip(tmp_path):
    m = PHARLEncoder(0.0625, 8)
    state = DV.cpu_state({"model": m.state_dict(), "nested": [torch.ones(2)], "n": 3})
    assert all(t.device.type == "cpu" for t in state["model"].values()) and state["n"] == 3
    torch.save({"model": state["model"], "width_mult": 0.0625, "embed_dim": 8}, tmp_path / "final.pt")
    back = load_encoder(tmp_path / "final.pt", "cpu")
    clips = np.random.default_rng(0).integers(0, 256, (3, 2, 16, 16, 3), dtype=np.uint8)
    m.eval()
    assert np.array_equal(embed_clips(back, clips), embed_clips(m, clips))
    assert np.array_equal(embed_clips(back, clips, device="cpu"), embed_clips(m, clips))


def test_sync_batchnorm_outside_a_group_is_batchnorm():
    torch.manual_seed(0)
    m = PHARLEncoder(0.0625, 8)
    ref = PHARLEncoder(0.0625, 8)
    ref.load_state_dict(m.state_dict())
    convert_sync_batchnorm(m)
    assert any(isinstance(x, SyncBatchNorm2d) for x in m.modules())
    assert m.state_dict().keys() == ref.state_dict().keys()             # checkpoints stay interchangeable
    x = torch.randn(4, 2, 3, 16, 16)
    m.train(), ref.train()
    assert torch.equal(m(x), ref(x))
    assert all(torch.equal(a, b) for a, b in zip(m.state_dict().values(), ref.state_dict().values()))
