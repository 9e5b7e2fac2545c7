"""StarNet (Decision 3): shapes, the three spec tests, equivariance, masking, gradients."""

from __future__ import annotations

from dataclasses import replace

import pytest
import torch
from torch import nn

from star_retarget.core import LIMB_JOINTS
from star_retarget.geometry import quat_angle, quat_inverse, quat_mul, quat_normalize
from star_retarget.model import ModelConfig, StarNet
from star_retarget.model.star import Attn, Dropout

NON_LIMB = [j for j in range(22) if j not in LIMB_JOINTS]


def _inputs(B: int = 2, T: int = 7, seed: int = 0, dtype: torch.dtype = torch.float32):
    g = torch.Generator().manual_seed(seed)
    q = quat_normalize(torch.randn(B, T, 22, 4, generator=g, dtype=dtype))
    shape_a = torch.randn(B, 1024, generator=g, dtype=dtype)
    shape_b = torch.randn(B, 1024, generator=g, dtype=dtype)
    return q, shape_a, shape_b


def _raw_output(net: StarNet, *inputs: torch.Tensor) -> torch.Tensor:
    """The decoder's output o (before decoding) on one forward pass."""
    seen = []
    hook = net.decoder.register_forward_hook(lambda _module, _args, o: seen.append(o))
    try:
        net(*inputs)
    finally:
        hook.remove()
    return seen[0]


def _random_stats(seed: int = 1, dtype: torch.dtype = torch.float32):
    g = torch.Generator().manual_seed(seed)
    mean = torch.randn(22, 4, generator=g, dtype=dtype) * 0.3
    mean[:, 0] += 0.8
    std = torch.rand(22, 4, generator=g, dtype=dtype) * 0.4 + 0.05
    return mean, std


def _net(config: ModelConfig | None = None, seed: int = 0) -> StarNet:
    torch.manual_seed(seed)
    net = StarNet(config or ModelConfig())
    net.set_quat_stats(*_random_stats())
    return net.eval()


def test_shapes_on_train_and_test_window_lengths() -> None:
    net = _net()
    for T in (60, 120):
        q, sa, sb = _inputs(B=1, T=T)
        with torch.no_grad():
            assert _raw_output(net, q, sa, sb).shape == (1, T, 10, 4)
            assert net(q, sa, sb).shape == (1, T, 22, 4)


def test_non_limb_joints_are_q_a_exactly() -> None:
    # Decision 3 test (a): any input, including non-unit and training-mode (dropout) passes.
    net = _net().train()
    q, sa, sb = _inputs(B=3, T=5, seed=3)
    q = q * torch.linspace(0.5, 2.0, 22)[:, None]
    q_b = net(q, sa, sb)
    assert torch.equal(q_b[:, :, NON_LIMB], q[:, :, NON_LIMB])
    assert not torch.allclose(q_b[:, :, list(LIMB_JOINTS)], q[:, :, list(LIMB_JOINTS)])


def test_identity_decoder_output_gives_copy() -> None:
    # Decision 3 test (b): o = (identity - mean[limb]) / std[limb] decodes to ΔQ = identity.
    net = _net().double()
    q, sa, sb = _inputs(dtype=torch.float64)
    mean, std = net.quat_mean[list(LIMB_JOINTS)], net.quat_std[list(LIMB_JOINTS)]
    identity = torch.tensor([1.0, 0.0, 0.0, 0.0], dtype=torch.float64)
    with torch.no_grad():
        net.decoder.out.weight.zero_()
        net.decoder.out.bias.copy_(((identity - mean) / std).reshape(-1))
        q_b = net(q, sa, sb)
    # o * std + mean recovers the identity to a few float64 ulps, hence atol 1e-12.
    torch.testing.assert_close(q_b, q, atol=1e-12, rtol=0.0)


def test_zero_output_decodes_to_normalised_mean() -> None:
    net = _net()
    o = torch.zeros(1, 1, 10, 4)
    expected = quat_normalize(net.quat_mean[list(LIMB_JOINTS)])
    torch.testing.assert_close(net.decode_delta(o)[0, 0], expected)


