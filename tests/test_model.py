"""Encoder: torchvision ResNet-18 parameter names, parameter count, shapes, weight loading; views."""
import pytest
import numpy as np
import torch
from torch import nn

from pharl_lib.learning.model import PHARLEncoder, backbone_param_count, load_backbone_weights, stage_widths
from pharl_lib.learning.views import ViewConfig, augment, to_model_input, two_views
from pharl_lib.seeding import torch_generator

# torchvision.models.resnet18().state_dict() keys without fc.weight / fc.bias, written out by module
_CONVS = ["conv1"]
_BNS = ["bn1"]
for _layer in (1, 2, 3, 4):
    for _blk in (0, 1):
        _p = f"layer{_layer}.{_blk}"
        _CONVS += [f"{_p}.conv1", f"{_p}.conv2"]
        _BNS += [f"{_p}.bn1", f"{_p}.bn2"]
        if _layer > 1 and _blk == 0:
            _CONVS.append(f"{_p}.downsample.0")
            _BNS.append(f"{_p}.downsample.1")
EXPECTED_MODULES = """conv1 bn1
layer1.0.conv1 layer1.0.bn1 layer1.0.conv2 layer1.0.bn2 layer1.1.conv1 layer1.1.bn1 layer1.1.conv2 layer1.1.bn2
layer2.0.conv1 layer2.0.bn1 layer2.0.conv2 layer2.0.bn2 layer2.0.downsample.0 layer2.0.downsample.1
layer2.1.conv1 layer2.1.bn1 layer2.1.conv2 layer2.1.bn2
layer3.0.conv1 layer3.0.bn1 layer3.0.conv2 layer3.0.bn2 layer3.0.downsample.0 layer3.0.downsample.1
layer3.1.conv1 layer3.1.bn1 layer3.1.conv2 layer3.1.bn2
layer4.0.conv1 layer4.0.bn1 layer4.0.conv2 layer4.0.bn2 layer4.0.downsample.0 layer4.0.downsample.1
layer4.1.conv1 layer4.1.bn1 layer4.1.conv2 layer4.1.bn2""".split()
EXPECTED_KEYS = sorted([f"{c}.weight" for c in _CONVS]
                       + [f"{b}.{s}" for b in _BNS for s in ("weight", "bias", "running_mean", "running_var",
                                                              "num_batches_tracked")])


def test_backbone_modules_are_torchvision_resnet18_in_order():
    """The real backbone's conv and batch-norm modules, by name, type and order, are torchvision's."""
    bb = PHARLEncoder(width_mult=0.125).backbone
    mods = [(n, type(m)) for n, m in bb.named_modules() if isinstance(m, (nn.Conv2d, nn.BatchNorm2d))]
    assert [n for n, _ in mods] == EXPECTED_MODULES
    assert {n for n, t in mods if t is nn.Conv2d} == set(_CONVS)
    assert {n for n, t in mods if t is nn.BatchNorm2d} == set(_BNS)
    assert len(bb.state_dict()) == len(EXPECTED_KEYS) == 120  # torchvision's 122 keys less fc.weight, fc.bias


def test_backbone_keys_match_torchvision_and_param_count():
    model = PHARLEncoder(width_mult=1.0, embed_dim=128)
    assert sorted(model.backbone.state_dict().keys()) == EXPECTED_KEYS
    assert backbone_param_count(model) == 11_176_512          # torchvision 11,689,512 minus fc (513,000)
    assert stage_widths(1.0) == (64, 128, 256, 512)
    assert tuple(model.backbone.layer4[1].conv2.weight.shape) == (512, 512, 3, 3)
    assert all(k.startswith(("backbone.", "head.")) for k in model.state_dict())


