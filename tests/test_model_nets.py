"""Multi-FinGAN networks: encoders (torchvision-compatible ResNet-50, small RGB-D CNN), classifier,
generator, critic and the WGAN-GP losses."""

from __future__ import annotations

import copy
import math

import numpy as np
import pytest
import torch

from fingan.geometry import axis_angle_to_matrix, matrix_to_axis_angle
from fingan.model import (
    GRASP_CLASSES,
    NUM_CLASSES,
    GraspCritic,
    GraspGenerator,
    GraspTypeClassifier,
    MultiFinGAN,
    ResNet50,
    ResNet50Encoder,
    SmallEncoder,
    build_encoder,
    build_model,
    choose_classes,
    class_index,
    classification_loss,
    critic_loss,
    generator_adversarial_loss,
    gradient_penalty,
    load_resnet50_weights,
    multi_hot,
    multilabel_metrics,
    sample_r0_test,
    sample_r0_train,
    wrap_axis_angle,
)
from fingan.schemas import group_config


# ------------------------------------------------------------------------------------------------
# torchvision's resnet50 state dict, written down independently of our module
# ------------------------------------------------------------------------------------------------


def torchvision_resnet50_spec(include_fc: bool = True) -> dict[str, tuple[int, ...]]:
    """Key -> shape of `torchvision.models.resnet50().state_dict()`, in torchvision's order.

    Counting: 53 convs (conv1 + 16 bottlenecks x 3 + 4 downsample convs), each followed by a BN
    with 5 entries (weight, bias, running_mean, running_var, num_batches_tracked): 53 * 6 = 318,
    plus fc.weight and fc.bias = 320 entries; 161 of them are parameters.
    """
    spec: dict[str, tuple[int, ...]] = {"conv1.weight": (64, 3, 7, 7)}

    def bn(prefix: str, c: int) -> None:
        for k in ("weight", "bias", "running_mean", "running_var"):
            spec[f"{prefix}.{k}"] = (c,)
        spec[f"{prefix}.num_batches_tracked"] = ()

    bn("bn1", 64)
    inplanes = 64
    for li, (planes, blocks) in enumerate(zip((64, 128, 256, 512), (3, 4, 6, 3)), start=1):
        for b in range(blocks):
            p = f"layer{li}.{b}"
            cin = inplanes if b == 0 else planes * 4
            spec[f"{p}.conv1.weight"] = (planes, cin, 1, 1)
            bn(f"{p}.bn1", planes)
            spec[f"{p}.conv2.weight"] = (planes, planes, 3, 3)
            bn(f"{p}.bn2", planes)
            spec[f"{p}.conv3.weight"] = (planes * 4, planes, 1, 1)
            bn(f"{p}.bn3", planes * 4)
            if b == 0:
                spec[f"{p}.downsample.0.weight"] = (planes * 4, inplanes, 1, 1)
                bn(f"{p}.downsample.1", planes * 4)
        inplanes = planes * 4
    if include_fc:
        spec["fc.weight"] = (1000, 2048)
        spec["fc.bias"] = (1000,)
    return spec


@pytest.fixture(scope="module")
def resnet_fc() -> ResNet50:
    """One randomly initialised ResNet-50 with head (construction costs ~0.5 s; tests only read it)."""
    return ResNet50(include_fc=True).eval()


@pytest.fixture(scope="module")
def resnet_enc() -> ResNet50Encoder:
    return ResNet50Encoder().eval()


def test_resnet50_state_dict_matches_torchvision_structure(resnet_fc, resnet_enc):
    net = resnet_fc
    sd = net.state_dict()
    spec = torchvision_resnet50_spec()
    assert len(spec) == 320
    assert list(sd.keys()) == list(spec.keys())  # same names in the same order
    assert {k: tuple(v.shape) for k, v in sd.items()} == spec
    # the published parameter count of torchvision's resnet50
    n_params = sum(p.numel() for p in net.parameters())
    assert n_params == 25_557_032
    assert len(list(net.parameters())) == 161
    assert sum(1 for k in sd if k.endswith("num_batches_tracked")) == 53
    # spot checks of a few names torchvision uses
    assert tuple(sd["layer4.2.bn3.running_var"].shape) == (2048,)
    assert tuple(sd["layer3.0.downsample.0.weight"].shape) == (1024, 512, 1, 1)
    assert tuple(sd["layer2.0.conv2.weight"].shape) == (128, 128, 3, 3)
    # the encoder drops only the ImageNet head
    enc = resnet_enc
    assert list(enc.state_dict().keys()) == list(torchvision_resnet50_spec(include_fc=False).keys())
    assert sum(p.numel() for p in enc.parameters()) == 25_557_032 - (1000 * 2048 + 1000)
    # v1.5: the stride sits in the 3x3 conv
    assert net.layer2[0].conv2.stride == (2, 2) and net.layer2[0].conv1.stride == (1, 1)


