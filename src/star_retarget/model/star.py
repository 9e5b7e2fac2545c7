"""The STaR retarget network (Decision 3), read top to bottom.

Blocks first (attention, MLP, transformer layer), then the encoders (per-joint quaternion
tokens, shape tokens, spatial and temporal token encoders), the decoder, and ``StarNet``.
Tensors in, tensors out: no losses and no data loading here.

Layout of one forward pass, B clips of T frames over the 22 canonical joints:

    Q_A (B,T,22,4) --stats--> quat encoder (over joints) ---------> f^q   (B,T,22,64)
    PCT feature A (B,1024) --> shape encoder -> f^s_A (B,22,32), broadcast over T
    PCT feature B (B,1024) --> shape encoder -> f^s_B (B,22,32), broadcast over T
    [f^q, f^s_A, f^s_B] (128) -> spatial encoder (over joints) -> temporal encoder (over frames)
    -> decoder -> o (B,T,10,4) -> ΔQ = normalize(o * std + mean) on the 10 limb joints
    Q_B = Q_A ⊗ ΔQ there, Q_B = Q_A everywhere else.

No positional encoding by default, so the temporal layer is equivariant to a permutation of
the frames and one model runs on 60-frame training and 120-frame test windows.
"""

from __future__ import annotations

import itertools
import math

import torch
from torch import Tensor, nn
from torch.nn import functional

from ..core import CANONICAL_JOINTS, LIMB_JOINTS
from ..geometry import quat_identity, quat_mul, quat_normalize, quat_slerp, rot6d_to_quat
from .config import ModelConfig

__all__ = [
    "Attn",
    "Dropout",
    "Linear",
    "MLP",
    "TLayer",
    "TokenEncoder",
    "ShapeEncoder",
    "DescriptorEncoder",
    "Decoder",
    "StarNet",
]

NUM_JOINTS = len(CANONICAL_JOINTS)
# The strided shape convolutions: 1 channel x 1024 -> 22 tokens x 64 (Decision 3).
SHAPE_CONV_CHANNELS: tuple[int, ...] = (1, 4, 8, 16, NUM_JOINTS)
# The identity rotation in the 6D layout of ``geometry.quat_to_rot6d`` (matrix columns 0, 1).
ROT6D_IDENTITY: tuple[float, ...] = (1.0, 0.0, 0.0, 0.0, 1.0, 0.0)


