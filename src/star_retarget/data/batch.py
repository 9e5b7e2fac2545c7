"""Batched, masked motion tensors: B clips of up to T frames, ready for a device.

``MotionBatch.from_clips`` stacks clips of the representation of Decision 2
(``geometry.representation.MotionTensors``), padding the short ones as Decision 2 says: the
identity quaternion in raw space, a mask of 0 on padded frames (the code pads the normalised
space with (1, 0, 0, 0), a bug we do not copy).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace

import torch
from torch import Tensor

from ..geometry.representation import MotionTensors

__all__ = ["MotionBatch"]


@dataclass(frozen=True, eq=False)
class MotionBatch:
    """B clips, padded to T frames.

    Attributes:
        rotations: (B, T, 22, 4) local rotations Q (raw, w x y z); identity on padded frames.
        local_positions: (B, T, 22, 3) local joint positions X, cm; padded frames repeat the
            clip's last frame.
        offsets: (B, 22, 3) each clip's rest offsets gamma, cm (row 0 = (0, y0, 0)).
        mask: (B, T) bool, True on the clip's own frames.
    """

    rotations: Tensor
    local_positions: Tensor
    offsets: Tensor
    mask: Tensor

    @property
    def batch_size(self) -> int:
        return int(self.rotations.shape[0])

    @property
    def num_frames(self) -> int:
        return int(self.rotations.shape[1])

    @classmethod
    def from_clips(
        cls,
        clips: Sequence[MotionTensors],
        num_frames: int | None = None,
        *,
        dtype: torch.dtype = torch.float32,
        device: torch.device | str | None = None,
    ) -> MotionBatch:
        """Stack clips, padding each to ``num_frames`` (the longest clip's length by default).

        Raises:
            ValueError: for no clips, or a clip longer than ``num_frames``.
        """
        if not clips:
            raise ValueError("a batch needs at least one clip")
        longest = max(c.num_frames for c in clips)
        num_frames = longest if num_frames is None else num_frames
        if longest > num_frames:
            raise ValueError(f"a clip has {longest} frames, more than the batch's {num_frames}")
        batch = len(clips)
        rotations = torch.zeros(batch, num_frames, 22, 4, dtype=dtype, device=device)
        rotations[..., 0] = 1.0
        positions = torch.zeros(batch, num_frames, 22, 3, dtype=dtype, device=device)
        mask = torch.zeros(batch, num_frames, dtype=torch.bool, device=device)
        for b, clip in enumerate(clips):
            t = clip.num_frames
            rotations[b, :t] = clip.rotations.to(device, dtype)
            positions[b, :t] = clip.local_positions.to(device, dtype)
            positions[b, t:] = positions[b, t - 1]
            mask[b, :t] = True
        offsets = torch.stack([c.offsets for c in clips]).to(device, dtype)
        return cls(rotations, positions, offsets, mask)

    def to(
        self, device: torch.device | str | None = None, dtype: torch.dtype | None = None
    ) -> MotionBatch:
        """The batch on ``device`` with its floating tensors in ``dtype``."""
        return replace(
            self,
            rotations=self.rotations.to(device, dtype),
            local_positions=self.local_positions.to(device, dtype),
            offsets=self.offsets.to(device, dtype),
            mask=self.mask.to(device),
        )