def test_load_backbone_weights_roundtrip(tmp_path):
    src = PHARLEncoder(width_mult=0.125)
    state = {k: v.clone() for k, v in src.backbone.state_dict().items()}
    state["fc.weight"] = torch.zeros(1000, 64)          # torchvision files carry fc; it is ignored
    state["fc.bias"] = torch.zeros(1000)
    torch.save(state, tmp_path / "r18.pt")
    dst = load_backbone_weights(PHARLEncoder(width_mult=0.125), tmp_path / "r18.pt")
    for k, v in src.backbone.state_dict().items():
        assert torch.equal(dst.backbone.state_dict()[k], v)
    with pytest.raises(ValueError, match="shape mismatch"):
        load_backbone_weights(PHARLEncoder(width_mult=0.25), state)


def test_forward_shapes_normalised_uint8_and_float():
    model = PHARLEncoder(width_mult=0.125, embed_dim=16).eval()
    u8 = torch.randint(0, 256, (3, 4, 3, 24, 32), dtype=torch.uint8)
    z = model(u8)
    assert z.shape == (3, 16)
    assert torch.allclose(z.norm(dim=1), torch.ones(3), atol=1e-5)
    assert model.features(u8).shape == (3, 64)
    # uint8 input is normalised internally like views.to_model_input
    x = to_model_input(u8.permute(0, 1, 3, 4, 2))
    assert torch.allclose(model(x), z, atol=1e-5)
    with pytest.raises(ValueError):
        model(torch.zeros(3, 4, 24, 32, 3))


def test_temporal_average_pooling():
    model = PHARLEncoder(width_mult=0.125).eval()
    frames = torch.randn(2, 3, 3, 16, 16)
    per_frame = model.backbone(frames.reshape(6, 3, 16, 16)).view(2, 3, -1).mean(1)
    assert torch.allclose(model.features(frames), per_frame, atol=1e-6)
    # frame order does not matter
    assert torch.allclose(model.features(frames.flip(1)), per_frame, atol=1e-5)


def test_views_shapes_dtypes_determinism():
    clips = torch.randint(0, 256, (5, 4, 12, 16, 3), dtype=torch.uint8)
    v1, v2 = two_views(clips, torch_generator(0, "views"))
    assert v1.shape == v2.shape == (5, 4, 3, 12, 16) and v1.dtype == torch.float32
    w1, w2 = two_views(clips.numpy(), torch_generator(0, "views"))
    assert torch.equal(v1, w1) and torch.equal(v2, w2)
    assert not torch.equal(v1, v2)
    u1, _ = two_views(clips, torch_generator(1, "views"))
    assert not torch.equal(u1, v1)
    assert torch.isfinite(v1).all()


def test_views_same_augmentation_across_frames():
    # a clip whose frames are identical stays identical across frames (same crop/colour for every
    # frame); different clips get different augmentations
    frame = torch.randint(0, 256, (1, 1, 12, 16, 3), dtype=torch.uint8)
    clips = frame.expand(4, 3, 12, 16, 3).contiguous()
    v = augment(clips, torch_generator(2, "v"))
    assert torch.allclose(v[:, 0], v[:, 1]) and torch.allclose(v[:, 0], v[:, 2])
    assert not torch.allclose(v[0], v[1])


def test_views_identity_config_equals_plain_input():
    cfg = ViewConfig(crop_scale=(1.0, 1.0), crop_ratio=(1.0, 1.0), p_flip=0.0, p_jitter=0.0, p_gray=0.0,
                     temporal_jitter=0)
    clips = torch.randint(0, 256, (2, 3, 8, 10, 3), dtype=torch.uint8)
    assert torch.allclose(augment(clips, torch_generator(0, "i"), cfg), to_model_input(clips), atol=1e-5)
    # flip only
    cfg_f = ViewConfig(crop_scale=(1.0, 1.0), crop_ratio=(1.0, 1.0), p_flip=1.0, p_jitter=0.0, p_gray=0.0,
                       temporal_jitter=0)
    assert torch.allclose(augment(clips, torch_generator(0, "i"), cfg_f), to_model_input(clips).flip(-1), atol=1e-5)