def _randomised_resnet(base: ResNet50, seed: int = 0) -> ResNet50:
    """A copy of `base` with non-trivial BN parameters and statistics (as a 'downloaded' file has)."""
    g = torch.Generator().manual_seed(seed)
    net = copy.deepcopy(base)
    with torch.no_grad():
        for k, v in net.state_dict().items():
            if k.endswith("num_batches_tracked"):
                v.fill_(7)
            elif k.endswith("running_var"):
                v.copy_(0.5 + torch.rand(v.shape, generator=g))
            elif v.dim() == 1:
                v.copy_(0.1 * torch.randn(v.shape, generator=g) + (1.0 if k.endswith("weight") else 0.0))
    return net.eval()


def test_resnet50_weights_round_trip(tmp_path, resnet_fc):
    src = _randomised_resnet(resnet_fc)
    path = tmp_path / "resnet50-test.pth"
    torch.save(src.state_dict(), path)  # torchvision's format: a plain state dict with fc
    enc = build_encoder({"name": "resnet50", "weights": str(path)}).eval()
    assert enc.out_dim == 2048 and enc.weights_path == path
    want = src.state_dict()
    got = enc.state_dict()
    assert set(got) == set(want) - {"fc.weight", "fc.bias"}
    assert all(torch.equal(got[k], want[k]) for k in got)
    x = torch.randn(2, 3, 64, 64, generator=torch.Generator().manual_seed(1))
    with torch.no_grad():  # channels-last vs plain layout: equal up to float32 summation order
        a, b = enc(x), src.features(x)
    assert torch.allclose(a, b, rtol=1e-5, atol=1e-5 * b.abs().max().item())
    # DataParallel prefixes, a {"state_dict": ...} wrapper and old files without num_batches_tracked
    old = {("module." + k): v for k, v in want.items() if not k.endswith("num_batches_tracked")}
    torch.save({"state_dict": old}, tmp_path / "old.pth")
    enc2 = ResNet50Encoder(weights=str(tmp_path / "old.pth"))
    assert torch.equal(enc2.state_dict()["layer4.2.conv3.weight"], want["layer4.2.conv3.weight"])
    assert int(enc2.state_dict()["bn1.num_batches_tracked"]) == 0


def test_resnet50_missing_or_mismatched_weights_raise_clear_errors(tmp_path, resnet_fc, resnet_enc):
    missing = tmp_path / "nope" / "resnet50.pth"
    with pytest.raises(FileNotFoundError) as info:
        build_encoder({"name": "resnet50", "weights": str(missing)})
    msg = str(info.value)
    assert "encoder.weights" in msg and "resnet50" in msg and "download.pytorch.org" in msg

    sd = dict(resnet_fc.state_dict())
    sd["layer9.0.conv1.weight"] = sd.pop("layer1.0.conv1.weight")
    sd["layer4.2.conv3.weight"] = torch.zeros(2048, 512, 3, 3)
    torch.save(sd, tmp_path / "bad.pth")
    with pytest.raises(ValueError) as info:
        load_resnet50_weights(resnet_enc, tmp_path / "bad.pth")  # raises before touching the model
    msg = str(info.value)
    assert "encoder.weights" in msg
    assert (
        "layer1.0.conv1.weight" in msg and "layer9.0.conv1.weight" in msg and "layer4.2.conv3.weight" in msg
    )

    torch.save(torch.zeros(3), tmp_path / "tensor.pth")
    with pytest.raises(ValueError, match="not a state dict"):
        load_resnet50_weights(resnet_enc, tmp_path / "tensor.pth")


