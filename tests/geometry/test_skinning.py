"""Linear blend skinning: rest pose, rigid motion, normals, chunking, gradients."""

from __future__ import annotations

import torch
from torch.testing import assert_close

from star_retarget.core import CANONICAL_PARENTS
from star_retarget.geometry import (
    forward_kinematics,
    quat_identity,
    quat_normalize,
    quat_rotate,
    skin,
)

from ._synthetic import synthetic_offsets


def _mesh(num_vertices: int = 300, seed: int = 0) -> tuple[torch.Tensor, ...]:
    g = torch.Generator().manual_seed(seed)
    vertices = torch.randn(num_vertices, 3, generator=g, dtype=torch.float64) * 30 + 90
    weights = torch.rand(num_vertices, 22, generator=g, dtype=torch.float64) ** 4
    weights = weights / weights.sum(-1, keepdim=True)
    normals = torch.nn.functional.normalize(
        torch.randn(num_vertices, 3, generator=g, dtype=torch.float64), dim=-1
    )
    return vertices, weights, normals


def test_rest_pose_reproduces_the_mesh() -> None:
    vertices, weights, normals = _mesh()
    offsets = synthetic_offsets()
    rotations, positions = forward_kinematics(
        quat_identity((22,), like=offsets), offsets, CANONICAL_PARENTS
    )
    posed, posed_normals = skin(vertices, weights, positions, rotations, positions, normals)
    assert_close(posed, vertices)
    assert_close(posed_normals, normals)


def test_rigid_root_motion_moves_everything_rigidly() -> None:
    vertices, weights, normals = _mesh()
    offsets = synthetic_offsets()
    _, bind = forward_kinematics(quat_identity((22,), like=offsets), offsets, CANONICAL_PARENTS)
    turn = quat_normalize(torch.tensor([0.8, 0.1, 0.5, -0.2], dtype=torch.float64))
    local = quat_identity((22,), like=offsets)
    local[0] = turn
    shift = torch.tensor([5.0, -3.0, 12.0], dtype=torch.float64)
    rotations, positions = forward_kinematics(local, offsets, CANONICAL_PARENTS, bind[0] + shift)
    posed, posed_normals = skin(vertices, weights, bind, rotations, positions, normals)
    assert_close(posed, quat_rotate(turn, vertices - bind[0]) + bind[0] + shift)
    assert_close(posed_normals, quat_rotate(turn, normals))


def test_chunking_and_batching_do_not_change_the_result() -> None:
    vertices, weights, normals = _mesh(1000)
    offsets = synthetic_offsets()
    _, bind = forward_kinematics(quat_identity((22,), like=offsets), offsets, CANONICAL_PARENTS)
    g = torch.Generator().manual_seed(3)
    q = quat_normalize(torch.randn(2, 5, 22, 4, generator=g, dtype=torch.float64))
    rotations, positions = forward_kinematics(q, offsets, CANONICAL_PARENTS)
    full, full_n = skin(vertices, weights, bind, rotations, positions, normals, chunk_size=10_000)
    chunked, chunked_n = skin(vertices, weights, bind, rotations, positions, normals, chunk_size=77)
    assert full.shape == (2, 5, 1000, 3)
    assert_close(full, chunked)
    assert_close(full_n, chunked_n)
    one, _ = skin(vertices, weights, bind, rotations[1, 3], positions[1, 3])
    assert_close(one, full[1, 3])


def test_gradcheck() -> None:
    vertices, weights, normals = _mesh(20)
    offsets = synthetic_offsets()
    _, bind = forward_kinematics(quat_identity((22,), like=offsets), offsets, CANONICAL_PARENTS)
    g = torch.Generator().manual_seed(4)
    q = quat_normalize(torch.randn(2, 22, 4, generator=g, dtype=torch.float64)).requires_grad_(True)

    def posed(q: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        rotations, positions = forward_kinematics(q, offsets, CANONICAL_PARENTS)
        v, n = skin(vertices, weights, bind, rotations, positions, normals, chunk_size=7)
        return v, n

    assert torch.autograd.gradcheck(posed, (q,))


def test_a_vertex_set_per_pose_equals_gathering_from_the_shared_set() -> None:
    vertices, weights, normals = _mesh(200)
    offsets = synthetic_offsets()
    _, bind = forward_kinematics(quat_identity((22,), like=offsets), offsets, CANONICAL_PARENTS)
    g = torch.Generator().manual_seed(5)
    q = quat_normalize(torch.randn(6, 22, 4, generator=g, dtype=torch.float64))
    rotations, positions = forward_kinematics(q, offsets, CANONICAL_PARENTS)
    shared, shared_n = skin(vertices, weights, bind, rotations, positions, normals)
    idx = torch.randint(200, (6, 50), generator=g)  # a different subset for every pose
    picked, picked_n = skin(
        vertices[idx], weights[idx], bind, rotations, positions, normals[idx], chunk_size=16
    )
    rows = torch.arange(6)[:, None]
    assert_close(picked, shared[rows, idx])
    assert_close(picked_n, shared_n[rows, idx])