def test_dropout_rate_scale_seed_and_eval() -> None:
    x = torch.ones(1000, 1001)  # an odd count: the last 64-bit word is part used
    drop = Dropout(0.2).train()
    torch.manual_seed(0)
    y = drop(x)
    dropped = float((y == 0).float().mean())
    assert abs(dropped - 0.2) < 0.002  # 1,001,000 draws: the rate's sd is 0.0004
    assert torch.equal(y.unique(), torch.tensor([0.0, 1.25]))
    # Each int16 lane of a word is used: no lane is kept or dropped always.
    lanes = (y.flatten()[:1_000_000] == 0).view(-1, 4).float().mean(0)
    assert bool(((lanes - 0.2).abs() < 0.004).all()), lanes
    torch.manual_seed(0)
    assert torch.equal(drop(x), y)  # seeded like nn.Dropout
    assert not torch.equal(drop(x), drop(x))  # a fresh mask per call
    assert drop.eval()(x) is x and Dropout(0.0).train()(x) is x
    with pytest.raises(ValueError, match="dropout"):
        Dropout(1.0)


def test_parameter_and_buffer_counts() -> None:
    # Decision 3 test (c): the released [C] checkpoint's sizes.
    net = StarNet(ModelConfig())
    assert sum(p.numel() for p in net.parameters() if p.requires_grad) == 376_224
    bn_buffers = sum(
        b.numel() for m in net.modules() if isinstance(m, nn.BatchNorm1d) for b in m.buffers()
    )
    assert bn_buffers == 104
    assert net.quat_mean.shape == net.quat_std.shape == (22, 4)
    assert {"quat_mean", "quat_std"} <= set(net.state_dict())


def test_attention_uses_full_width_scale_and_contiguous_heads() -> None:
    torch.manual_seed(0)
    attn = Attn(8, 8, heads=2, dropout=0.0)
    x = torch.randn(3, 5, 8)
    q, k, v = attn.qkv(x).split(8, dim=-1)
    heads = []
    for h in range(2):
        sl = slice(4 * h, 4 * h + 4)
        w = torch.softmax(q[..., sl] @ k[..., sl].transpose(1, 2) * 8**-0.5, dim=-1)
        heads.append(w @ v[..., sl])
    expected = attn.proj(torch.cat(heads, dim=-1))
    torch.testing.assert_close(attn(x), expected)


def test_temporal_layer_is_permutation_equivariant() -> None:
    net = _net()
    q, sa, sb = _inputs(B=2, T=9, seed=5)
    perm = torch.randperm(9, generator=torch.Generator().manual_seed(0))
    with torch.no_grad():
        out = net(q, sa, sb)
        out_perm = net(q[:, perm], sa, sb)
    # float32 sums in a different order: 1e-5 is ~100 ulps at these magnitudes.
    torch.testing.assert_close(out_perm, out[:, perm], atol=1e-5, rtol=1e-5)


def test_temporal_pe_breaks_equivariance() -> None:
    net = _net(ModelConfig(temporal_pe=True))
    q, sa, sb = _inputs(B=1, T=9, seed=5)
    perm = torch.arange(8, -1, -1)
    with torch.no_grad():
        assert not torch.allclose(net(q[:, perm], sa, sb), net(q, sa, sb)[:, perm], atol=1e-4)


def test_padded_frames_do_not_change_valid_frames() -> None:
    net = _net()
    q, sa, sb = _inputs(B=2, T=12, seed=7)
    mask = torch.ones(2, 12, dtype=torch.bool)
    mask[0, 8:] = False
    noisy = q.clone()
    noisy[0, 8:] = quat_normalize(torch.randn(4, 22, 4))
    with torch.no_grad():
        out = net(q, sa, sb, mask)
        out_noisy = net(noisy, sa, sb, mask)
        alone = net(q[:1, :8], sa[:1], sb[:1])
    assert torch.equal(out_noisy[0, :8], out[0, :8])
    assert torch.equal(out_noisy[1], out[1])
    # A padded 12-frame clip gives the 8-frame clip's output (same sums, other lengths).
    torch.testing.assert_close(out[0, :8], alone[0], atol=1e-5, rtol=1e-5)