def test_resnet50_preprocess_and_forward_shape(resnet_enc):
    enc = resnet_enc
    rgb = np.zeros((1, 128, 160, 3), np.uint8)
    rgb[..., 0] = round(0.485 * 255)
    x = enc.preprocess(rgb, np.ones((1, 128, 160), np.float32), np.ones((1, 128, 160), bool))
    assert x.shape == (1, 3, 256, 256) and x.dtype == torch.float32
    # the red channel holds ImageNet's mean red -> ~0; black green channel -> -mean/std
    assert x[0, 0].abs().max() < 0.01
    assert torch.allclose(x[0, 1], torch.full((256, 256), -0.456 / 0.224), atol=1e-5)
    with torch.no_grad():
        f = enc(x)
    assert f.shape == (1, 2048) and (f >= 0).all()  # pooled post-ReLU feature


def test_resnet50_masked_background_becomes_zero(resnet_enc, monkeypatch):
    enc = resnet_enc
    monkeypatch.setattr(enc, "mask_background", True)
    monkeypatch.setattr(enc, "resolution", 32)
    rgb = torch.randint(0, 256, (2, 32, 32, 3), dtype=torch.uint8)
    mask = torch.zeros(2, 32, 32, dtype=torch.bool)
    mask[:, 8:24, 8:24] = True
    x = enc.preprocess(rgb, None, mask)
    assert x[:, :, :4].abs().max() < 1e-6 and x[:, :, 10:20, 10:20].abs().max() > 0.1


def test_resnet50_freezing_keeps_frozen_stages_fixed():
    enc = ResNet50Encoder(trainable_layers=2)
    frozen = [enc.conv1, enc.bn1, enc.layer1, enc.layer2]
    assert all(not p.requires_grad for m in frozen for p in m.parameters())
    assert all(p.requires_grad for m in (enc.layer3, enc.layer4) for p in m.parameters())
    enc.train()
    assert not enc.layer1[0].bn1.training and enc.layer4[0].bn1.training
    before1 = enc.layer1[0].bn1.running_mean.clone()
    before4 = enc.layer4[0].bn1.running_mean.clone()
    enc(torch.randn(2, 3, 64, 64))
    assert torch.equal(enc.layer1[0].bn1.running_mean, before1)
    assert not torch.equal(enc.layer4[0].bn1.running_mean, before4)
    assert sum(p.requires_grad for p in ResNet50Encoder(freeze=True).parameters()) == 0
    with pytest.raises(ValueError, match="trainable_layers"):
        ResNet50Encoder(trainable_layers=6)


# ------------------------------------------------------------------------------------------------
# Small RGB-D encoder
# ------------------------------------------------------------------------------------------------


def test_small_encoder_batch_100_forward_backward():
    enc = build_encoder(group_config("encoder", "small"))
    assert isinstance(enc, SmallEncoder) and enc.in_channels == 4 and enc.out_dim == 128
    x = torch.randn(100, 4, enc.resolution, enc.resolution)
    f = enc(x)
    assert f.shape == (100, 128)
    f.pow(2).mean().backward()
    assert all(p.grad is not None and torch.isfinite(p.grad).all() for p in enc.parameters())
    # the channels-last fast path computes the same function
    plain = SmallEncoder(channels_last=False)
    plain.load_state_dict(enc.state_dict())
    enc.eval()
    plain.eval()
    with torch.no_grad():
        assert torch.allclose(enc(x[:8]), plain(x[:8]), atol=1e-5)
    avg = SmallEncoder(resolution=40, out_dim=64, head="avg", use_depth=False)
    assert avg(torch.randn(3, 3, 40, 40)).shape == (3, 64)
    with pytest.raises(ValueError, match="preprocess"):
        enc(torch.randn(2, 3, enc.resolution, enc.resolution))


