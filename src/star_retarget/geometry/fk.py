"""Forward kinematics over a parent list.

Rest pose = identity local rotations (spec §0.1). Joint j's world rotation is
G_j = G_parent ⊗ Q_j and its world position p_j = p_parent + G_parent · offset_j; the root
takes its position from ``root_positions`` when given, else from ``offsets[0]``.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torch import Tensor

from ._checks import check_last_dims
from .quat import quat_mul, quat_rotate

__all__ = ["forward_kinematics", "joint_vectors"]


def forward_kinematics(
    local_rotations: Tensor,
    offsets: Tensor,
    parents: Sequence[int],
    root_positions: Tensor | None = None,
) -> tuple[Tensor, Tensor]:
    """Global rotations and positions of every joint.

    Args:
        local_rotations: (..., J, 4) unit local rotations (w, x, y, z); joint 0's is global.
        offsets: (..., J, 3) rest offsets from the parent, broadcastable against
            local_rotations' leading axes (a single (J, 3) skeleton is typical), cm.
        parents: J parent indices, root first with -1, ``parents[j] < j``.
        root_positions: optional (..., 3) world root positions; default ``offsets[..., 0, :]``.
    Returns:
        global_rotations (..., J, 4) and positions (..., J, 3), in the frame the root lives in.
    Raises:
        ValueError: on mismatched shapes or a parent list that is not topologically sorted.
    """
    check_last_dims("local_rotations", local_rotations, (len(parents), 4))
    check_last_dims("offsets", offsets, (len(parents), 3))
    if parents[0] != -1 or any(not 0 <= p < j for j, p in enumerate(parents) if j > 0):
        raise ValueError("parents must start with -1 and satisfy 0 <= parents[j] < j")
    batch = torch.broadcast_shapes(local_rotations.shape[:-2], offsets.shape[:-2])
    local_rotations = local_rotations.expand(batch + local_rotations.shape[-2:])
    offsets = offsets.expand(batch + offsets.shape[-2:])
    root = offsets[..., 0, :] if root_positions is None else root_positions.expand(batch + (3,))
    rotations: list[Tensor] = [local_rotations[..., 0, :]]
    positions: list[Tensor] = [root]
    for j in range(1, len(parents)):
        p = parents[j]
        positions.append(positions[p] + quat_rotate(rotations[p], offsets[..., j, :]))
        rotations.append(quat_mul(rotations[p], local_rotations[..., j, :]))
    return torch.stack(rotations, dim=-2), torch.stack(positions, dim=-2)


def joint_vectors(
    global_rotations: Tensor, local_vector: Sequence[float] = (0.0, 0.0, 1.0)
) -> Tensor:
    """World directions of a vector bound to every joint's own frame (Decision 8).

    Args:
        global_rotations: (..., J, 4) from ``forward_kinematics``.
        local_vector: the bound vector J_k in each joint's frame; (0, 0, 1) as [C].
    Returns:
        (..., J, 3) unit directions G_k · J_k.
    """
    vector = global_rotations.new_tensor(local_vector)
    return quat_rotate(global_rotations, vector.expand(global_rotations.shape[:-1] + (3,)))
