"""Root-motion policies: how the source's global motion D_A becomes the target's D_B.

D = (vx, vy, vz, r) per frame (Decision 2): root displacement in cm/frame in the facing frame,
and the facing's yaw rate. Every policy keeps r (the target turns as the source turns) and
scales the displacement:

- ``height``: Decision 2 / [C], v_A x h_B / h_A with h the bone-length height. The paper's
  protocol and the benchmark's Table 1 rows.
- ``legs``: v_A x l_B / l_A with l the leg length: the hips' height above the lowest foot joint
  in the bind pose. Mixamo moves characters by their legs, not their height (issue 19: over
  the SAN clips shared by AJ, BigVegas and Kaya the median root path ratio follows the leg
  ratio, 1.377 for BigVegas/Kaya against a height ratio of 1.060), and a squat's drop has to
  fit the legs that make it.
- ``in_place``: the horizontal root motion removed (vx = vz = 0), the vertical scaled as
  ``legs``; for game engines that drive the horizontal motion themselves.
- ``source``: D_A unchanged.
"""

from __future__ import annotations

import torch
from torch import Tensor

from ..core import CANONICAL_JOINTS, CANONICAL_PARENTS, FOOT_JOINTS
from ..errors import StarError
from ..geometry._checks import check_last_dims
from ..geometry.representation import height_cm

__all__ = [
    "BENCHMARK_ROOT",
    "DEFAULT_ROOT",
    "ROOT_POLICIES",
    "check_root_policy",
    "leg_length_cm",
    "root_displacement",
    "root_scales",
]

ROOT_POLICIES: tuple[str, ...] = ("height", "legs", "in_place", "source")
BENCHMARK_ROOT = "height"  # the paper's protocol (Decision 2): Table 1 rows
# The product default: closer to Mixamo's own retargeting (docs/feet-and-root.md).
DEFAULT_ROOT = "legs"

_HIPS = CANONICAL_JOINTS.index("Hips")


def check_root_policy(policy: str) -> str:
    """``policy`` if it is one of ``ROOT_POLICIES``; a StarError lists them otherwise."""
    if policy not in ROOT_POLICIES:
        raise StarError(f"unknown root policy {policy!r}; known: {', '.join(ROOT_POLICIES)}")
    return policy


def leg_length_cm(offsets: Tensor) -> float:
    """Leg length l: the hips' height above the lowest foot joint in the bind pose, cm.

    Args:
        offsets: (22, 3) canonical rest offsets, cm (row 0 is not used).
    Returns:
        l > 0, cm.
    Raises:
        StarError: if the bind pose has no foot joint below the hips.
    """
    check_last_dims("offsets", offsets, (len(CANONICAL_JOINTS), 3))
    heights: list[Tensor] = [offsets.new_zeros(())]
    for j in range(1, len(CANONICAL_PARENTS)):
        heights.append(heights[CANONICAL_PARENTS[j]] + offsets[j, 1])
    legs = float(heights[_HIPS] - torch.stack([heights[j] for j in FOOT_JOINTS]).min())
    if not legs > 0:
        raise StarError(f"the bind pose has no foot joint below the hips (leg length {legs:g} cm)")
    return legs


def root_scales(policy: str, source_offsets: Tensor, target_offsets: Tensor) -> tuple[float, float]:
    """(horizontal, vertical) factors of the root displacement under a policy.

    Args:
        policy: one of ``ROOT_POLICIES``.
        source_offsets: (22, 3) the source clip's rest offsets, cm.
        target_offsets: (22, 3) gamma_B, cm.
    Returns:
        the factors applied to (vx, vz) and to vy.
    Raises:
        StarError: for an unknown policy.
    """
    check_root_policy(policy)
    if policy == "source":
        return 1.0, 1.0
    if policy == "height":
        scale = float(height_cm(target_offsets) / height_cm(source_offsets))
        return scale, scale
    legs = leg_length_cm(target_offsets) / leg_length_cm(source_offsets)
    return (0.0 if policy == "in_place" else legs), legs


def root_displacement(
    displacement: Tensor, policy: str, source_offsets: Tensor, target_offsets: Tensor
) -> Tensor:
    """D_B from D_A under a root policy; the yaw rate is kept.

    Args:
        displacement: (..., 4) D_A, (vx, vy, vz) cm/frame and r rad/frame.
        policy: one of ``ROOT_POLICIES``.
        source_offsets: (22, 3) the source clip's rest offsets, cm.
        target_offsets: (22, 3) gamma_B, cm.
    Returns:
        (..., 4) D_B.
    Raises:
        StarError: for an unknown policy.
    """
    check_last_dims("displacement", displacement, (4,))
    horizontal, vertical = root_scales(policy, source_offsets, target_offsets)
    return displacement * displacement.new_tensor([horizontal, vertical, horizontal, 1.0])