def test_small_encoder_depth_channel_is_relative_to_object_median():
    enc = SmallEncoder(resolution=8, depth_scale=0.1, depth_clip=1.0, depth_background=1.0)
    depth = torch.full((2, 8, 8), 2.0)
    mask = torch.zeros(2, 8, 8, dtype=torch.bool)
    mask[:, 2:5, 2:5] = True  # 9 object pixels
    depth[0, 2:5, 2:5] = torch.tensor([0.50, 0.52, 0.54]).repeat(3, 1)  # median 0.52 m
    depth[1, 2:5, 2:5] = 1.0
    depth[1, 2, 2] = float("nan")  # invalid depth inside the mask -> background
    rgb = torch.full((2, 8, 8, 3), 128, dtype=torch.uint8)
    x = enc.preprocess(rgb, depth, mask)
    assert x.shape == (2, 4, 8, 8)
    d = x[:, 3]
    assert torch.allclose(d[0, 2, 2:5], torch.tensor([-0.2, 0.0, 0.2]), atol=1e-5)
    assert torch.allclose(d[1, 3:5, 3:5], torch.zeros(2, 2))
    assert d[1, 2, 2] == 1.0 and (d[:, 0] == 1.0).all()  # background
    assert (x[:, :3, 0] == 0).all() and (x[:, :3, 3, 3] != 0).all()  # masked RGB
    # downsampling keeps the channel layout; no mask = the whole image is the object
    enc2 = SmallEncoder(resolution=16)
    y = enc2.preprocess(np.zeros((3, 48, 48, 3), np.uint8), np.full((3, 48, 48), 0.7), None)
    assert y.shape == (3, 4, 16, 16) and torch.allclose(y[:, 3], torch.zeros(3, 16, 16))
    with pytest.raises(ValueError, match="depth"):
        enc2.preprocess(np.zeros((1, 16, 16, 3), np.uint8))


# ------------------------------------------------------------------------------------------------
# Classes and classifier
# ------------------------------------------------------------------------------------------------


def test_grasp_classes_and_multi_hot():
    assert NUM_CLASSES == 7 and GRASP_CLASSES[0] == "small_wrap" and GRASP_CLASSES[-1] == "pinch_grasp"
    assert class_index("Precision Sphere") == 4
    mh = multi_hot([["small_wrap", "pinch grasp"], [3]])
    assert mh.tolist() == [[1, 0, 0, 0, 0, 0, 1], [0, 0, 0, 1, 0, 0, 0]]
    with pytest.raises(KeyError):
        class_index("hook")


def _logits_from_probs(p):
    p = torch.as_tensor(p, dtype=torch.float64)
    return torch.log(p) - torch.log1p(-p)


def test_class_choice_respects_threshold_validity_and_seed():
    probs = [
        [0.1, 0.9, 0.2, 0.6, 0.3, 0.1, 0.4],  # valid {1, 3}
        [0.1, 0.2, 0.45, 0.3, 0.3, 0.1, 0.4],
    ]  # none valid -> most likely (2)
    logits = _logits_from_probs(probs).repeat(1000, 1)
    c = choose_classes(logits, mode="random", generator=torch.Generator().manual_seed(3))
    first, second = c[0::2], c[1::2]
    assert set(first.tolist()) == {1, 3}
    assert 400 < (first == 1).sum() < 600  # uniform between the two valid classes
    assert (second == 2).all()
    again = choose_classes(logits, mode="random", generator=torch.Generator().manual_seed(3))
    other = choose_classes(logits, mode="random", generator=torch.Generator().manual_seed(4))
    assert torch.equal(c, again) and not torch.equal(c, other)
    assert choose_classes(logits[:2], mode="most_likely").tolist() == [1, 2]
    clf = GraspTypeClassifier(16, class_choice="most_likely")
    assert clf(torch.randn(5, 16)).shape == (5, 7)
    assert clf.choose(logits[:2]).tolist() == [1, 2]
    assert set(
        clf.choose(logits, mode="random", generator=torch.Generator().manual_seed(0))[0::2].tolist()
    ) == {1, 3}
    with pytest.raises(ValueError, match="class_choice"):
        GraspTypeClassifier(16, class_choice="best")


def test_classification_loss_and_metrics_by_hand():
    logits = torch.tensor([[2.0, -1.0, 0.0], [-3.0, 1.0, 4.0]])
    y = torch.tensor([[1.0, 0.0, 1.0], [0.0, 0.0, 1.0]])
    p = torch.sigmoid(logits)
    want = -(y * torch.log(p) + (1 - y) * torch.log(1 - p)).mean()
    assert torch.allclose(classification_loss(logits, y), want)
    m = multilabel_metrics(logits, y)
    # predictions (p > 0.5): [1,0,0], [0,1,1]; tp=2, fp=1, fn=1
    assert m["accuracy"] == pytest.approx(4 / 6)
    assert m["precision"] == pytest.approx(2 / 3) and m["recall"] == pytest.approx(2 / 3)
    assert m["f1"] == pytest.approx(2 / 3) and m["exact_match"] == 0.0 and m["chosen_valid"] == 1.0


# ------------------------------------------------------------------------------------------------
# Generator
# ------------------------------------------------------------------------------------------------


