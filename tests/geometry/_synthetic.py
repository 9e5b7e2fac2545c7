"""A small seeded canonical clip for geometry tests: turning, walking forward, bobbing."""

from __future__ import annotations

import torch

from star_retarget.core import Motion, Skeleton
from star_retarget.geometry import euler_to_quat


def synthetic_offsets() -> torch.Tensor:
    """(22, 3) float64 offsets of a plausible T-posed humanoid, cm."""
    o = torch.zeros(22, 3, dtype=torch.float64)
    o[0] = torch.tensor([0.0, 95.0, 2.0])
    o[1:6] = torch.tensor([0.0, 10.0, 0.5])
    for side, sign in ((6, 1.0), (10, -1.0)):  # legs
        o[side] = torch.tensor([sign * 9.0, -5.0, 0.0])
        o[side + 1] = torch.tensor([0.0, -42.0, 0.5])
        o[side + 2] = torch.tensor([0.0, -40.0, -2.0])
        o[side + 3] = torch.tensor([0.0, -6.0, 12.0])
    for side, sign in ((14, 1.0), (18, -1.0)):  # arms along ±X
        o[side] = torch.tensor([sign * 4.0, 8.0, 0.0])
        o[side + 1] = torch.tensor([sign * 12.0, 0.0, 0.0])
        o[side + 2] = torch.tensor([sign * 27.0, 0.0, 0.0])
        o[side + 3] = torch.tensor([sign * 25.0, 0.0, 0.0])
    return o


def synthetic_motion(num_frames: int = 150, seed: int = 0) -> Motion:
    g = torch.Generator().manual_seed(seed)
    t = torch.linspace(0.0, num_frames / 60.0, num_frames, dtype=torch.float64)
    freq = torch.randn(1, 22, 3, generator=g, dtype=torch.float64) * 3
    phase = torch.randn(1, 22, 3, generator=g, dtype=torch.float64)
    angles = 0.4 * torch.sin(t[:, None, None] * freq + phase)
    angles[:, 0, 1] = 1.7 * t  # keeps turning: the facing passes every direction
    root = torch.stack((40 * torch.sin(t), 95 + 3 * torch.sin(6 * t), 110 * t), dim=-1)
    skeleton = Skeleton.canonical(synthetic_offsets().numpy())
    return Motion(skeleton, euler_to_quat(angles, "XYZ").numpy(), root.numpy(), 60.0, "synthetic")