def test_views_grayscale_and_value_range():
    from pharl_lib.learning.model import IMAGENET_MEAN, IMAGENET_STD
    clips = torch.randint(0, 256, (3, 2, 8, 10, 3), dtype=torch.uint8)
    v = augment(clips, torch_generator(0, "g"), ViewConfig(p_gray=1.0))
    mean = torch.tensor(IMAGENET_MEAN).view(1, 1, 3, 1, 1)
    std = torch.tensor(IMAGENET_STD).view(1, 1, 3, 1, 1)
    rgb = v * std + mean                                       # back to [0, 1]
    assert torch.allclose(rgb[:, :, 0], rgb[:, :, 1], atol=1e-5)
    assert torch.allclose(rgb[:, :, 1], rgb[:, :, 2], atol=1e-5)
    assert rgb.min() >= -1e-5 and rgb.max() <= 1 + 1e-5


def test_view_presets_match_the_config_names_and_posture_keeps_geometry():
    """Every ``train.augment`` name has a preset; "posture" never changes the crop's aspect ratio."""
    from pharl_lib.config import AUGMENT_PRESETS
    from pharl_lib.learning.views import VIEW_PRESETS

    assert set(VIEW_PRESETS) == set(AUGMENT_PRESETS)
    p = VIEW_PRESETS["posture"]
    assert p.crop_ratio == (1.0, 1.0) and p.crop_scale[0] >= 0.85


def test_views_blur_equals_a_plain_gaussian_filter():
    """The blur of the "posture-colour" views: each blurred clip equals a plain 7-tap Gaussian filter with
    replicated edges; clips drawn without blur are untouched."""
    from scipy.ndimage import correlate1d

    from pharl_lib.learning.views import _blur

    x = torch.rand(3, 6, 10, 12)
    sigma = torch.tensor([0.5, 1.2, 0.8])
    on = torch.tensor([True, True, False])
    y = _blur(x, sigma, on)
    t = np.arange(-3, 4)
    for i in range(3):
        if not on[i]:
            assert torch.equal(y[i], x[i])
            continue
        k = np.exp(-0.5 * (t / float(sigma[i])) ** 2)
        k /= k.sum()
        ref = correlate1d(correlate1d(x[i].double().numpy(), k, axis=-1, mode="nearest"), k, axis=-2, mode="nearest")
        np.testing.assert_allclose(y[i].numpy(), ref, atol=1e-5)


def test_views_hue_rotation_keeps_gray_and_brightness():
    """A hue rotation turns colours about the gray axis: gray stays gray, and R+G+B is kept."""
    from pharl_lib.learning.views import _hue_matrix

    M = _hue_matrix(torch.tensor([0.0, 0.7, -2.0]))
    assert torch.allclose(M[0], torch.eye(3), atol=1e-6)
    rgb = torch.rand(3, 50)
    out = M @ rgb
    assert torch.allclose(out.sum(1), rgb.sum(0, keepdim=True).expand(3, 50), atol=1e-5)
    assert torch.allclose(M @ torch.ones(3), torch.ones(3, 3), atol=1e-6)
    assert not torch.allclose(out[1], rgb, atol=1e-2)


def test_posture_colour_views_draw_more_but_leave_the_other_presets_as_they_were():
    from pharl_lib.learning.views import VIEW_PRESETS, n_params

    assert n_params(VIEW_PRESETS["posture-colour"]) == 14
    assert all(n_params(VIEW_PRESETS[k]) == 11 for k in ("default", "strong", "posture"))
    clips = torch.randint(0, 256, (4, 2, 12, 16, 3), dtype=torch.uint8)
    v = augment(clips, torch_generator(0, "pc"), VIEW_PRESETS["posture-colour"])
    assert v.shape == (4, 2, 3, 12, 16) and torch.isfinite(v).all()