def _rot_close(r1, r2, atol=1e-5):
    return torch.allclose(axis_angle_to_matrix(r1), axis_angle_to_matrix(r2), atol=atol)


def test_wrap_axis_angle_keeps_rotation_and_bounds_angle():
    g = torch.Generator().manual_seed(0)
    d = torch.randn(500, 3, generator=g, dtype=torch.float64)
    d = d / d.norm(dim=-1, keepdim=True)
    ang = torch.rand(500, 1, generator=g, dtype=torch.float64) * 3 * 2 * math.pi
    r = d * ang
    w = wrap_axis_angle(r)
    assert (w.norm(dim=-1) <= math.pi + 1e-9).all()
    assert _rot_close(w, r, atol=1e-9)
    small = ang[:, 0] <= math.pi
    assert torch.equal(w[small], r[small])
    # agrees with the matrix round trip away from the axis ambiguity at pi
    ok = w.norm(dim=-1) < math.pi - 1e-3
    assert torch.allclose(w[ok], matrix_to_axis_angle(axis_angle_to_matrix(r[ok])), atol=1e-6)
    assert torch.equal(wrap_axis_angle(torch.zeros(2, 3)), torch.zeros(2, 3))


def test_r0_sampling_helpers():
    g = torch.Generator().manual_seed(0)
    r_gt = matrix_to_axis_angle(axis_angle_to_matrix(torch.randn(2000, 3, generator=g)))
    r0 = sample_r0_train(r_gt, 0.2, generator=torch.Generator().manual_seed(1))
    assert (r0.norm(dim=-1) <= math.pi + 1e-5).all()
    keep = r_gt.norm(dim=-1) < math.pi - 1.5  # no wrapping: the noise is exactly additive
    noise = (r0 - r_gt)[keep]
    assert abs(noise.mean().item()) < 0.02 and noise.std().item() == pytest.approx(0.2, rel=0.1)
    assert torch.equal(r0, sample_r0_train(r_gt, 0.2, generator=torch.Generator().manual_seed(1)))
    rt = sample_r0_test(4000, generator=torch.Generator().manual_seed(2))
    assert rt.shape == (4000, 3) and (rt.norm(dim=-1) <= math.pi + 1e-5).all()
    # uniform on SO(3): the angle density is (1 - cos a) / pi, so E[angle] = pi/2 + 2/pi
    assert rt.norm(dim=-1).mean().item() == pytest.approx(math.pi / 2 + 2 / math.pi, abs=0.03)
    # axis directions isotropic
    assert (rt / rt.norm(dim=-1, keepdim=True)).mean(0).abs().max() < 0.05


def _gen_inputs(B, F, dtype=torch.float32, seed=0, max_angle=math.pi - 0.2):
    g = torch.Generator().manual_seed(seed)
    feature = torch.rand(B, F, generator=g, dtype=dtype)
    q_c = torch.rand(B, 7, generator=g, dtype=dtype)
    t_init = 0.05 * torch.randn(B, 3, generator=g, dtype=dtype)
    d = torch.randn(B, 3, generator=g, dtype=dtype)
    r0 = d / d.norm(dim=-1, keepdim=True) * torch.rand(B, 1, generator=g, dtype=dtype) * max_angle
    return feature, q_c, t_init, r0


def test_untrained_generator_returns_its_inputs_batch_100():
    cfg = group_config("model", "multifingan")
    from fingan.model import build_generator

    gen = build_generator(cfg.generator, 128)
    feature, q_c, t_init, r0 = _gen_inputs(100, 128)
    out = gen(feature, q_c, t_init, r0)
    assert out.q.shape == (100, 7) and out.t.shape == (100, 3) and out.r.shape == (100, 3)
    assert (out.q - q_c).abs().max() < 0.05  # rad
    assert (out.t - t_init).abs().max() < 0.005  # m
    assert (out.r - r0).abs().max() < 0.05  # rad
    assert (out.dq != 0).any()  # near zero, not dead
    assert torch.allclose(out.q, q_c + out.dq) and torch.allclose(out.t, t_init + out.dt)
    assert torch.allclose(out.r, r0 + out.dr)  # no wrapping needed below pi
    assert (out.r.norm(dim=-1) <= math.pi + 1e-5).all()
    # near pi the residual pushes past it: r stays a valid axis-angle of the same rotation
    r_edge = r0 / r0.norm(dim=-1, keepdim=True) * (math.pi - 1e-4)
    out = gen(feature, q_c, t_init, r_edge)
    assert (out.r.norm(dim=-1) <= math.pi + 1e-5).all()
    assert _rot_close(out.r, r_edge + out.dr, atol=1e-5)


