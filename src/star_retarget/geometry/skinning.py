"""Linear blend skinning of vertices and normals.

Bind pose: identity joint rotations, joint world positions ``bind_positions`` (the rest
skeleton's cumulative offsets). Bone j's skinning transform maps a bind-pose point v to
G_j (v − b_j) + p_j, with G_j, p_j the posed global rotation and position. A vertex is
v' = Σ_j w_vj (G_j (v − b_j) + p_j); a normal n' = normalise(Σ_j w_vj G_j n) (the
inverse-transpose of a rotation is itself, spec Decision 4).
"""

from __future__ import annotations

import torch
from torch import Tensor

from ._checks import check_last_dims
from .quat import quat_to_matrix

__all__ = ["skin", "DEFAULT_CHUNK_SIZE"]

DEFAULT_CHUNK_SIZE = 4096


def _apply(m: Tensor, x: Tensor) -> Tensor:
    """(N, v, 3) rows m_v x_v for (N, v, 3, 3) matrices and (v, 3) or (N, v, 3) vectors.

    Written out by column: torch.matmul's N·v 3x3 products took 2.1x as long on one CPU
    thread (120 x 4096); float32 LBS with normals went from 85 to 70 ms in
    ``benchmarks/kinematics.py --threads 1``.
    """
    return m[..., 0] * x[..., 0:1] + m[..., 1] * x[..., 1:2] + m[..., 2] * x[..., 2:3]


def skin(
    rest_vertices: Tensor,
    skinning_weights: Tensor,
    bind_positions: Tensor,
    global_rotations: Tensor,
    global_positions: Tensor,
    rest_normals: Tensor | None = None,
    chunk_size: int = DEFAULT_CHUNK_SIZE,
) -> tuple[Tensor, Tensor | None]:
    """Pose vertices (and normals) by linear blend skinning, batched over leading axes.

    Args:
        rest_vertices: (V, 3) bind-pose vertices, cm, same frame as ``bind_positions``; or
            (..., V, 3) with leading axes broadcastable to the pose batch, to skin a different
            vertex set per pose (e.g. each frame's nearest references).
        skinning_weights: (V, J) or (..., V, J) weights, rows summing to 1.
        bind_positions: (J, 3) joint world positions in the bind pose, cm.
        global_rotations: (..., J, 4) posed global joint rotations.
        global_positions: (..., J, 3) posed global joint positions, cm.
        rest_normals: optional (V, 3) or (..., V, 3) unit bind-pose normals.
        chunk_size: vertices per chunk. Peak extra memory is about
            N · chunk_size · 12 · itemsize bytes with N the product of the leading axes
            (B · T): 960 frames x 4096 vertices in float32 is 189 MB.
    Returns:
        vertices (..., V, 3), cm, and normals (..., V, 3) (unit) or None.
    """
    num_joints = skinning_weights.shape[-1]
    num_vertices = rest_vertices.shape[-2] if rest_vertices.ndim >= 2 else -1
    check_last_dims("rest_vertices", rest_vertices, (num_vertices, 3))
    check_last_dims("skinning_weights", skinning_weights, (num_vertices, num_joints))
    check_last_dims("bind_positions", bind_positions, (num_joints, 3))
    check_last_dims("global_rotations", global_rotations, (num_joints, 4))
    check_last_dims("global_positions", global_positions, (num_joints, 3))
    if chunk_size < 1:
        raise ValueError(f"chunk_size must be >= 1, got {chunk_size}")
    batch = global_rotations.shape[:-2]
    rot = quat_to_matrix(global_rotations).reshape(-1, num_joints, 9)  # (N, J, 9)
    # Translation of each bone's transform: p_j − G_j b_j.
    trans = global_positions.reshape(-1, num_joints, 3) - torch.einsum(
        "njab,jb->nja", rot.view(-1, num_joints, 3, 3), bind_positions
    )
    bone = torch.cat((rot, trans), dim=-1)  # (N, J, 12)

    def per_pose(x: Tensor | None) -> Tensor | None:
        """(V, C) stays shared by every pose; (..., V, C) becomes (N, V, C)."""
        if x is None or x.ndim == 2:
            return x
        return x.expand(batch + x.shape[-2:]).reshape(-1, *x.shape[-2:])

    rest_vertices, skinning_weights = per_pose(rest_vertices), per_pose(skinning_weights)
    rest_normals = per_pose(rest_normals)
    vertices, normals = [], []
    for start in range(0, num_vertices, chunk_size):
        chunk = slice(start, start + chunk_size)
        blended = torch.matmul(skinning_weights[..., chunk, :], bone)  # (N, v, 12)
        m = blended[..., :9].unflatten(-1, (3, 3))  # (N, v, 3, 3)
        vertices.append(_apply(m, rest_vertices[..., chunk, :]) + blended[..., 9:])
        if rest_normals is not None:
            n = _apply(m, rest_normals[..., chunk, :])
            normals.append(n / torch.linalg.vector_norm(n, dim=-1, keepdim=True).clamp_min(1e-12))
    out_shape = batch + (num_vertices, 3)
    out_v = torch.cat(vertices, dim=-2).reshape(out_shape)
    if rest_normals is None:
        return out_v, None
    return out_v, torch.cat(normals, dim=-2).reshape(out_shape)