class Dropout(nn.Module):
    """Inverted dropout whose masks cost a quarter of a random number per element.

    ``nn.Dropout`` draws one Bernoulli number per element, and on a CPU that was 0.27 s of a
    1.3 s training step (``benchmarks/train_speed.py``): the network drops out ~30 M
    activations a step. Here each 64-bit word of the default generator is read as four
    16-bit uniforms, and an element is kept where its uniform is at least ``round(p * 2^16)``
    of 2^16: the drop probability is p to within 2^-17 (0.2 -> 0.199997), the kept
    elements are scaled by 1 / (1 - p), and the masks are reproducible from
    ``torch.manual_seed`` like ``nn.Dropout``'s. Identity in eval mode or with p = 0.
    """

    def __init__(self, p: float) -> None:
        super().__init__()
        if not 0.0 <= p < 1.0:
            raise ValueError(f"dropout must be in [0, 1), got {p}")
        self.p = p
        # int16 uniforms span [-2^15, 2^15): keep those at or above the p-quantile.
        self.threshold = round(p * 65536) - 32768

    def forward(self, x: Tensor) -> Tensor:
        """(...) -> (...), the same shape; a fresh mask per call in training mode."""
        if not self.training or self.p == 0.0:
            return x
        n = x.numel()
        words = torch.empty((n + 3) // 4, dtype=torch.int64, device=x.device)
        # from = int64 min and to = None draw all 64 bits (each int16 lane uniform).
        uniforms = words.random_(-(2**63), None).view(torch.int16)[:n].view(x.shape)
        scale = (uniforms >= self.threshold).to(x.dtype).mul_(1.0 / (1.0 - self.p))
        return x * scale

    def extra_repr(self) -> str:
        return f"p={self.p}"


class Linear(nn.Linear):
    """``nn.Linear`` whose product may run in a lower precision, ``matmul_dtype``.

    With ``matmul_dtype = torch.bfloat16`` the input, weight and bias are rounded to bfloat16
    for the product and the result comes back in the parameters' dtype: the parameters, their
    gradients and the optimiser's state stay float32, as in mixed-precision training. Only the
    matrix products change precision (not attention, LayerNorm or the losses), which is where a
    CPU with AMX gains (torch.autocast also casts the many small elementwise ops, which here made
    the step slower). ``low_precision_output`` keeps the result in ``matmul_dtype`` for a layer
    whose output only feeds another ``Linear`` through ReLU and dropout (the MLP's first layer,
    the decoder's joint layer): the casts there, out and back in, cost as much as the product.
    None (the default ``matmul_dtype``): the input's dtype, bit for bit ``nn.Linear``.
    """

    matmul_dtype: torch.dtype | None = None

    def __init__(
        self, in_features: int, out_features: int, low_precision_output: bool = False
    ) -> None:
        super().__init__(in_features, out_features)
        self.low_precision_output = low_precision_output

    def forward(self, x: Tensor) -> Tensor:
        """(..., in_features) -> (..., out_features): in x's dtype without ``matmul_dtype``,
        else in the parameters' dtype (or ``matmul_dtype`` with ``low_precision_output``)."""
        dtype = self.matmul_dtype
        if dtype is None:
            return super().forward(x)
        bias = None if self.bias is None else self.bias.to(dtype)
        out = functional.linear(x.to(dtype), self.weight.to(dtype), bias)
        return out if self.low_precision_output else out.to(self.weight.dtype)


class Attn(nn.Module):
    """Multi-head self-attention of [C] ``Attention`` (Decision 3).

    ``qkv`` lays its 3·d_in output channels out as [q | k | v], each split into ``heads``
    contiguous groups. The logits are scaled by d_in^-0.5, the full width and not the head
    width, as in [C]. Heads are concatenated, projected to d_out and dropped out.
    """

    def __init__(self, d_in: int, d_out: int, heads: int, dropout: float) -> None:
        super().__init__()
        self.heads = heads
        self.scale = d_in**-0.5
        self.qkv = Linear(d_in, 3 * d_in)
        self.proj = Linear(d_in, d_out)
        self.drop = Dropout(dropout)

    def project(self, x: Tensor) -> Tensor:
        """(N, L, d_in) tokens -> (3, N, H, L, d_in / H): q, k and v, split into heads."""
        N, L, C = x.shape
        # (N, L, 3, H, C/H) -> three (N, H, L, C/H): [q | k | v], contiguous head groups.
        return self.qkv(x).view(N, L, 3, self.heads, C // self.heads).permute(2, 0, 3, 1, 4)

    def attend(self, q: Tensor, k: Tensor, v: Tensor, key_valid: Tensor | None = None) -> Tensor:
        """Queries (N, H, L_q, C/H) over keys and values (N, H, L, C/H) -> (N, L_q, d_out).

        ``key_valid`` (N, L) bool hides padded keys. Split from ``forward`` so that a sliding
        window (``model.stream``) can keep each frame's k and v and query one frame.
        """
        N, H, L_q, c = q.shape
        attn_mask = None if key_valid is None else key_valid[:, None, None, :]
        out = functional.scaled_dot_product_attention(
            q, k, v, attn_mask=attn_mask, scale=self.scale
        )
        return self.drop(self.proj(out.transpose(1, 2).reshape(N, L_q, H * c)))

    def forward(self, x: Tensor, key_valid: Tensor | None = None) -> Tensor:
        """(N, L, d_in) tokens -> (N, L, d_out); ``key_valid`` (N, L) bool hides padded keys."""
        q, k, v = self.project(x)
        return self.attend(q, k, v, key_valid)


class MLP(nn.Module):
    """Linear(d, 2d) -> ReLU -> Dropout -> Linear(2d, d) -> Dropout, [C] ``MLP_Block``."""

    def __init__(self, d: int, dropout: float) -> None:
        super().__init__()
        self.fc1 = Linear(d, 2 * d, low_precision_output=True)
        self.fc2 = Linear(2 * d, d)
        self.drop = Dropout(dropout)

    def forward(self, x: Tensor) -> Tensor:
        """(..., d) -> (..., d)."""
        return self.drop(self.fc2(self.drop(functional.relu(self.fc1(x)))))


class TLayer(nn.Module):
    """One transformer layer of [C] (depth 1, no pre-norm before the attention).

    If d_in == d_out: x <- x + Attn(x); x <- x + MLP(LayerNorm(x)).
    Otherwise the attention changes the width and has no residual: x <- Attn(x).
    """

    def __init__(self, d_in: int, heads: int, d_out: int, dropout: float) -> None:
        super().__init__()
        self.residual = d_in == d_out
        self.attn = Attn(d_in, d_out, heads, dropout)
        self.norm = nn.LayerNorm(d_out)
        self.mlp = MLP(d_out, dropout)

    def forward(self, x: Tensor, key_valid: Tensor | None = None) -> Tensor:
        """(N, L, d_in) -> (N, L, d_out)."""
        return self.merge(x, self.attn(x, key_valid))

    def merge(self, x: Tensor, a: Tensor) -> Tensor:
        """The layer's output from its input x (N, L, d_in) and attention a (N, L, d_out)."""
        x = x + a if self.residual else a
        return x + self.mlp(self.norm(x))


def sinusoidal_encoding(length: int, channels: int, like: Tensor) -> Tensor:
    """The sine/cosine position code of Vaswani et al.: (length, channels), dtype of ``like``.

    Channel 2i holds sin(t / 10000^(2i/channels)), channel 2i + 1 the cosine; t is the index.
    """
    t = torch.arange(length, dtype=like.dtype, device=like.device)[:, None]
    i = torch.arange(0, channels, 2, dtype=like.dtype, device=like.device)
    angle = t * torch.exp(-math.log(10000.0) * i / channels)
    return torch.stack((angle.sin(), angle.cos()), dim=-1).reshape(length, channels)


class TokenEncoder(nn.Module):
    """Linear(d_in -> d_token) -> TLayer(d_token, heads, d_out) over a set of tokens.

    The quaternion encoder (over the 22 joints of a frame), the spatial encoder (joints) and
    the temporal encoder (frames of a joint) are all this block, as in [C].
    """

    def __init__(
        self,
        d_in: int,
        d_token: int,
        heads: int,
        d_out: int,
        dropout: float,
        sinusoidal_pe: bool = False,
    ) -> None:
        super().__init__()
        self.sinusoidal_pe = sinusoidal_pe
        self.token = Linear(d_in, d_token)
        self.layer = TLayer(d_token, heads, d_out, dropout)

    def forward(self, x: Tensor, key_valid: Tensor | None = None) -> Tensor:
        """(N, L, d_in) -> (N, L, d_out); ``key_valid`` (N, L) bool, or None for all valid."""
        tokens = self.token(x)
        if self.sinusoidal_pe:
            tokens = tokens + sinusoidal_encoding(tokens.shape[1], tokens.shape[2], tokens)
        return self.layer(tokens, key_valid)


class ShapeEncoder(nn.Module):
    """PCT global feature -> per-joint shape tokens f^s (Decision 3; [C] ``ShapeEncoderPCD``).

    The (B, 1024) feature is read as one channel of 1024 samples; four strided
    [Conv1d(k3, s2, p1, no bias) -> BatchNorm1d -> ReLU] make 22 channels x 64 samples, i.e. 22
    tokens of 64, which one TLayer(64, 2 heads, 32) mixes. Shared by characters A and B.
    """

    def __init__(self, config: ModelConfig) -> None:
        super().__init__()
        blocks = []
        for c_in, c_out in itertools.pairwise(SHAPE_CONV_CHANNELS):
            blocks += [
                nn.Conv1d(c_in, c_out, kernel_size=3, stride=2, padding=1, bias=False),
                nn.BatchNorm1d(c_out),
                nn.ReLU(),
            ]
        self.convs = nn.Sequential(*blocks)
        self.layer = TLayer(
            config.token_channels, config.shape_heads, config.embed_channels, config.dropout
        )

    def forward(self, feature: Tensor) -> Tensor:
        """(B, 1024) PCT features -> (B, 22, embed_channels) shape tokens."""
        return self.layer(self.convs(feature[:, None]))


class DescriptorEncoder(nn.Module):
    """Build descriptor -> per-joint shape tokens f^s (``shape_encoder = "descriptor"``).

    The (B, D) descriptor (``data.build.build_descriptor``: girths, torso sections and
    clearances over the height) is standardised by the training bodies' statistics
    (``feature_mean``, ``feature_std``, set by ``StarNet.set_shape_stats``), mapped by
    Linear(D, hidden) -> ReLU -> Linear(hidden, 22 x 64) to 22 tokens of 64, and mixed by the
    same TLayer(64, 2 heads, 32) as the PCT path. An all-zero descriptor (a mesh-less rig,
    Decision 6) stays zero after the standardisation.
    """

    def __init__(self, config: ModelConfig) -> None:
        super().__init__()
        dim = config.shape_feature_dim
        self.token_channels = config.token_channels
        self.register_buffer("feature_mean", torch.zeros(dim))
        self.register_buffer("feature_std", torch.ones(dim))
        self.hidden = Linear(dim, config.descriptor_hidden)
        self.tokens = Linear(config.descriptor_hidden, NUM_JOINTS * config.token_channels)
        self.layer = TLayer(
            config.token_channels, config.shape_heads, config.embed_channels, config.dropout
        )

    def standardise(self, feature: Tensor) -> Tensor:
        """(B, D) build descriptors -> (B, D) in the training bodies' units (zero: no mesh)."""
        has_mesh = (feature != 0).any(dim=-1, keepdim=True)
        return torch.where(has_mesh, (feature - self.feature_mean) / self.feature_std, 0.0)

    def forward(self, feature: Tensor) -> Tensor:
        """(B, D) build descriptors -> (B, 22, embed_channels) shape tokens."""
        x = self.tokens(functional.relu(self.hidden(self.standardise(feature))))
        return self.layer(x.view(-1, NUM_JOINTS, self.token_channels))


class BuildGain(nn.Module):
    """The target's build -> the gain g on its residual (``ModelConfig.build_gain``).

    g = 2 σ(w · x_B + c) for the standardised (B, D) descriptor x_B; w and c start at zero, so
    a new gain is 1 and the network retargets as it did without one.
    """

    def __init__(self, config: ModelConfig) -> None:
        super().__init__()
        self.linear = nn.Linear(config.shape_feature_dim, 1)
        nn.init.zeros_(self.linear.weight)
        nn.init.zeros_(self.linear.bias)

    def forward(self, standardised: Tensor) -> Tensor:
        """(B, D) standardised descriptors -> (B,) gains in (0, 2)."""
        return 2.0 * torch.sigmoid(self.linear(standardised))[..., 0]


class Decoder(nn.Module):
    """Fused joint features -> the raw limb output o (Decision 3).

    Linear(128, 128) -> ReLU -> Dropout, Linear(128, 8) per joint, flatten the 22 x 8 = 176
    values of a frame, Linear(176, 10 x 4). With ``use_rot6d`` the last layer emits 10 x 6.
    """

    def __init__(self, config: ModelConfig) -> None:
        super().__init__()
        self.out_channels = 6 if config.use_rot6d else 4
        width = config.fused_channels
        self.joint = Linear(width, width, low_precision_output=True)
        self.drop = Dropout(config.dropout)
        self.per_joint = Linear(width, config.decoder_joint_channels)
        self.out = Linear(
            NUM_JOINTS * config.decoder_joint_channels, len(LIMB_JOINTS) * self.out_channels
        )

    def forward(self, x: Tensor) -> Tensor:
        """(B, T, 22, 128) -> (B, T, 10, 4), or (B, T, 10, 6) with ``use_rot6d``."""
        B, T = x.shape[:2]
        x = self.per_joint(self.drop(functional.relu(self.joint(x))))
        return self.out(x.reshape(B, T, -1)).view(B, T, len(LIMB_JOINTS), self.out_channels)


def _check_inputs(
    q_a: Tensor,
    shape_a: Tensor,
    shape_b: Tensor,
    mask: Tensor | None,
    shape_dim: int,
    shape_index: Tensor | None,
) -> None:
    if q_a.ndim != 4 or q_a.shape[2:] != (NUM_JOINTS, 4):
        raise ValueError(f"q_a must be (B, T, {NUM_JOINTS}, 4), got {tuple(q_a.shape)}")
    B, T = q_a.shape[:2]
    G = B if shape_index is None else shape_a.shape[0]
    if shape_index is not None and shape_index.shape != (B,):
        raise ValueError(f"shape_index must be ({B},), got {tuple(shape_index.shape)}")
    for name, feature in (("shape_a", shape_a), ("shape_b", shape_b)):
        if feature.shape != (G, shape_dim):
            raise ValueError(f"{name} must be ({G}, {shape_dim}), got {tuple(feature.shape)}")
    if mask is not None:
        if mask.dtype != torch.bool or mask.shape != (B, T):
            raise ValueError(
                f"mask must be a ({B}, {T}) bool tensor, got {mask.dtype} {tuple(mask.shape)}"
            )
        if not bool(mask.any(dim=1).all()):
            raise ValueError("mask must mark at least one valid frame in every clip")


class StarNet(nn.Module):
    """The retarget network F(Q_A, P_A, P_B) of Decision 3; Q_B = Q_A ⊗ ΔQ on ``LIMB_JOINTS``.

    Buffers ``quat_mean`` and ``quat_std`` (22, 4) are the training clips' quaternion
    statistics (Decision 2); they normalise the input and decode ΔQ, and travel in the
    ``state_dict``. They default to mean (1, 0, 0, 0) and std 1; set them with
    ``set_quat_stats`` before training.

    Masking: with ``mask``, padded frames are hidden as keys of the temporal attention, so they
    do not change any valid frame's output (every other block works per frame). [C] passes no
    mask to the network, so its padded frames do reach the valid ones; with ``mask=None`` this
    network does the same.
    """

    def __init__(self, config: ModelConfig) -> None:
        super().__init__()
        self.config = config
        c = config
        self.quat_encoder = TokenEncoder(
            4, c.token_channels, c.quat_heads, c.hidden_channels, c.dropout
        )
        self.shape_encoder: nn.Module = (
            ShapeEncoder(c) if c.shape_encoder == "pct" else DescriptorEncoder(c)
        )
        self.spatial_encoder = TokenEncoder(
            c.fused_channels, c.fused_channels, c.spatial_heads, c.fused_channels, c.dropout
        )
        self.temporal_encoder = TokenEncoder(
            c.fused_channels,
            c.fused_channels,
            c.temporal_heads,
            c.fused_channels,
            c.dropout,
            sinusoidal_pe=c.temporal_pe,
        )
        self.decoder = Decoder(c)
        self.gain = BuildGain(c) if c.build_gain else None
        self.register_buffer("quat_mean", quat_identity((NUM_JOINTS,)))
        self.register_buffer("quat_std", torch.ones(NUM_JOINTS, 4))
        self.register_buffer("limb_index", torch.tensor(LIMB_JOINTS), persistent=False)
        self._init_weights()

    def _init_weights(self) -> None:
        """[C]'s initialisation: attention and MLP layers as below, PyTorch defaults elsewhere.

        Attention: xavier-uniform weights, zero biases. MLP: xavier-uniform weights, biases
        drawn from N(0, 1e-6²). Token, decoder, convolution, LayerNorm and BatchNorm layers
        keep PyTorch's default initialisation, as in [C].
        """
        if self.quat_mean.is_meta:
            # A network built on the meta device (a model file's shape check) holds no values
            # to draw, and torch's meta normal_ imports its compiler into every load.
            return
        for module in self.modules():
            if isinstance(module, Attn):
                for linear in (module.qkv, module.proj):
                    nn.init.xavier_uniform_(linear.weight)
                    nn.init.zeros_(linear.bias)
            elif isinstance(module, MLP):
                for linear in (module.fc1, module.fc2):
                    nn.init.xavier_uniform_(linear.weight)
                    nn.init.normal_(linear.bias, std=1e-6)
        if self.config.identity_decoder_bias:
            self._set_identity_bias()

    @torch.no_grad()
    def _set_identity_bias(self) -> None:
        """Set the last decoder bias to the raw output that decodes to the identity ΔQ."""
        if self.config.use_rot6d:
            identity = self.quat_std.new_tensor(ROT6D_IDENTITY).expand(len(LIMB_JOINTS), 6)
        else:
            mean, std = self.quat_mean[self.limb_index], self.quat_std[self.limb_index]
            identity = (quat_identity(mean.shape[:-1], like=mean) - mean) / std
        self.decoder.out.bias.copy_(identity.reshape(-1))

    def set_matmul_dtype(self, dtype: torch.dtype | None) -> None:
        """Run every linear layer's product in ``dtype`` (``Linear``); None: full precision."""
        for module in self.modules():
            if isinstance(module, Linear):
                module.matmul_dtype = dtype

    @torch.no_grad()
    def set_quat_stats(self, mean: Tensor, std: Tensor) -> None:
        """Store the training clips' quaternion statistics (Decision 2).

        With ``identity_decoder_bias`` this also resets the last decoder bias to the identity
        for the new statistics: call it before training, not after loading trained weights
        (a ``state_dict`` carries the statistics itself).

        Args:
            mean: (22, 4) per-joint, per-component mean of the raw training quaternions.
            std: (22, 4) standard deviation; zeros are replaced by 1 as in [C].
        Raises:
            ValueError: on a wrong shape or a non-finite or negative value.
        """
        for name, value in (("mean", mean), ("std", std)):
            if value.shape != (NUM_JOINTS, 4):
                raise ValueError(f"{name} must be ({NUM_JOINTS}, 4), got {tuple(value.shape)}")
            if not bool(torch.isfinite(value).all()):
                raise ValueError(f"{name} has non-finite values")
        if bool((std < 0).any()):
            raise ValueError("std has negative values")
        self.quat_mean.copy_(mean)
        self.quat_std.copy_(torch.where(std == 0, torch.ones_like(std), std))
        if self.config.identity_decoder_bias:
            self._set_identity_bias()

    @torch.no_grad()
    def set_shape_stats(self, mean: Tensor, std: Tensor) -> None:
        """Store the training bodies' descriptor statistics (``DescriptorEncoder``).

        Args:
            mean, std: (D,) per-entry mean and standard deviation; std values below 1e-6
                become 1 (an entry that never varies carries no information).
        Raises:
            ValueError: without a descriptor encoder, or on a wrong shape or a non-finite value.
        """
        if not isinstance(self.shape_encoder, DescriptorEncoder):
            raise ValueError("set_shape_stats needs shape_encoder = 'descriptor'")
        dim = self.config.shape_feature_dim
        for name, value in (("mean", mean), ("std", std)):
            if value.shape != (dim,) or not bool(torch.isfinite(value).all()):
                raise ValueError(f"{name} must be a finite ({dim},) tensor")
        self.shape_encoder.feature_mean.copy_(mean)
        self.shape_encoder.feature_std.copy_(torch.where(std < 1e-6, torch.ones_like(std), std))

    def quat_features(self, q_a: Tensor) -> Tensor:
        """Each frame's quaternion tokens f^q: (B, T, 22, 4) raw Q_A -> (B, T, 22, hidden)."""
        B, T, K, _ = q_a.shape
        x = (q_a - self.quat_mean) / self.quat_std
        return self.quat_encoder(x.reshape(B * T, K, 4)).view(B, T, K, -1)

    def spatial_features(self, f_q: Tensor, f_a: Tensor, f_b: Tensor) -> Tensor:
        """Each frame's fused joint features, before the temporal encoder (frames independent).

        Args:
            f_q: (B, T, 22, hidden_channels) quaternion tokens (``quat_features``).
            f_a, f_b: (B, 22, embed_channels) shape tokens of A and B (``shape_encoder``).
        Returns:
            (B, T, 22, fused_channels) spatial-encoder output.
        """
        B, T, K, _ = f_q.shape
        f_a = f_a[:, None].expand(B, T, K, -1)
        f_b = f_b[:, None].expand(B, T, K, -1)
        x = torch.cat((f_q, f_a, f_b), dim=-1)  # (B, T, K, C)
        C = x.shape[-1]
        return self.spatial_encoder(x.reshape(B * T, K, C)).view(B, T, K, C)

    def temporal_features(self, x: Tensor, mask: Tensor | None) -> Tensor:
        """Each joint's sequence of fused features through the temporal encoder.

        Args:
            x: (B, T, 22, fused_channels) spatial-encoder output (``spatial_features``).
            mask: (B, T) bool, True on valid frames; None when every frame is valid.
        Returns:
            (B, T, 22, fused_channels) temporal-encoder output, the decoder's input.
        """
        B, T, K, C = x.shape
        x = x.transpose(1, 2).reshape(B * K, T, C)  # one sequence of frames per joint
        key_valid = None if mask is None else mask.repeat_interleave(K, dim=0)  # (B * K, T)
        return self.temporal_encoder(x, key_valid).view(B, K, T, C).transpose(1, 2)

    def decode_delta(self, o: Tensor) -> Tensor:
        """Raw output -> unit ΔQ on the limb joints (Decision 3).

        ΔQ = normalize(o * quat_std[limb] + quat_mean[limb]); no clamp, no sign fix, so an
        all-zero o decodes to normalize(quat_mean[limb]), not to the identity. With
        ``use_rot6d``, ΔQ = rot6d_to_quat(o) and the statistics are not used.

        Args:
            o: (..., 10, 4) raw output, or (..., 10, 6) with ``use_rot6d``.
        Returns:
            (..., 10, 4) unit quaternions.
        """
        if self.config.use_rot6d:
            return rot6d_to_quat(o)
        return quat_normalize(o * self.quat_std[self.limb_index] + self.quat_mean[self.limb_index])

    def build_gains(self, shape_b: Tensor) -> Tensor | None:
        """(B,) gains on each target's residual from its (B, D) descriptor; None without."""
        if self.gain is None:
            return None
        assert isinstance(self.shape_encoder, DescriptorEncoder)  # ModelConfig checks it
        return self.gain(self.shape_encoder.standardise(shape_b))

    def residual(self, o: Tensor, gains: Tensor | None) -> Tensor:
        """Raw output -> the ΔQ that ``compose`` applies: ``decode_delta``, then ΔQ^g.

        Args:
            o: (B, ..., 10, 4 or 6) raw output.
            gains: (B,) from ``build_gains``, or None (g = 1).
        Returns:
            (B, ..., 10, 4) unit quaternions.
        """
        delta = self.decode_delta(o)
        if gains is None:
            return delta
        g = gains.reshape(gains.shape + (1,) * (delta.ndim - 2))
        return quat_slerp(quat_identity(delta.shape[:-1], like=delta), delta, g)

    def compose(self, q_a: Tensor, delta: Tensor) -> Tensor:
        """Q_B = Q_A ⊗ ΔQ on ``LIMB_JOINTS`` (post-multiplied, [C]); elsewhere Q_B = Q_A exactly.

        Args:
            q_a: (..., 22, 4) source quaternions.
            delta: (..., 10, 4) residuals on ``LIMB_JOINTS``, in that order.
        Returns:
            (..., 22, 4) target quaternions.
        """
        limb = quat_mul(q_a.index_select(-2, self.limb_index), delta)
        return q_a.index_copy(-2, self.limb_index, limb)

    def forward(
        self,
        q_a: Tensor,
        shape_a: Tensor,
        shape_b: Tensor,
        mask: Tensor | None = None,
        shape_index: Tensor | None = None,
    ) -> Tensor:
        """Retarget local rotations from character A to character B.

        Args:
            q_a: (B, T, 22, 4) raw source quaternions (w, x, y, z), the root included; any T.
            shape_a, shape_b: (B, D) shape codes of characters A and B (PCT global
                features, D = 1024, or build descriptors); or (G, D) with ``shape_index``.
            mask: (B, T) bool, True on valid frames; None when every frame is valid.
            shape_index: optional (B,) int64 row of the shape features of each item. The
                shape encoder runs on all G rows, so its BatchNorm sees the same batch in a
                data-parallel process (its slice of a global batch of G) as in one process.
        Returns:
            (B, T, 22, 4) Q_B; equal to Q_A bit-exactly outside ``LIMB_JOINTS``.
        Raises:
            ValueError: on wrong shapes, a non-bool mask or a clip with no valid frame.
        """
        _check_inputs(q_a, shape_a, shape_b, mask, self.config.shape_feature_dim, shape_index)
        f_q = self.quat_features(q_a)
        # Two calls, as [C]: in training mode BatchNorm sees A's and B's batches separately.
        f_a, f_b = self.shape_encoder(shape_a), self.shape_encoder(shape_b)
        gains = self.build_gains(shape_b)
        if shape_index is not None:
            f_a, f_b = f_a[shape_index], f_b[shape_index]
            gains = None if gains is None else gains[shape_index]
        x = self.spatial_features(f_q, f_a, f_b)
        o = self.decoder(self.temporal_features(x, mask))  # (B, T, 10, 4 or 6)
        return self.compose(q_a, self.residual(o, gains))