def test_generator_options_spread_only_compose_and_6d():
    feature, q_c, t_init, r0 = _gen_inputs(100, 32)
    gen = GraspGenerator(32, hidden=64, n_blocks=1, joint_residual="spread", out_init_scale=0.3)
    out = gen(feature, q_c, t_init, r0)
    assert (out.dq[:, 1:] == 0).all() and (out.dq[:, 0] != 0).all()
    gen = GraspGenerator(
        32, hidden=64, n_blocks=1, rot_update="compose", rot_input="matrix6d", out_init_scale=0.3
    )
    out = gen(feature, q_c, t_init, r0)
    assert (out.r.norm(dim=-1) <= math.pi + 1e-5).all()
    assert torch.allclose(
        axis_angle_to_matrix(out.r), axis_angle_to_matrix(out.dr) @ axis_angle_to_matrix(r0), atol=1e-5
    )
    with pytest.raises(ValueError, match="rot_update"):
        GraspGenerator(32, rot_update="slerp")


def test_generator_gradcheck_float64_small():
    torch.manual_seed(0)
    gen = GraspGenerator(
        6, feature_proj=5, hidden=8, n_blocks=1, out_init_scale=0.5, delta_scale_t=1.0
    ).double()
    # r0 in both regimes: below pi (identity wrap) and far enough past it that r0 + dr wraps
    feature, q_c, t_init, r0 = _gen_inputs(4, 6, dtype=torch.float64, seed=1)
    r0 = r0.clone()
    r0[2:] = r0[2:] / r0[2:].norm(dim=-1, keepdim=True) * 4.0
    inputs = tuple(x.clone().requires_grad_(True) for x in (feature, q_c, t_init, r0))

    def f(*args):
        out = gen(*args)
        return out.q, out.t, out.r

    assert torch.autograd.gradcheck(f, inputs, eps=1e-6, atol=1e-6)
    # and with respect to the weights
    names = [n for n, _ in gen.named_parameters()]

    def g(*ps):
        out = torch.func.functional_call(gen, dict(zip(names, ps)), (feature, q_c, t_init, r0))
        return torch.cat([out.q, out.t, out.r], -1)

    params = tuple(p.detach().clone().requires_grad_(True) for p in gen.parameters())
    assert torch.autograd.gradcheck(g, params, eps=1e-6, atol=1e-6)


# ------------------------------------------------------------------------------------------------
# Critic and WGAN-GP
# ------------------------------------------------------------------------------------------------


def _linear_critic(w):
    w = torch.as_tensor(w, dtype=torch.float64)
    return lambda x: x @ w + 0.3


def test_gradient_penalty_linear_critics():
    g = torch.Generator().manual_seed(0)
    real = torch.randn(100, 13, generator=g, dtype=torch.float64)
    fake = torch.randn(100, 13, generator=g, dtype=torch.float64)
    w = torch.randn(13, generator=g, dtype=torch.float64)
    w = w / w.norm()
    gp1 = gradient_penalty(_linear_critic(w), real, fake, generator=torch.Generator().manual_seed(1))
    assert gp1.item() < 1e-10  # 1-Lipschitz with unit gradient everywhere
    gp2 = gradient_penalty(_linear_critic(2 * w), real, fake, generator=torch.Generator().manual_seed(1))
    assert gp2.item() == pytest.approx(1.0, abs=1e-9)  # (||2w|| - 1)^2 = 1
    gp_half = gradient_penalty(
        _linear_critic(0.5 * w), real, fake, generator=torch.Generator().manual_seed(1)
    )
    assert gp_half.item() == pytest.approx(0.25, abs=1e-9)


def test_gradient_penalty_matches_hand_computation_for_quadratic_critic():
    # D(x) = |x|^2 / 2 has grad x, so the penalty is mean((|x_hat| - 1)^2) at the interpolates
    g = torch.Generator().manual_seed(0)
    real = torch.randn(50, 4, generator=g, dtype=torch.float64)
    fake = 3 * torch.randn(50, 4, generator=g, dtype=torch.float64)
    gp = gradient_penalty(
        lambda x: 0.5 * (x * x).sum(-1), real, fake, generator=torch.Generator().manual_seed(5)
    )
    eps = torch.rand(50, 1, generator=torch.Generator().manual_seed(5), dtype=torch.float64)
    x_hat = eps * real + (1 - eps) * fake
    want = ((x_hat.norm(dim=-1) - 1) ** 2).mean()
    assert gp.item() == pytest.approx(want.item(), rel=1e-9)


