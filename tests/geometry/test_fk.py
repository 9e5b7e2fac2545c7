"""Forward kinematics: rest pose, analytic chains, bound vectors, gradients."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from torch.testing import assert_close

from star_retarget.core import CANONICAL_PARENTS, Skeleton
from star_retarget.geometry import (
    axis_angle_to_quat,
    forward_kinematics,
    joint_vectors,
    quat_identity,
    quat_mul,
    quat_normalize,
    quat_rotate,
    rest_positions,
)

from ._synthetic import synthetic_offsets


def test_rest_pose_gives_cumulative_offsets() -> None:
    offsets = synthetic_offsets()
    rotations, positions = forward_kinematics(
        quat_identity((22,), like=offsets), offsets, CANONICAL_PARENTS
    )
    expected = Skeleton.canonical(offsets.numpy()).rest_positions_cm
    assert_close(positions, torch.from_numpy(np.array(expected)))
    assert_close(rotations, quat_identity((22,), like=offsets))


def test_rest_positions_are_the_rest_pose_fk_bit_for_bit() -> None:
    offsets = torch.stack([synthetic_offsets() * scale for scale in (0.7, 1.0, 1.3)])  # (3, 22, 3)
    _, expected = forward_kinematics(
        quat_identity((3, 22), like=offsets), offsets, CANONICAL_PARENTS
    )
    assert torch.equal(rest_positions(offsets, CANONICAL_PARENTS), expected)


def test_two_bone_chain_bent_at_elbow() -> None:
    offsets = torch.tensor([[0.0, 0, 0], [10.0, 0, 0], [5.0, 0, 0]], dtype=torch.float64)
    bend = axis_angle_to_quat(torch.tensor([0.0, 0, 1], dtype=torch.float64),
                              torch.tensor(math.pi / 2, dtype=torch.float64))  # fmt: skip
    rotations = torch.stack((quat_identity(like=offsets), bend, quat_identity(like=offsets)))
    root = torch.tensor([1.0, 2.0, 3.0], dtype=torch.float64)
    _, positions = forward_kinematics(rotations, offsets, (-1, 0, 1), root)
    # The second bone (5 cm along +X) turns 90° about +Z at joint 1: it points along +Y.
    assert_close(
        positions, torch.tensor([[1.0, 2, 3], [11, 2, 3], [11, 7, 3]], dtype=torch.float64)
    )


def test_batched_and_joint_vectors() -> None:
    g = torch.Generator().manual_seed(0)
    q = quat_normalize(torch.randn(4, 7, 22, 4, generator=g, dtype=torch.float64))
    rotations, positions = forward_kinematics(q, synthetic_offsets(), CANONICAL_PARENTS)
    assert positions.shape == (4, 7, 22, 3) and rotations.shape == (4, 7, 22, 4)
    vectors = joint_vectors(rotations)
    assert_close(
        torch.linalg.vector_norm(vectors, dim=-1), torch.ones(4, 7, 22, dtype=torch.float64)
    )
    # At rest the bound vector is (0, 0, 1) for every joint (Decision 8).
    rest, _ = forward_kinematics(
        quat_identity((22,), like=q), synthetic_offsets(), CANONICAL_PARENTS
    )
    assert_close(joint_vectors(rest), torch.tensor([0.0, 0, 1], dtype=torch.float64).expand(22, 3))


def _joint_by_joint(q: torch.Tensor, offsets: torch.Tensor, parents: tuple[int, ...], root):
    """The textbook loop, one joint at a time: the reference for the level-order FK."""
    rotations, positions = [q[..., 0, :]], [root]
    for j in range(1, len(parents)):
        p = parents[j]
        positions.append(positions[p] + quat_rotate(rotations[p], offsets[..., j, :]))
        rotations.append(quat_mul(rotations[p], q[..., j, :]))
    return torch.stack(rotations, dim=-2), torch.stack(positions, dim=-2)


@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_level_order_equals_joint_by_joint_bit_for_bit(dtype: torch.dtype) -> None:
    g = torch.Generator().manual_seed(2)
    q = quat_normalize(torch.randn(3, 5, 22, 4, generator=g, dtype=dtype))
    offsets = synthetic_offsets().to(dtype).expand(3, 5, 22, 3)
    root = torch.randn(3, 5, 3, generator=g, dtype=dtype)
    expected = _joint_by_joint(q, offsets, CANONICAL_PARENTS, root)
    got = forward_kinematics(q, offsets, CANONICAL_PARENTS, root)
    assert torch.equal(got[0], expected[0]) and torch.equal(got[1], expected[1])
    # A parent list that is not level-sorted (a chain hanging off a later joint).
    parents = (-1, 0, 0, 1, 2, 4, 3)
    q7, off7 = q[..., :7, :], offsets[..., :7, :]
    expected = _joint_by_joint(q7, off7, parents, root)
    got = forward_kinematics(q7, off7, parents, root)
    assert torch.equal(got[0], expected[0]) and torch.equal(got[1], expected[1])


def test_bad_parents_rejected() -> None:
    with pytest.raises(ValueError, match="parents"):
        forward_kinematics(torch.zeros(3, 4), torch.zeros(3, 3), (-1, 2, 0))


def test_gradcheck() -> None:
    g = torch.Generator().manual_seed(1)
    q = quat_normalize(torch.randn(2, 22, 4, generator=g, dtype=torch.float64)).requires_grad_(True)
    offsets = synthetic_offsets().requires_grad_(True)

    def fk(q: torch.Tensor, o: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        rotations, positions = forward_kinematics(q, o, CANONICAL_PARENTS)
        return positions, joint_vectors(rotations)

    assert torch.autograd.gradcheck(fk, (q, offsets))
