"""PCT (Decision 9): FPS, kNN, the channel-last network against PCT_Pytorch's layout,
the checkpoint loader, shape points, freezing and the packaged weights."""

from __future__ import annotations

import itertools

import pytest
import torch
from torch.nn import functional

from star_retarget.errors import StarInputError
from star_retarget.model import ModelConfig, StarNet
from star_retarget.model.file import load_pct, save_model, save_pct
from star_retarget.model.pct import (
    PCT,
    Local_op,
    SA_Layer,
    encode_shape,
    farthest_point_sample,
    freeze,
    knn,
    pct_from_pytorch_state_dict,
    random_pct,
    sample_and_group,
    shape_points,
)


def _cloud(B: int = 2, N: int = 1024, seed: int = 0) -> torch.Tensor:
    g = torch.Generator().manual_seed(seed)
    return torch.rand(B, N, 3, generator=g) * 2 - 1


# ---------------------------------------------------------------- PCT_Pytorch, literally


def _conv_bn(conv, bn, x):  # (B, C, N) layout, as PCT_Pytorch
    return bn(functional.conv1d(x, conv.weight, conv.bias))


def _reference_group(npoint, nsample, xyz, points):
    """PCT_Pytorch's sample_and_group with the concatenated [g - c, c] features."""
    B = xyz.shape[0]
    fps = farthest_point_sample(xyz, npoint)
    rows = torch.arange(B)[:, None]
    new_xyz, new_points = xyz[rows, fps], points[rows, fps]
    d = torch.cdist(new_xyz, xyz)
    idx = d.topk(nsample, dim=-1, largest=False).indices
    grouped = points[torch.arange(B)[:, None, None], idx] - new_points[:, :, None]
    centre = new_points[:, :, None].expand(-1, -1, nsample, -1)
    return new_xyz, torch.cat([grouped, centre], dim=-1)


def _reference_local(op, x):
    b, n, s, d = x.shape
    x = x.permute(0, 1, 3, 2).reshape(-1, d, s)
    x = functional.relu(_conv_bn(op.conv1, op.bn1, x))
    x = functional.relu(_conv_bn(op.conv2, op.bn2, x))
    return functional.adaptive_max_pool1d(x, 1).view(b * n, -1).reshape(b, n, -1).permute(0, 2, 1)


def _reference_sa(sa, x):
    x_q = functional.conv1d(x, sa.q_conv.weight).permute(0, 2, 1)
    x_k = functional.conv1d(x, sa.q_conv.weight)
    x_v = functional.conv1d(x, sa.v_conv.weight, sa.v_conv.bias)
    attention = torch.bmm(x_q, x_k).softmax(dim=-1)
    attention = attention / (1e-9 + attention.sum(dim=1, keepdim=True))
    x_r = torch.bmm(x_v, attention)
    return x + functional.relu(_conv_bn(sa.trans_conv, sa.after_norm, x - x_r))


def _reference_feature(pct, points):
    x = points.permute(0, 2, 1)
    x = functional.relu(_conv_bn(pct.conv1, pct.bn1, x))
    x = functional.relu(_conv_bn(pct.conv2, pct.bn2, x)).permute(0, 2, 1)
    xyz, grouped = _reference_group(512, 32, points, x)
    f0 = _reference_local(pct.gather_local_0, grouped)
    _, grouped = _reference_group(256, 32, xyz, f0.permute(0, 2, 1))
    f1 = _reference_local(pct.gather_local_1, grouped)
    last = pct.pt_last
    x = functional.relu(_conv_bn(last.conv1, last.bn1, f1))
    x = functional.relu(_conv_bn(last.conv2, last.bn2, x))
    outs = []
    for sa in (last.sa1, last.sa2, last.sa3, last.sa4):
        x = _reference_sa(sa, x)
        outs.append(x)
    x = torch.cat([*outs, f1], dim=1)
    x = pct.conv_fuse(x)
    return functional.adaptive_max_pool1d(x, 1).view(points.shape[0], -1)