def test_critic_shapes_losses_and_penalty_backprop():
    critic = GraspCritic()
    g = torch.Generator().manual_seed(0)
    q, t, r, t_init = (torch.randn(100, k, generator=g) for k in (7, 3, 3, 3))
    x = critic.grasp_features(q, t, r, t_init)
    assert x.shape == (100, 13) and torch.allclose(x[:, 7:10], (t - t_init) / 0.1)
    assert critic(x).shape == (100,)
    assert torch.allclose(critic.score(q, t, r, t_init), critic(x))
    assert GraspCritic(joints="spread").grasp_features(q, t, r, t_init).shape == (100, 7)
    assert GraspCritic(rotation="matrix6d").grasp_features(q, t, r, t_init).shape == (100, 16)
    fake = x + 0.5
    gp = gradient_penalty(critic, x, fake, generator=torch.Generator().manual_seed(0))
    assert gp.item() > 0
    loss = critic_loss(critic(x), critic(fake)) + 10 * gp
    loss.backward()
    assert all(p.grad is not None for p in critic.parameters())
    d_real, d_fake = torch.tensor([1.0, 3.0]), torch.tensor([-1.0, 0.0])
    assert critic_loss(d_real, d_fake).item() == pytest.approx(-0.5 - 2.0)
    assert generator_adversarial_loss(d_fake).item() == pytest.approx(0.5)
    # conditioned on the image feature
    cc = GraspCritic(context_dim=32)
    ctx = torch.randn(100, 32)
    assert cc(x, ctx).shape == (100,)
    assert gradient_penalty(cc, x, fake, generator=torch.Generator().manual_seed(0), context=ctx).item() > 0
    with pytest.raises(ValueError, match="condition_on_image"):
        cc(x)


# ------------------------------------------------------------------------------------------------
# The whole network from config
# ------------------------------------------------------------------------------------------------


def test_build_model_from_configs_and_sample():
    cfg_model = group_config("model", "multifingan")
    cfg_enc = group_config("encoder", "small")
    cfg_enc.resolution = 32
    model = build_model(cfg_model, cfg_enc).eval()
    assert isinstance(model, MultiFinGAN) and model.r0_sigma == 0.2
    images = model.encoder.preprocess(np.zeros((2, 32, 32, 3), np.uint8), np.ones((2, 32, 32)), None)
    t_init = torch.tensor([[0.0, 0.0, 0.05], [0.01, 0.0, 0.0]])
    with pytest.raises(RuntimeError, match="set_class_joints"):
        model.sample(images, t_init, 110)
    q_c = torch.linspace(0, 1, 49).reshape(7, 7)
    model.set_class_joints(q_c)
    with torch.no_grad():
        s = model.sample(images, t_init, 110, generator=torch.Generator().manual_seed(0))
    assert s["q"].shape == (220, 7) and s["t"].shape == (220, 3) and s["r"].shape == (220, 3)
    assert s["logits"].shape == (2, 7) and s["classes"].shape == (220,)
    valid = torch.sigmoid(s["logits"]) > 0.5
    for i in range(2):
        cls = s["classes"][i * 110 : (i + 1) * 110]
        allowed = valid[i].nonzero().flatten().tolist() or [int(s["logits"][i].argmax())]
        assert set(cls.tolist()) <= set(allowed)
    assert (s["q"] - q_c[s["classes"]]).abs().max() < 0.05
    assert (s["t"] - t_init.repeat_interleave(110, 0)).abs().max() < 0.005
    assert "class_joints" in model.state_dict()
    # conditioned critic from config; resnet50 encoder builds with 2048-d features
    cfg_model.critic.condition_on_image = True
    assert build_model(cfg_model, cfg_enc).critic.context_dim == cfg_enc.out_dim
    enc = build_encoder(group_config("encoder", "resnet50"))
    assert isinstance(enc, ResNet50Encoder) and enc.out_dim == 2048 and enc.resolution == 256
    with pytest.raises(ValueError, match="encoder.name"):
        build_encoder({"name": "vit"})
