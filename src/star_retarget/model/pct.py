"""The dense shape encoder of Decision 9: PCT (Guo et al. 2021) in pure torch, frozen.

The classification network of PCT_Pytorch as STaR's [C] uses it: point embedding, two
sample-and-group stages (farthest point sampling, k nearest neighbours, ``Local_op``), four
offset-attention layers (``Point_Transformer_Last``), ``conv_fuse`` and a max over points,
which is the (B, 1024) global feature STaR feeds to its shape tokens. The 40-way head exists
for pretraining only (``train/shape_set.py``, ``train/pretrain_shape.py``).

Module and parameter names are PCT_Pytorch's, so its checkpoints load after stripping the
DataParallel ``module.`` prefix (``pct_from_pytorch_state_dict``). Points are (B, N, 3) here;
PCT_Pytorch's own forward takes (B, 3, N).

Frozen use (Decision 9): ``freeze`` puts the network in eval mode (BatchNorm running
statistics) with no gradients, and ``encode_shape`` refuses a network that is not frozen.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping

import torch
from torch import Tensor, nn
from torch.nn import functional

__all__ = [
    "PCT",
    "PCT_SCALE",
    "SHAPE_SEED",
    "encode_shape",
    "encode_vertices",
    "encoder_state",
    "farthest_point_sample",
    "freeze",
    "knn",
    "pct_from_pytorch_state_dict",
    "random_pct",
    "sample_and_group",
    "shape_points",
]

NUM_POINTS = 1024  # points per character (Decision 9)
PCT_SCALE = 0.007  # [C]: centred cm x 0.007; a 186 cm character spans about +-0.65
SHAPE_SEED = 42  # Decision 5: the test-time PCT point draw is fixed ([C] seed 42)
NUM_CLASSES = 40  # the pretraining head, as ModelNet40


def square_distance(src: Tensor, dst: Tensor) -> Tensor:
    """Squared distances, PCT's expansion |s|² + |d|² - 2 s·d. (B, N, C), (B, M, C) -> (B, N, M)."""
    dist = -2.0 * src @ dst.transpose(1, 2)
    dist += (src * src).sum(-1)[:, :, None]
    dist += (dst * dst).sum(-1)[:, None, :]
    return dist


def farthest_point_sample(xyz: Tensor, npoint: int) -> Tensor:
    """Farthest point sampling as pointnet2_ops: start at index 0, then repeatedly the point
    farthest from the chosen set (first index on ties).

    Args:
        xyz: (B, N, 3) points.
        npoint: how many to choose, <= N.
    Returns:
        (B, npoint) long indices into N.
    """
    B, N, _ = xyz.shape
    if not 0 < npoint <= N:
        raise ValueError(f"npoint must be in [1, {N}], got {npoint}")
    chosen = torch.zeros(B, npoint, dtype=torch.long, device=xyz.device)
    nearest = torch.full((B, N), float("inf"), dtype=xyz.dtype, device=xyz.device)
    rows = torch.arange(B, device=xyz.device)
    farthest = torch.zeros(B, dtype=torch.long, device=xyz.device)
    for i in range(npoint):
        chosen[:, i] = farthest
        d = (xyz - xyz[rows, farthest][:, None]).square().sum(-1)  # (B, N)
        nearest = torch.minimum(nearest, d)
        farthest = nearest.argmax(-1)
    return chosen


Sampler = Callable[[Tensor, int], Tensor]
"""(B, N, 3) points, npoint -> (B, npoint) long indices of the sampled centres."""


def knn(k: int, xyz: Tensor, centres: Tensor) -> Tensor:
    """Indices of the k nearest points of each centre, the centre itself included.

    (B, N, 3) points, (B, S, 3) centres -> (B, S, k) long, in no particular order (PCT
    max-pools over them).
    """
    return square_distance(centres, xyz).topk(k, dim=-1, largest=False, sorted=False).indices


def _gather(points: Tensor, idx: Tensor) -> Tensor:
    """points (B, N, C) at idx (B, ...) -> (B, ..., C)."""
    B = points.shape[0]
    rows = torch.arange(B, device=points.device).view(B, *([1] * (idx.ndim - 1)))
    return points[rows, idx]


