"""Forward kinematics over a parent list.

Rest pose = identity local rotations (spec §0.1). Joint j's world rotation is
G_j = G_parent ⊗ Q_j and its world position p_j = p_parent + G_parent · offset_j; the root
takes its position from ``root_positions`` when given, else from ``offsets[0]``.

The joints are visited a tree level at a time (all joints of depth d together, their
parents all of depth d - 1), not one at a time: 7 rounds of tensor ops on the 22-joint
canonical skeleton instead of 21. Each joint still gets exactly the products above, so the
result is bit-identical to the joint-by-joint loop; the fewer, larger ops matter because
the losses run FK many times per step on small batches, where every op costs its overhead.
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from functools import lru_cache

import torch
from torch import Tensor

from ._checks import broadcast_shapes, check_last_dims
from .quat import quat_mul, quat_rotate

__all__ = ["forward_kinematics", "joint_vectors", "rest_positions"]


@lru_cache(maxsize=64)
def _levels(parents: tuple[int, ...]) -> tuple[tuple[list[int], list[int]], ...]:
    """Per tree level below the root: (its joints, each one's parent's slot in the level above)."""
    depth = [0] * len(parents)
    for j in range(1, len(parents)):
        depth[j] = depth[parents[j]] + 1
    by_level: list[list[int]] = [[] for _ in range(max(depth) + 1)]
    for j, d in enumerate(depth):
        by_level[d].append(j)
    levels = []
    for above, joints in itertools.pairwise(by_level):
        slot = {j: i for i, j in enumerate(above)}
        levels.append((joints, [slot[parents[j]] for j in joints]))
    return tuple(levels)


@lru_cache(maxsize=64)
def _inverse_order(parents: tuple[int, ...]) -> list[int]:
    """Position of each joint in the level-by-level concatenation."""
    order = [0] + [j for joints, _ in _levels(parents) for j in joints]
    inverse = [0] * len(order)
    for position, j in enumerate(order):
        inverse[j] = position
    return inverse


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
    batch = broadcast_shapes(local_rotations.shape[:-2], offsets.shape[:-2])
    local_rotations = local_rotations.expand(batch + local_rotations.shape[-2:])
    offsets = offsets.expand(batch + offsets.shape[-2:])
    root = offsets[..., 0, :] if root_positions is None else root_positions.expand(batch + (3,))
    parents = tuple(parents)
    rotations: list[Tensor] = [local_rotations[..., :1, :]]  # per level: (..., n_level, 4)
    positions: list[Tensor] = [root[..., None, :]]
    for joints, parent_slots in _levels(parents):
        index = torch.tensor(joints, device=local_rotations.device)
        slots = torch.tensor(parent_slots, device=local_rotations.device)
        parent_rotations = rotations[-1].index_select(-2, slots)
        positions.append(
            positions[-1].index_select(-2, slots)
            + quat_rotate(parent_rotations, offsets.index_select(-2, index))
        )
        rotations.append(quat_mul(parent_rotations, local_rotations.index_select(-2, index)))
    inverse = torch.tensor(_inverse_order(parents), device=local_rotations.device)
    return (
        torch.cat(rotations, dim=-2).index_select(-2, inverse),
        torch.cat(positions, dim=-2).index_select(-2, inverse),
    )


def rest_positions(offsets: Tensor, parents: Sequence[int]) -> Tensor:
    """Joint positions of the rest pose (identity local rotations): the cumulative offsets.

    Bit-identical to ``forward_kinematics(identity, offsets, parents)[1]``: rotating by the
    identity quaternion returns each offset exactly, so this only skips the quaternion
    products (the losses pose a rest skeleton per mesh, every step).

    Args:
        offsets: (..., J, 3) rest offsets from the parent, cm; row 0 is the root position.
        parents: J parent indices, as ``forward_kinematics``.
    Returns:
        (..., J, 3) rest positions.
    """
    check_last_dims("offsets", offsets, (len(parents), 3))
    parents = tuple(parents)
    positions = [offsets[..., :1, :]]
    for joints, parent_slots in _levels(parents):
        index = torch.tensor(joints, device=offsets.device)
        slots = torch.tensor(parent_slots, device=offsets.device)
        positions.append(positions[-1].index_select(-2, slots) + offsets.index_select(-2, index))
    inverse = torch.tensor(_inverse_order(parents), device=offsets.device)
    return torch.cat(positions, dim=-2).index_select(-2, inverse)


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
