"""Foot metrics of a retargeted clip: foot skate, floor penetration and floor float.

Beyond the paper (which has no foot metric). The floor is the plane y = ``floor_cm`` of the
world the clip lives in (the source's floor, y = 0 in a Mixamo or CMU file); contacts are the
source's (``metrics.contacts``), since the source says when a foot should be planted.

- Foot skate: the mean horizontal (x/z) speed of a foot joint over the frame steps t -> t+1
  in which the source has that joint in contact at both ends, cm/s. Heel contacts are measured
  on the ankle joint, toe contacts on the toe joint, pooled.
- Floor penetration: per frame, the depth below the floor of the lowest foot vertex (0 when it
  is on or above it); its mean over frames and its maximum, cm.
- Floor float: the mean height above the floor of a foot's lowest vertex over the frames the
  source has that foot in contact (0 when it is below), cm.

Positions are world, cm, Y up. Tensors in, tensors out; a metric without any frame to average
is NaN (a clip without contacts has no skate).
"""

from __future__ import annotations

import torch
from torch import Tensor

from ..geometry._checks import check_last_dims

__all__ = ["floor_float", "floor_penetration", "foot_skate"]


def foot_skate(positions_cm: Tensor, contacts: Tensor, fps: float) -> Tensor:
    """Mean horizontal speed of points over the steps where they are in contact at both ends.

    Args:
        positions_cm: (T, P, 3) world positions of the measured joints, cm.
        contacts: (T, P) bool, the source's contact of each joint.
        fps: frames per second.
    Returns:
        () mean speed, cm/s; NaN without a contact step.
    Raises:
        ValueError: on mismatched shapes.
    """
    check_last_dims("positions_cm", positions_cm, (3,))
    if contacts.shape != positions_cm.shape[:-1]:
        expected = tuple(positions_cm.shape[:-1])
        raise ValueError(f"contacts must have shape {expected}, got {tuple(contacts.shape)}")
    step = positions_cm[1:, :, [0, 2]] - positions_cm[:-1, :, [0, 2]]  # (T-1, P, 2)
    speed = torch.linalg.vector_norm(step, dim=-1) * fps
    held = contacts[1:] & contacts[:-1]
    if not bool(held.any()):
        return positions_cm.new_tensor(float("nan"))
    return speed[held].mean()


def floor_penetration(lowest_y_cm: Tensor, floor_cm: float = 0.0) -> tuple[Tensor, Tensor]:
    """Mean and maximum depth of the lowest foot vertex below the floor.

    Args:
        lowest_y_cm: (T,) height of the lowest foot vertex in each frame (both feet), cm.
        floor_cm: the floor's height, cm.
    Returns:
        () mean depth over frames and () maximum depth, cm, both >= 0.
    """
    depth = (floor_cm - lowest_y_cm).clamp(min=0.0)
    return depth.mean(), depth.max()


def floor_float(lowest_y_cm: Tensor, contacts: Tensor, floor_cm: float = 0.0) -> Tensor:
    """Mean height of a foot's lowest vertex above the floor while the foot is in contact.

    Args:
        lowest_y_cm: (T, F) height of each foot's lowest vertex, cm.
        contacts: (T, F) bool, the source's foot contacts.
        floor_cm: the floor's height, cm.
    Returns:
        () mean height over contact frames, cm (NaN without contact).
    Raises:
        ValueError: on mismatched shapes.
    """
    if contacts.shape != lowest_y_cm.shape:
        raise ValueError(
            f"contacts must have shape {tuple(lowest_y_cm.shape)}, got {tuple(contacts.shape)}"
        )
    if not bool(contacts.any()):
        return lowest_y_cm.new_tensor(float("nan"))
    return (lowest_y_cm - floor_cm).clamp(min=0.0)[contacts].mean()
