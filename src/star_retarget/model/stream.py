"""``StarNet`` over a sliding window of frames, one new frame at a time (Decision 3).

Every block of the network but the temporal encoder works on one frame at a time, and the
temporal encoder has no positional encoding (``temporal_pe`` off, the released model), so it
does not care in which order its keys come. A frame's output on a window of frames is
therefore a function of that frame's own features and of the keys and values of the window's
frames. ``SlidingStar`` computes each frame's features, keys and values once, when the frame
arrives, keeps those of the last ``window_frames`` frames in ring buffers, and answers the
frame ``lookahead_frames`` back by one attention query over them:

    frame t arrives -> quat, shape and spatial encoders, temporal token, q/k/v of frame t
    output frame s = t - lookahead_frames = StarNet(Q_A[t - window_frames + 1 .. t])[s]

The result equals the network run on that window of frames to float32 rounding (tested in
``tests/model/test_stream.py``), at the cost of one frame's encoders and one query per frame
instead of a pass over the whole window. Until ``window_frames`` frames have come, the window
is every frame so far; ``flush`` answers the last ``lookahead_frames`` frames of a clip over
its last window. Tensors in, tensors out: loading a model and characters is ``retarget.Stream``.
"""

from __future__ import annotations

import torch
from torch import Tensor

from .star import NUM_JOINTS, StarNet

__all__ = ["SlidingStar"]


class SlidingStar:
    """A ``StarNet`` (eval mode) fed one frame of Q_A at a time (module docstring).

    Args:
        net: the network, in eval mode, without ``temporal_pe`` (a frame code would make a
            frame's output depend on its place in the window).
        shape_a, shape_b: (D,) shape codes of the source and the target, as ``StarNet``
            takes them (a mesh-less source: zeros, Decision 6).
        window_frames: the frames the temporal attention sees, the newest included (>= 1).
        lookahead_frames: how many frames after an output frame arrive before it is
            answered, in [0, window_frames): the latency in frames.
        correction_scale: the exponent s of the residual, Q_B = Q_A ⊗ ΔQ^(g s), with g the
            network's build gain (a model file's ``Calibration.correction_scale``).
    Raises:
        ValueError: on a network in training mode or with ``temporal_pe``, wrong code
            shapes or window sizes.
    """

    def __init__(
        self,
        net: StarNet,
        shape_a: Tensor,
        shape_b: Tensor,
        window_frames: int,
        lookahead_frames: int,
        correction_scale: float = 1.0,
    ) -> None:
        if net.training:
            raise ValueError("SlidingStar needs a network in eval mode (no dropout)")
        if net.config.temporal_pe:
            raise ValueError("SlidingStar needs a network without temporal_pe")
        if window_frames < 1 or not 0 <= lookahead_frames < window_frames:
            raise ValueError(
                f"need window_frames >= 1 and 0 <= lookahead_frames < window_frames, "
                f"got {window_frames} and {lookahead_frames}"
            )
        dim = net.config.shape_feature_dim
        for name, code in (("shape_a", shape_a), ("shape_b", shape_b)):
            if code.shape != (dim,):
                raise ValueError(f"{name} must be ({dim},), got {tuple(code.shape)}")
        self.net = net
        self.window_frames = window_frames
        self.lookahead_frames = lookahead_frames
        parameter = next(net.parameters())
        self._dtype, self._device = parameter.dtype, parameter.device
        with torch.inference_mode():
            codes = torch.stack((shape_a, shape_b)).to(self._device, self._dtype)
            tokens = net.shape_encoder(codes)  # (2, 22, E): one batch, as eval mode allows
            self._f_a, self._f_b = tokens[:1], tokens[1:]
            gains = net.build_gains(codes[1:])
            if correction_scale != 1.0:  # one exponent: ΔQ^(g s), as residual() applies g
                gains = correction_scale * (codes.new_ones(1) if gains is None else gains)
            self._gains = gains
        attn = net.temporal_encoder.layer.attn
        C = net.config.fused_channels
        H = attn.heads
        K = NUM_JOINTS
        like = {"dtype": self._dtype, "device": self._device}
        # Ring buffers over the last window_frames frames; slot = frame index % window_frames.
        self._tokens = torch.zeros(window_frames, K, C, **like)  # temporal tokens (residual)
        self._qkv = torch.zeros(3, K, H, window_frames, C // H, **like)  # Attn.project's
        self._q_a = torch.zeros(window_frames, K, 4, **like)
        self._frames = 0  # frames pushed so far

    @property
    def frames_pushed(self) -> int:
        """How many frames ``push`` has taken since the start (or ``reset``)."""
        return self._frames

    def reset(self) -> None:
        """Forget every frame: the next ``push`` starts a new clip."""
        self._frames = 0

    @torch.inference_mode()
    def push(self, q_a: Tensor) -> Tensor | None:
        """Take frame t of Q_A; answer frame t - ``lookahead_frames`` once it exists.

        Args:
            q_a: (22, 4) the new frame's raw source quaternions (w, x, y, z).
        Returns:
            (22, 4) Q_B of frame t - ``lookahead_frames`` (dtype and device of the network),
            or None for the first ``lookahead_frames`` frames.
        Raises:
            ValueError: on a wrong shape.
        """
        if q_a.shape != (NUM_JOINTS, 4):
            raise ValueError(f"q_a must be ({NUM_JOINTS}, 4), got {tuple(q_a.shape)}")
        frame = q_a.to(self._device, self._dtype)
        slot = self._frames % self.window_frames
        encoder = self.net.temporal_encoder
        f_q = self.net.quat_features(frame[None, None])
        x = self.net.spatial_features(f_q, self._f_a, self._f_b)  # (1, 1, K, C)
        tokens = encoder.token(x[0].transpose(0, 1))  # (K, 1, C): one frame of each joint
        self._tokens[slot] = tokens[:, 0]
        self._qkv[..., slot, :] = encoder.layer.attn.project(tokens)[..., 0, :]  # (3, K, H, C/H)
        self._q_a[slot] = frame
        self._frames += 1
        if self._frames <= self.lookahead_frames:
            return None
        return self._answer([self._frames - 1 - self.lookahead_frames])[0]

    @torch.inference_mode()
    def flush(self) -> Tensor:
        """Answer the frames still waiting for their look-ahead, over the last window.

        Returns:
            (n, 22, 4) Q_B of the last n = min(lookahead_frames, frames pushed) frames, in
            order; (0, 22, 4) when none waits. The stream is then ``reset``.
        """
        first = max(self._frames - self.lookahead_frames, 0)
        waiting = list(range(first, self._frames))
        out = self._answer(waiting) if waiting else self._q_a[:0].clone()
        self.reset()
        return out

    def _answer(self, frames: list[int]) -> Tensor:
        """Q_B of ``frames`` (all within the ring) over the keys in the ring: (n, 22, 4)."""
        layer = self.net.temporal_encoder.layer
        filled = min(self._frames, self.window_frames)  # key order is irrelevant (no PE)
        slots = torch.tensor([f % self.window_frames for f in frames], device=self._device)
        q = self._qkv[0].index_select(2, slots)  # (K, H, n, C/H)
        k, v = self._qkv[1:, :, :, :filled]  # (K, H, filled, C/H) each
        a = layer.attn.attend(q, k, v)  # (K, n, C)
        x = layer.merge(self._tokens.index_select(0, slots).transpose(0, 1), a)  # (K, n, C)
        o = self.net.decoder(x.transpose(0, 1)[None])[0]  # (n, 10, 4 or 6)
        delta = self.net.residual(o[None], self._gains)[0]
        return self.net.compose(self._q_a.index_select(0, slots), delta)