def test_gradients_are_finite_and_reach_every_parameter() -> None:
    net = _net().train()
    q, sa, sb = _inputs(B=1, T=4, seed=9)
    net(q, sa, sb).square().sum().backward()
    for name, p in net.named_parameters():
        assert p.grad is not None, name
        assert torch.isfinite(p.grad).all(), name
    assert net.decoder.out.weight.grad.abs().sum() > 0


def test_bfloat16_products_keep_float32_parameters_and_stay_close() -> None:
    net = _net()
    q, sa, sb = _inputs(B=2, T=5, seed=4)
    full = net(q, sa, sb)
    net.set_matmul_dtype(torch.bfloat16)
    low = net(q, sa, sb)
    assert low.dtype == torch.float32 and not torch.equal(low, full)  # the products changed
    assert (low - full).abs().max() < 0.05  # unit quaternions; bf16 keeps 8 bits of mantissa
    low.square().sum().backward()
    for name, p in net.named_parameters():
        assert p.dtype == torch.float32 and p.grad is not None and p.grad.dtype == p.dtype, name
    net.set_matmul_dtype(None)
    assert torch.equal(net(q, sa, sb), full)  # back to nn.Linear bit for bit


def test_bfloat16_products_keep_the_mlp_hidden_layer_in_bfloat16() -> None:
    # Between two products the activations stay bfloat16 (no cast out and back in); what
    # reaches the residual stream, the attention and the decoder's output is float32.
    net = _net()
    net.set_matmul_dtype(torch.bfloat16)
    expected = {
        "spatial_encoder.layer.mlp.fc1": torch.bfloat16,
        "spatial_encoder.layer.mlp.fc2": torch.float32,
        "spatial_encoder.layer.attn.qkv": torch.float32,
        "decoder.joint": torch.bfloat16,
        "decoder.per_joint": torch.float32,
    }
    seen = {}
    for name in expected:
        module = net.get_submodule(name)
        module.register_forward_hook(lambda m, i, o, name=name: seen.update({name: o.dtype}))
    net(*_inputs(B=1, T=3, seed=2))
    assert seen == expected


def test_identity_decoder_bias_flag_starts_near_copy() -> None:
    net = _net(ModelConfig(identity_decoder_bias=True))
    with torch.no_grad():
        net.decoder.out.weight.zero_()
        q, sa, sb = _inputs()
        torch.testing.assert_close(net(q, sa, sb), q, atol=1e-5, rtol=0.0)


def test_rot6d_flag_decodes_6d_rotations() -> None:
    net = _net(ModelConfig(use_rot6d=True, identity_decoder_bias=True))
    q, sa, sb = _inputs()
    with torch.no_grad():
        assert _raw_output(net, q, sa, sb).shape == (2, 7, 10, 6)
        net.decoder.out.weight.zero_()
        torch.testing.assert_close(net(q, sa, sb), q, atol=1e-6, rtol=0.0)


@pytest.mark.parametrize(
    ("q_shape", "feature_shape", "mask", "message"),
    [
        ((2, 5, 21, 4), (2, 1024), None, "q_a must be"),
        ((2, 5, 22, 4), (2, 512), None, "shape_a must be"),
        ((2, 5, 22, 4), (2, 1024), torch.ones(2, 5), "mask must be"),
        ((2, 5, 22, 4), (2, 1024), torch.zeros(2, 5, dtype=torch.bool), "at least one"),
    ],
)
def test_bad_inputs_raise(q_shape, feature_shape, mask, message) -> None:
    net = _net()
    with pytest.raises(ValueError, match=message):
        net(torch.randn(q_shape), torch.randn(feature_shape), torch.randn(2, 1024), mask)


def test_config_rejects_inconsistent_sizes() -> None:
    with pytest.raises(ValueError, match="16 x token_channels"):
        ModelConfig(shape_feature_dim=512)
    with pytest.raises(ValueError, match="divisible"):
        ModelConfig(spatial_heads=3)
    with pytest.raises(ValueError, match="dropout"):
        ModelConfig(dropout=1.0)


def _descriptor_net(seed: int = 0) -> StarNet:
    net = _net(ModelConfig(shape_encoder="descriptor", shape_feature_dim=11), seed)
    g = torch.Generator().manual_seed(5)
    net.set_shape_stats(torch.rand(11, generator=g) * 0.2, torch.rand(11, generator=g) * 0.05)
    return net