def sample_and_group(
    npoint: int, nsample: int, xyz: Tensor, sample: Sampler = farthest_point_sample
) -> tuple[Tensor, Tensor, Tensor]:
    """PCT's ``sample_and_group`` as indices: FPS centres and their kNN groups.

    PCT groups the features as [neighbour - centre, centre] (2D channels) per neighbour;
    ``Local_op`` applies that grouping inside its first convolution (see there), so only the
    indices are made here. The ball radius of PCT_Pytorch's signature is unused there (kNN
    replaced the ball query), so it is not an argument.

    Args:
        npoint: number of centres S.
        nsample: neighbours per centre k.
        xyz: (B, N, 3) positions.
        sample: the centre sampler, ``farthest_point_sample`` or an equal form of it (the
            ONNX export's loop, ``model.onnx_export``).
    Returns:
        (B, S, 3) centre positions, (B, S) centre indices and (B, S, k) neighbour indices.
    """
    centre_idx = sample(xyz, npoint)
    centres = _gather(xyz, centre_idx)
    return centres, centre_idx, knn(nsample, xyz, centres)


def pointwise(conv: nn.Conv1d, bn: nn.BatchNorm1d, x: Tensor) -> Tensor:
    """A kernel-1 ``conv`` then ``bn`` on channel-last features: (..., C_in) -> (..., C_out).

    Equal to PCT's (B, C, N) convolution and BatchNorm (statistics over every point), as one
    matrix product, because mkldnn's kernel-1 convolutions took most of PCT's time on the CPU.
    """
    y = functional.linear(x, conv.weight[:, :, 0], conv.bias)
    return bn(y.reshape(-1, y.shape[-1])).view(y.shape)


class Local_op(nn.Module):  # noqa: N801 - PCT_Pytorch's name, kept for its checkpoint keys
    """Two k1 convolutions (no bias) + BatchNorm + ReLU per neighbour, then max over the group."""

    def __init__(self, in_channels: int, out_channels: int) -> None:
        super().__init__()
        self.conv1 = nn.Conv1d(in_channels, out_channels, kernel_size=1, bias=False)
        self.conv2 = nn.Conv1d(out_channels, out_channels, kernel_size=1, bias=False)
        self.bn1 = nn.BatchNorm1d(out_channels)
        self.bn2 = nn.BatchNorm1d(out_channels)

    def forward(self, features: Tensor, centre_idx: Tensor, group_idx: Tensor) -> Tensor:
        """Grouped features -> (B, S, out_channels), max over each group.

        PCT's first convolution sees g_j - c and c for neighbour j of centre c; with its weight
        split as [W_a | W_b], W_a (g_j - c) + W_b c = W_a g_j + (W_b - W_a) c. Both products are
        taken once per point and once per centre, then gathered: the same values as PCT's
        (B, S, k, 2D) concatenation, without it.

        Args:
            features: (B, N, D) per-point features.
            centre_idx: (B, S) centres, from ``sample_and_group``.
            group_idx: (B, S, k) neighbours of each centre.
        """
        D = features.shape[-1]
        w = self.conv1.weight[:, :, 0]
        w_a, w_b = w[:, :D], w[:, D:]
        per_point = features @ w_a.T  # (B, N, C)
        per_centre = _gather(features, centre_idx) @ (w_b - w_a).T  # (B, S, C)
        y = _gather(per_point, group_idx) + per_centre[:, :, None]  # (B, S, k, C)
        x = functional.relu(self.bn1(y.reshape(-1, y.shape[-1])).view(y.shape))
        x = functional.relu(pointwise(self.conv2, self.bn2, x))
        return x.amax(dim=2)