def test_local_op_matches_pct_grouping() -> None:
    # The first convolution splits [g - c, c] instead of concatenating it: same values.
    torch.manual_seed(0)
    op = Local_op(16, 12).double()
    xyz, features = _cloud(2, 64).double(), torch.randn(2, 64, 8, dtype=torch.float64)
    _, centre_idx, group_idx = sample_and_group(16, 8, xyz)
    _, grouped = _reference_group(16, 8, xyz, features)
    for train in (True, False):
        op.train(train)
        torch.testing.assert_close(  # float64, other summation order: 1e-12
            op(features, centre_idx, group_idx),
            _reference_local(op, grouped).permute(0, 2, 1),
            atol=1e-12,
            rtol=1e-12,
        )


def test_offset_attention_matches_pct_layout() -> None:
    torch.manual_seed(0)
    sa = SA_Layer(16).double().train()
    x = torch.randn(2, 16, 40, dtype=torch.float64)  # PCT's (B, C, N)
    torch.testing.assert_close(
        sa(x.transpose(1, 2)).transpose(1, 2), _reference_sa(sa, x), atol=1e-12, rtol=1e-12
    )


@pytest.mark.slow
def test_matches_pct_pytorch_layout_in_eval_and_train() -> None:
    pct = random_pct(3).double()
    # Non-trivial BatchNorm statistics, so eval mode is tested with them.
    for module in pct.modules():
        if isinstance(module, torch.nn.BatchNorm1d):
            module.running_mean.uniform_(-0.1, 0.1)
            module.running_var.uniform_(0.5, 1.5)
    points = _cloud(1).double()
    with torch.no_grad():
        # float64 and the same operations in another order: 1e-10 is far above the rounding.
        torch.testing.assert_close(
            pct.global_feature(points), _reference_feature(pct, points), atol=1e-10, rtol=1e-10
        )
        pct.train()  # batch statistics: the decomposed first Local_op conv is still exact
        torch.testing.assert_close(
            pct.global_feature(points), _reference_feature(pct, points), atol=1e-10, rtol=1e-10
        )


# ---------------------------------------------------------------- FPS and kNN


def test_fps_on_a_known_set() -> None:
    # A line 0, 1, 2, ..., 9 on x: from index 0 the farthest is 9, then 4 or 5 (4.5 away
    # from both picked ends: first index wins), then 2 (|2 - 0| = 2 = |2 - 4|, first), ...
    xyz = torch.zeros(1, 10, 3)
    xyz[0, :, 0] = torch.arange(10.0)
    assert farthest_point_sample(xyz, 4).tolist() == [[0, 9, 4, 2]]


def test_fps_picks_the_farthest_each_time() -> None:
    xyz = _cloud(1, 200, seed=4)
    chosen = farthest_point_sample(xyz, 20)[0]
    assert chosen[0] == 0 and len(set(chosen.tolist())) == 20
    for i in range(1, 20):
        d = torch.cdist(xyz[0], xyz[0, chosen[:i]]).min(dim=1).values
        assert d[chosen[i]] == d.max()


def test_knn_returns_the_nearest_including_the_centre() -> None:
    xyz = _cloud(1, 300, seed=5)
    centres = xyz[:, :7]
    idx = knn(16, xyz, centres)
    d = torch.cdist(centres[0], xyz[0])
    for s in range(7):
        assert set(idx[0, s].tolist()) == set(d[s].topk(16, largest=False).indices.tolist())
        assert s in idx[0, s].tolist()


# ---------------------------------------------------------------- loading and saving


def _pytorch_state(pct: PCT) -> dict[str, torch.Tensor]:
    """What PCT_Pytorch's DataParallel checkpoint holds: tied k_conv, `module.` prefix."""
    state = {}
    for key, value in pct.state_dict().items():
        state[f"module.{key}"] = value.clone()
        if ".q_conv." in key:
            state[f"module.{key.replace('.q_conv.', '.k_conv.')}"] = value.clone()
    return state


def test_pct_pytorch_checkpoint_loads() -> None:
    source = random_pct(7)
    loaded = pct_from_pytorch_state_dict(_pytorch_state(source))
    for (k, a), (_, b) in zip(
        source.state_dict().items(), loaded.state_dict().items(), strict=True
    ):
        assert torch.equal(a, b), k
    assert not loaded.training and not any(p.requires_grad for p in loaded.parameters())


