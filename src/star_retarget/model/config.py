"""``ModelConfig``: the retarget network's only constructor argument (Decision 3)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

__all__ = ["ModelConfig"]

MAX_WIDTH = 4096  # the largest layer width or head count a config may ask for


@dataclass(frozen=True)
class ModelConfig:
    """Sizes and switches of ``StarNet``; the defaults are the released [C] model (Decision 3).

    The defaults give exactly 376,224 trainable parameters. The three flags are off in the
    paper's model; each changes the architecture only when switched on.

    ``shape_encoder`` picks the shape code: ``"pct"`` (Decision 9, the paper's path: the
    frozen PCT's 1024-d global feature through strided convolutions) or ``"descriptor"``
    (ours: the interpretable build of ``data.build``, ``shape_feature_dim`` = 11 values, through
    a small MLP). Both end in the same per-joint shape tokens f^s.

    ``build_gain`` (descriptor only) scales the residual by a gain read from the target's
    build: Q_B = Q_A ⊗ ΔQ^g, g = 2 σ(w · x_B + c) in (0, 2), with x_B the standardised
    descriptor. It is one number per target from ``shape_feature_dim`` + 1 weights, too few to
    tell the training identities apart, so a correction can grow with the build without being
    relearned for each body.
    """

    token_channels: int = 64  # per-joint quaternion tokens; also the shape-token length
    hidden_channels: int = 64  # quaternion-encoder output f^q
    embed_channels: int = 32  # shape-encoder output f^s, once for A and once for B
    dropout: float = 0.2  # everywhere; [C] keep-probability kp = 0.8
    quat_heads: int = 4  # quaternion encoder, over 22 joint tokens
    shape_heads: int = 2  # shape encoder, over 22 shape tokens
    spatial_heads: int = 4  # spatial encoder, over 22 joint tokens
    temporal_heads: int = 4  # temporal encoder, over T frame tokens
    decoder_joint_channels: int = 8  # per-joint width before the flattened last layer
    shape_encoder: Literal["pct", "descriptor"] = "pct"
    shape_feature_dim: int = 1024  # the PCT global feature (Decision 9), or the build's size
    descriptor_hidden: int = 128  # the descriptor MLP's hidden width
    # The build values the descriptor keeps, by name (data.build.BUILD_FEATURES); (): all.
    descriptor_features: tuple[str, ...] = ()
    # A gain on the residual from the target's build (model.star.BuildGain); needs a descriptor.
    build_gain: bool = False
    # Decision 3's optional flags, all off in the paper's model:
    use_rot6d: bool = False  # the decoder emits a 6D rotation per limb joint
    temporal_pe: bool = False  # sinusoidal frame code before the temporal layer (not equivariant)
    identity_decoder_bias: bool = False  # the last decoder bias starts at the identity ΔQ

    def __post_init__(self) -> None:
        for name in (
            "token_channels",
            "hidden_channels",
            "embed_channels",
            "quat_heads",
            "shape_heads",
            "spatial_heads",
            "temporal_heads",
            "decoder_joint_channels",
            "shape_feature_dim",
            "descriptor_hidden",
        ):
            value = getattr(self, name)
            # The bound keeps a typo from allocating terabytes: 4096 is 64 x the paper's widths.
            largest = 16 * MAX_WIDTH if name == "shape_feature_dim" else MAX_WIDTH
            if not isinstance(value, int) or isinstance(value, bool) or not 1 <= value <= largest:
                raise ValueError(f"{name} must be an integer in [1, {largest}], got {value!r}")
        if not 0.0 <= self.dropout < 1.0:
            raise ValueError(f"dropout must be in [0, 1), got {self.dropout}")
        for width, heads in (
            ("token_channels", "quat_heads"),
            ("token_channels", "shape_heads"),
            ("fused_channels", "spatial_heads"),
            ("fused_channels", "temporal_heads"),
        ):
            if getattr(self, width) % getattr(self, heads):
                raise ValueError(
                    f"{width} ({getattr(self, width)}) must be divisible by {heads} "
                    f"({getattr(self, heads)})"
                )
        if self.shape_encoder not in ("pct", "descriptor"):
            raise ValueError(
                f"shape_encoder must be 'pct' or 'descriptor', got {self.shape_encoder!r}"
            )
        if self.build_gain and self.shape_encoder != "descriptor":
            raise ValueError(
                "build_gain reads the build descriptor: it needs shape_encoder = 'descriptor'"
            )
        # Four stride-2 convolutions turn the feature into 22 tokens of token_channels.
        if self.shape_encoder == "pct" and self.shape_feature_dim != 16 * self.token_channels:
            raise ValueError(
                f"shape_feature_dim ({self.shape_feature_dim}) must be 16 x token_channels "
                f"({self.token_channels}): four stride-2 convolutions make the shape tokens"
            )
        if self.temporal_pe and self.fused_channels % 2:
            raise ValueError(
                f"temporal_pe needs an even fused width, got {self.fused_channels} channels"
            )

    @property
    def fused_channels(self) -> int:
        """Width after [f^q, f^s_A, f^s_B]: hidden + 2 x embed (128, the paper's "3C")."""
        return self.hidden_channels + 2 * self.embed_channels