class SA_Layer(nn.Module):  # noqa: N801 - PCT_Pytorch's name, kept for its checkpoint keys
    """Offset attention (Decision 9): q and k share one k1 convolution, no scaling.

    A = softmax(qᵀk) over the last axis, then divided by (1e-9 + its column sums);
    x_r = v·A; x <- x + ReLU(BN(trans_conv(x - x_r))).
    """

    def __init__(self, channels: int) -> None:
        super().__init__()
        self.q_conv = nn.Conv1d(channels, channels // 4, 1, bias=False)  # also k (shared)
        self.v_conv = nn.Conv1d(channels, channels, 1)
        self.trans_conv = nn.Conv1d(channels, channels, 1)
        self.after_norm = nn.BatchNorm1d(channels)

    def forward(self, x: Tensor) -> Tensor:
        """(B, N, C) channel-last -> (B, N, C)."""
        qk = functional.linear(x, self.q_conv.weight[:, :, 0])  # (B, N, C/4)
        attention = (qk @ qk.transpose(1, 2)).softmax(dim=-1)  # (B, N, N), rows i, columns j
        attention = attention / (1e-9 + attention.sum(dim=1, keepdim=True))
        v = functional.linear(x, self.v_conv.weight[:, :, 0], self.v_conv.bias)
        x_r = attention.transpose(1, 2) @ v  # PCT's v (C, N) @ A, channel-last
        return x + functional.relu(pointwise(self.trans_conv, self.after_norm, x - x_r))


class Point_Transformer_Last(nn.Module):  # noqa: N801 - PCT_Pytorch's name
    """Two k1 convolutions + BatchNorm + ReLU, four offset-attention layers, concatenated."""

    def __init__(self, channels: int = 256) -> None:
        super().__init__()
        self.conv1 = nn.Conv1d(channels, channels, kernel_size=1, bias=False)
        self.conv2 = nn.Conv1d(channels, channels, kernel_size=1, bias=False)
        self.bn1 = nn.BatchNorm1d(channels)
        self.bn2 = nn.BatchNorm1d(channels)
        self.sa1 = SA_Layer(channels)
        self.sa2 = SA_Layer(channels)
        self.sa3 = SA_Layer(channels)
        self.sa4 = SA_Layer(channels)

    def forward(self, x: Tensor) -> Tensor:
        """(B, N, C) -> (B, N, 4C), channel-last."""
        x = functional.relu(pointwise(self.conv1, self.bn1, x))
        x = functional.relu(pointwise(self.conv2, self.bn2, x))
        x1 = self.sa1(x)
        x2 = self.sa2(x1)
        x3 = self.sa3(x2)
        x4 = self.sa4(x3)
        return torch.cat((x1, x2, x3, x4), dim=-1)


class PCT(nn.Module):
    """PCT's classification network; ``global_feature`` is the part STaR uses (Decision 9).

    Computed channel-last, (B, N, C), with the parameters in PCT_Pytorch's layout.

    Args:
        dropout: dropout of the pretraining head (PCT_Pytorch: 0.5).
        num_classes: outputs of the head (40).
    """

    def __init__(self, dropout: float = 0.5, num_classes: int = NUM_CLASSES) -> None:
        super().__init__()
        self.conv1 = nn.Conv1d(3, 64, kernel_size=1, bias=False)
        self.conv2 = nn.Conv1d(64, 64, kernel_size=1, bias=False)
        self.bn1 = nn.BatchNorm1d(64)
        self.bn2 = nn.BatchNorm1d(64)
        self.gather_local_0 = Local_op(128, 128)
        self.gather_local_1 = Local_op(256, 256)
        self.pt_last = Point_Transformer_Last(256)
        self.conv_fuse = nn.Sequential(
            nn.Conv1d(1280, 1024, kernel_size=1, bias=False),
            nn.BatchNorm1d(1024),
            nn.LeakyReLU(negative_slope=0.2),
        )
        # The 40-way head: pretraining only, never part of the shape feature.
        self.linear1 = nn.Linear(1024, 512, bias=False)
        self.bn6 = nn.BatchNorm1d(512)
        self.dp1 = nn.Dropout(p=dropout)
        self.linear2 = nn.Linear(512, 256)
        self.bn7 = nn.BatchNorm1d(256)
        self.dp2 = nn.Dropout(p=dropout)
        self.linear3 = nn.Linear(256, num_classes)

    def global_feature(self, points: Tensor, sample: Sampler = farthest_point_sample) -> Tensor:
        """(B, N, 3) points (N >= 512) -> (B, 1024) max-pooled feature; ``sample`` picks the
        centres (``sample_and_group``)."""
        if points.ndim != 3 or points.shape[-1] != 3 or points.shape[1] < 512:
            raise ValueError(f"points must be (B, N >= 512, 3), got {tuple(points.shape)}")
        x = functional.relu(pointwise(self.conv1, self.bn1, points))
        x = functional.relu(pointwise(self.conv2, self.bn2, x))  # (B, N, 64)
        xyz, centre_idx, group_idx = sample_and_group(512, 32, points, sample)
        feature_0 = self.gather_local_0(x, centre_idx, group_idx)  # (B, 512, 128)
        _, centre_idx, group_idx = sample_and_group(256, 32, xyz, sample)
        feature_1 = self.gather_local_1(feature_0, centre_idx, group_idx)  # (B, 256, 256)
        x = torch.cat((self.pt_last(feature_1), feature_1), dim=-1)  # (B, 256, 1280)
        fuse, norm, act = self.conv_fuse
        return act(pointwise(fuse, norm, x)).amax(dim=1)

    def forward(self, points: Tensor) -> Tensor:
        """(B, N, 3) points -> (B, num_classes) class logits (pretraining)."""
        x = self.global_feature(points)
        x = self.dp1(functional.leaky_relu(self.bn6(self.linear1(x)), negative_slope=0.2))
        x = self.dp2(functional.leaky_relu(self.bn7(self.linear2(x)), negative_slope=0.2))
        return self.linear3(x)


def freeze(pct: PCT) -> PCT:
    """Eval mode (BatchNorm running statistics) and no gradients, as [C]; returns ``pct``."""
    pct.eval()
    pct.requires_grad_(False)
    return pct


def random_pct(seed: int = 0) -> PCT:
    """A seeded random-init frozen PCT: the test fallback of Decision 9."""
    with torch.random.fork_rng(devices=[]):  # leaves the caller's global generator alone
        torch.manual_seed(seed)
        pct = PCT()
    return freeze(pct)


def shape_points(
    vertices_cm: Tensor, generator: torch.Generator, num_points: int = NUM_POINTS
) -> Tensor:
    """PCT input of a character (Decision 9): rest vertices drawn without replacement,
    minus the centroid of all vertices, x 0.007.

    Args:
        vertices_cm: (V, 3) rest vertices, cm, V >= num_points.
        generator: the draw's generator (seed it for a fixed test-time draw, Decision 5).
        num_points: points to draw (1024).
    Returns:
        (num_points, 3) points in PCT units, dtype and device of ``vertices_cm``.
    Raises:
        ValueError: on a wrong shape or fewer vertices than points.
    """
    if vertices_cm.ndim != 2 or vertices_cm.shape[1] != 3:
        raise ValueError(f"vertices_cm must be (V, 3), got {tuple(vertices_cm.shape)}")
    V = vertices_cm.shape[0]
    if num_points > V:
        raise ValueError(f"a character needs >= {num_points} vertices to draw from, got {V}")
    pick = torch.randperm(V, generator=generator, device=generator.device)[:num_points]
    centroid = vertices_cm.mean(dim=0)
    return (vertices_cm[pick.to(vertices_cm.device)] - centroid) * PCT_SCALE


def encode_shape(pct: PCT, points: Tensor) -> Tensor:
    """The frozen global feature of Decision 9, under ``torch.no_grad``.

    Args:
        pct: a frozen network (``freeze``, ``load_pct`` or ``random_pct``).
        points: (N, 3) or (B, N, 3) points from ``shape_points``.
    Returns:
        (1024,) or (B, 1024) features, detached.
    Raises:
        ValueError: if ``pct`` is in training mode or has trainable parameters.
    """
    if pct.training or any(p.requires_grad for p in pct.parameters()):
        raise ValueError("encode_shape needs a frozen PCT (model.pct.freeze): eval, no grad")
    with torch.no_grad():
        if points.ndim == 2:
            return pct.global_feature(points[None])[0]
        return pct.global_feature(points)


def encode_vertices(
    pct: PCT,
    vertices_cm: Tensor,
    generator: torch.Generator,
    draws: int = 1,
    device: torch.device | str | None = None,
) -> Tensor:
    """A character's frozen features for ``draws`` point draws, one after another.

    Args:
        pct: a frozen network.
        vertices_cm: (V, 3) rest vertices, cm.
        generator: of the draws (seed it for a fixed test-time draw, Decision 5).
        draws: point sets to draw and encode.
        device: where the points are encoded.
    Returns:
        (draws, 1024) features.
    """
    points = torch.stack([shape_points(vertices_cm, generator) for _ in range(draws)])
    return encode_shape(pct, points.to(device))


def encoder_state(pct: PCT) -> dict[str, Tensor]:
    """The state of everything but the pretraining head (layers after ``conv_fuse``)."""
    head = ("linear1.", "bn6.", "linear2.", "bn7.", "linear3.")
    return {k: v for k, v in pct.state_dict().items() if not k.startswith(head)}


def pct_from_pytorch_state_dict(state: Mapping[str, Tensor]) -> PCT:
    """A frozen PCT from a PCT_Pytorch state dict (Decision 9; e.g. ``model.t7``).

    Keys may carry DataParallel's ``module.`` prefix. PCT_Pytorch ties ``k_conv`` to
    ``q_conv`` and saves both; the copy is checked and dropped. The head is optional.

    Raises:
        ValueError: on a missing or unexpected key, a shape mismatch or untied q/k weights.
    """
    plain = {k.removeprefix("module."): v for k, v in state.items()}
    for key in [k for k in plain if ".k_conv." in k]:
        k_weight = plain.pop(key)
        q_key = key.replace(".k_conv.", ".q_conv.")
        if q_key not in plain or not torch.equal(plain[q_key], k_weight):
            raise ValueError(f"{key} is not tied to {q_key} (offset attention shares them)")
    pct = PCT()
    expected = pct.state_dict()
    missing = sorted(set(encoder_state(pct)) - set(plain))
    unexpected = sorted(set(plain) - set(expected))
    if missing or unexpected:
        raise ValueError(
            f"not a PCT_Pytorch classification state dict: missing {missing[:3]}, "
            f"unexpected {unexpected[:3]}"
        )
    for key, value in plain.items():
        if value.shape != expected[key].shape:
            raise ValueError(
                f"{key}: shape {tuple(value.shape)}, expected {tuple(expected[key].shape)}"
            )
    pct.load_state_dict(plain, strict=False)
    return freeze(pct)