@pytest.mark.parametrize("defect", ["untied", "missing", "shape"])
def test_bad_pct_pytorch_checkpoint_is_rejected(defect: str) -> None:
    state = _pytorch_state(random_pct(7))
    if defect == "untied":
        state["module.pt_last.sa2.k_conv.weight"] += 1.0
    elif defect == "missing":
        del state["module.conv_fuse.0.weight"]
    else:
        state["module.conv1.weight"] = torch.zeros(64, 4, 1)
    with pytest.raises(ValueError, match=r"tied|missing|shape"):
        pct_from_pytorch_state_dict(state)


def test_safetensors_round_trip(tmp_path) -> None:
    pct = random_pct(1)
    path = tmp_path / "pct.safetensors"
    save_pct(path, pct, {"generator_seed": 5}, torch.float32)
    loaded, metadata = load_pct(path)
    assert metadata["generator_seed"] == 5 and metadata["dtype"] == "torch.float32"
    head = ("linear", "bn6", "bn7")
    for key, value in pct.state_dict().items():
        if not key.startswith(head):
            assert torch.equal(loaded.state_dict()[key], value), key


def test_not_a_pct_file_is_rejected(tmp_path) -> None:
    path = tmp_path / "junk.safetensors"
    path.write_bytes(b"not safetensors")
    with pytest.raises(StarInputError, match="not a readable safetensors file"):
        load_pct(path)
    save_model(path, StarNet(ModelConfig()), random_pct(0), {}, {})
    with pytest.raises(StarInputError, match="not a star-pct-encoder file"):
        load_pct(path)


# ---------------------------------------------------------------- points and freezing


def test_shape_points_draw_centre_and_scale() -> None:
    g = torch.Generator().manual_seed(0)
    vertices = torch.rand(5000, 3, generator=g, dtype=torch.float64) * 180.0
    points = shape_points(vertices, torch.Generator().manual_seed(1))
    again = shape_points(vertices, torch.Generator().manual_seed(1))
    other = shape_points(vertices, torch.Generator().manual_seed(2))
    assert points.shape == (1024, 3)
    assert torch.equal(points, again) and not torch.equal(points, other)
    # Every point is a distinct vertex, minus the centroid of ALL vertices, x 0.007.
    recovered = points / 0.007 + vertices.mean(dim=0)
    d = torch.cdist(recovered, vertices, compute_mode="donot_use_mm_for_euclid_dist").min(dim=1)
    assert d.values.max() < 1e-9  # float64 round trip of cm values below 180
    assert len(set(d.indices.tolist())) == 1024
    with pytest.raises(ValueError, match="1024"):
        shape_points(vertices[:100], g)


def test_encode_shape_is_frozen_and_deterministic() -> None:
    pct = random_pct(0)
    points = _cloud(1)[0]
    feature = encode_shape(pct, points)
    assert feature.shape == (1024,) and not feature.requires_grad
    assert torch.equal(feature, encode_shape(pct, points))
    batch = encode_shape(pct, torch.stack([points, points.flip(0)]))
    assert batch.shape == (2, 1024)
    torch.testing.assert_close(batch[0], feature)  # eval mode: samples do not interact
    with pytest.raises(ValueError, match="frozen"):
        encode_shape(PCT(), points)  # training mode, trainable
    assert freeze(PCT()).training is False


def test_head_gives_40_logits() -> None:
    assert random_pct(0)(_cloud(1)).shape == (1, 40)


def test_random_pct_is_seeded_and_leaves_the_global_generator() -> None:
    state = torch.random.get_rng_state()
    a, b = random_pct(4), random_pct(4)
    assert torch.equal(torch.random.get_rng_state(), state)
    for p, q in itertools.zip_longest(a.parameters(), b.parameters()):
        assert torch.equal(p, q)


def test_packaged_weights_are_frozen_pct_with_their_seed() -> None:
    from importlib import resources

    path = resources.files("star_retarget.model") / "weights" / "pct_shape_v1.safetensors"
    assert path.is_file() and path.stat().st_size <= 6 * 2**20  # the packaging budget
    pct, metadata = load_pct()
    assert metadata["generator_seed"] == "0" and metadata["dtype"] == "torch.float16"
    assert not pct.training and not any(p.requires_grad for p in pct.parameters())
    assert all(t.dtype == torch.float32 for t in pct.state_dict().values() if t.is_floating_point())