def test_descriptor_encoder_uses_the_target_descriptor_and_reads_zero_as_no_mesh() -> None:
    net = _descriptor_net()
    q, _, _ = _inputs()
    g = torch.Generator().manual_seed(2)
    shape_a, shape_b = torch.rand(2, 11, generator=g) * 0.2, torch.rand(2, 11, generator=g) * 0.2
    out = net(q, shape_a, shape_b)
    # The ablation as a test: another target build changes Q_B on the limb joints only.
    moved = net(q, shape_a, shape_b * 1.3)
    assert (out[:, :, list(LIMB_JOINTS)] - moved[:, :, list(LIMB_JOINTS)]).abs().max() > 1e-3
    assert torch.equal(out[:, :, NON_LIMB], moved[:, :, NON_LIMB])
    # A zero descriptor (mesh-less source, Decision 6) is the standardised zero input.
    tokens = net.shape_encoder(torch.zeros(1, 11))
    assert torch.isfinite(tokens).all()
    encoder = net.shape_encoder
    assert torch.allclose(tokens, encoder.layer(encoder.tokens(torch.relu(encoder.hidden(
        torch.zeros(1, 11)))).view(1, 22, 64)))  # fmt: skip


def test_shape_stats_need_the_descriptor_encoder_and_finite_values() -> None:
    with pytest.raises(ValueError, match="shape_encoder = 'descriptor'"):
        _net().set_shape_stats(torch.zeros(11), torch.ones(11))
    with pytest.raises(ValueError, match="finite"):
        _descriptor_net().set_shape_stats(torch.full((11,), float("nan")), torch.ones(11))
    with pytest.raises(ValueError, match="shape_encoder must be"):
        ModelConfig(shape_encoder="voxels")  # type: ignore[arg-type]


def _gain_net() -> StarNet:
    torch.manual_seed(0)
    net = StarNet(ModelConfig(shape_encoder="descriptor", shape_feature_dim=3, build_gain=True))
    net.set_quat_stats(*_random_stats())
    net.set_shape_stats(torch.full((3,), 0.05), torch.full((3,), 0.01))
    return net.eval()


def test_a_new_build_gain_is_one_and_changes_nothing() -> None:
    net = _gain_net()
    plain = StarNet(replace(net.config, build_gain=False)).eval()
    plain.load_state_dict({k: v for k, v in net.state_dict().items() if not k.startswith("gain.")})
    q, _, _ = _inputs()
    shape_a, shape_b = torch.full((2, 3), 0.05), torch.tensor([[0.04] * 3, [0.09] * 3])
    torch.testing.assert_close(net.build_gains(shape_b), torch.ones(2))
    torch.testing.assert_close(net(q, shape_a, shape_b), plain(q, shape_a, shape_b))


def test_the_build_gain_scales_each_targets_residual_angle_by_its_gain() -> None:
    net = _gain_net()
    with torch.no_grad():
        net.gain.linear.weight.fill_(0.5)  # a broader build gets a larger gain
    q, _, _ = _inputs()
    shape_a, shape_b = torch.full((2, 3), 0.05), torch.tensor([[0.04] * 3, [0.09] * 3])
    gains = net.build_gains(shape_b)
    assert 0 < gains[0] < 1 < gains[1] < 2
    o = _raw_output(net, q, shape_a, shape_b)
    angle = quat_angle(net.decode_delta(o))  # (B, T, 10)
    out = net(q, shape_a, shape_b)[:, :, list(LIMB_JOINTS)]
    scaled = quat_angle(quat_mul(quat_inverse(q[:, :, list(LIMB_JOINTS)]), out))
    torch.testing.assert_close(scaled, angle * gains[:, None, None], atol=1e-4, rtol=1e-4)
    # A mesh-less target (zero descriptor) reads the standardised zero: g = 2 σ(c).
    torch.testing.assert_close(net.build_gains(torch.zeros(1, 3)), torch.ones(1))


def test_a_build_gain_needs_the_descriptor() -> None:
    with pytest.raises(ValueError, match="build_gain reads the build descriptor"):
        ModelConfig(build_gain=True)
