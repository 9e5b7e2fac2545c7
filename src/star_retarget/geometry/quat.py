"""Batched, differentiable quaternion maths.

Layout (w, x, y, z), real part first; Hamilton product. ``quat_mul(a, b)`` is the rotation
R(a) @ R(b): it applies b first, then a (spec §0). Matrices rotate column vectors:
``v' = R @ v``. Euler angles are intrinsic in the order given: order "XYZ" means
q_x(θx) ⊗ q_y(θy) ⊗ q_z(θz), as BVH channels are read (spec §0). Signs are never
canonicalised implicitly: call ``quat_standardize`` or ``quat_make_continuous``.

Every function works on trailing axes and broadcasts over leading ones.
"""

from __future__ import annotations

import torch
from torch import Tensor

from ._checks import broadcast_shapes, check_last_dims

__all__ = [
    "EULER_ORDERS",
    "quat_identity",
    "quat_mul",
    "quat_conjugate",
    "quat_inverse",
    "quat_normalize",
    "quat_rotate",
    "quat_to_matrix",
    "matrix_to_quat",
    "axis_angle_to_quat",
    "quat_between",
    "euler_to_quat",
    "quat_to_euler",
    "quat_to_rot6d",
    "rot6d_to_quat",
    "quat_slerp",
    "quat_standardize",
    "quat_make_continuous",
    "quat_angle",
]

EULER_ORDERS: tuple[str, ...] = ("XYZ", "XZY", "YXZ", "YZX", "ZXY", "ZYX")
_AXIS = {"X": 0, "Y": 1, "Z": 2}


def quat_identity(shape: tuple[int, ...] = (), *, like: Tensor | None = None) -> Tensor:
    """Identity quaternions (1, 0, 0, 0) of shape ``(*shape, 4)``, dtype/device of ``like``."""
    kwargs = {} if like is None else {"dtype": like.dtype, "device": like.device}
    q = torch.zeros((*shape, 4), **kwargs)
    q[..., 0] = 1.0
    return q


def quat_mul(a: Tensor, b: Tensor) -> Tensor:
    """Hamilton product a ⊗ b of (w, x, y, z) quaternions; broadcasts like torch.

    R(a ⊗ b) = R(a) @ R(b): the result applies b first, then a.

    Args:
        a, b: (..., 4) quaternions, broadcastable against each other.
    Returns:
        (..., 4) product, not renormalised.
    Raises:
        ValueError: if the last dimension of a or b is not 4.
    """
    check_last_dims("a", a, (4,))
    check_last_dims("b", b, (4,))
    aw, ax, ay, az = a.unbind(-1)
    bw, bx, by, bz = b.unbind(-1)
    return torch.stack(
        (
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ),
        dim=-1,
    )


def quat_conjugate(q: Tensor) -> Tensor:
    """(w, -x, -y, -z): the inverse of a unit quaternion. (..., 4) -> (..., 4)."""
    check_last_dims("q", q, (4,))
    return q * q.new_tensor([1.0, -1.0, -1.0, -1.0])


def quat_inverse(q: Tensor, eps: float = 1e-12) -> Tensor:
    """Inverse q^-1 = conj(q) / |q|^2 of any non-zero quaternion. (..., 4) -> (..., 4)."""
    return quat_conjugate(q) / (q * q).sum(-1, keepdim=True).clamp_min(eps)


def quat_normalize(q: Tensor, eps: float = 1e-12) -> Tensor:
    """q / max(|q|, eps); finite gradient at q = 0. (..., 4) -> (..., 4)."""
    check_last_dims("q", q, (4,))
    return q / torch.linalg.vector_norm(q, dim=-1, keepdim=True).clamp_min(eps)


def quat_rotate(q: Tensor, v: Tensor) -> Tensor:
    """Rotate vectors by unit quaternions: q ⊗ (0, v) ⊗ q* (spec §0).

    Args:
        q: (..., 4) unit quaternions.
        v: (..., 3) vectors, broadcastable against q's leading axes.
    Returns:
        (..., 3) rotated vectors.
    """
    check_last_dims("q", q, (4,))
    check_last_dims("v", v, (3,))
    shape = broadcast_shapes(q.shape[:-1], v.shape[:-1])
    q, v = q.expand(shape + (4,)), v.expand(shape + (3,))
    w, u = q[..., :1], q[..., 1:]
    # Rodrigues form of q v q*, cheaper than two products: v + 2w(u×v) + 2u×(u×v).
    t = 2.0 * torch.linalg.cross(u, v)
    return v + w * t + torch.linalg.cross(u, t)


def quat_to_matrix(q: Tensor) -> Tensor:
    """Rotation matrices of quaternions, normalised first (spec §0). (..., 4) -> (..., 3, 3)."""
    check_last_dims("q", q, (4,))
    w, x, y, z = quat_normalize(q).unbind(-1)
    m = torch.stack(
        (
            1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y),
            2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x),
            2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y),
        ),
        dim=-1,
    )  # fmt: skip
    return m.reshape(q.shape[:-1] + (3, 3))


def _sqrt_positive_part(x: Tensor) -> Tensor:
    """sqrt(max(x, 0)) with a zero (not infinite) gradient where x <= 0."""
    out = torch.zeros_like(x)
    positive = x > 0
    out[positive] = torch.sqrt(x[positive])
    return out


def matrix_to_quat(m: Tensor) -> Tensor:
    """Quaternions (w >= 0) of rotation matrices. (..., 3, 3) -> (..., 4).

    Each of the four candidate formulas divides by one of 4w², 4x², 4y², 4z²; the one with
    the largest denominator is kept, so the result is stable everywhere (also at π turns).
    """
    check_last_dims("m", m, (3, 3))
    m00, m01, m02, m10, m11, m12, m20, m21, m22 = m.reshape(m.shape[:-2] + (9,)).unbind(-1)
    q_abs = _sqrt_positive_part(
        torch.stack(
            (
                1.0 + m00 + m11 + m22,
                1.0 + m00 - m11 - m22,
                1.0 - m00 + m11 - m22,
                1.0 - m00 - m11 + m22,
            ),
            dim=-1,
        )
    )
    candidates = torch.stack(
        (
            torch.stack((q_abs[..., 0] ** 2, m21 - m12, m02 - m20, m10 - m01), dim=-1),
            torch.stack((m21 - m12, q_abs[..., 1] ** 2, m10 + m01, m02 + m20), dim=-1),
            torch.stack((m02 - m20, m10 + m01, q_abs[..., 2] ** 2, m12 + m21), dim=-1),
            torch.stack((m10 - m01, m20 + m02, m21 + m12, q_abs[..., 3] ** 2), dim=-1),
        ),
        dim=-2,
    ) / (2.0 * q_abs[..., None].clamp_min(0.1))
    best = q_abs.argmax(dim=-1)
    q = torch.gather(candidates, -2, best[..., None, None].expand(best.shape + (1, 4)))[..., 0, :]
    return quat_standardize(q)


def axis_angle_to_quat(axis: Tensor, angle_rad: Tensor) -> Tensor:
    """Rotation by ``angle_rad`` about unit ``axis``: (cos θ/2, sin θ/2 · axis).

    Args:
        axis: (..., 3) unit axes.
        angle_rad: (...) angles, radians.
    Returns:
        (..., 4) unit quaternions.
    """
    check_last_dims("axis", axis, (3,))
    half = 0.5 * angle_rad[..., None]
    return torch.cat((torch.cos(half), torch.sin(half) * axis), dim=-1)


def quat_between(a: Tensor, b: Tensor, eps: float = 1e-9) -> Tensor:
    """The least rotation taking direction a to direction b (the shortest arc).

    q = normalise(1 + â·b̂, â × b̂); for opposite directions, π about an axis perpendicular
    to a (the cross product of a with the coordinate axis it is least aligned with).

    Args:
        a, b: (..., 3) non-zero vectors, broadcastable against each other.
        eps: where 1 + â·b̂ falls below it, the directions count as opposite.
    Returns:
        (..., 4) unit quaternions with q · â = b̂.
    """
    check_last_dims("a", a, (3,))
    check_last_dims("b", b, (3,))
    shape = broadcast_shapes(a.shape[:-1], b.shape[:-1])
    a = a.expand(shape + (3,)) / torch.linalg.vector_norm(a, dim=-1, keepdim=True)
    b = b.expand(shape + (3,)) / torch.linalg.vector_norm(b, dim=-1, keepdim=True)
    q = torch.cat(((a * b).sum(-1, keepdim=True) + 1.0, torch.linalg.cross(a, b)), dim=-1)
    opposite = q[..., 0] < eps
    if bool(opposite.any()):
        helper = torch.nn.functional.one_hot(a.abs().argmin(dim=-1), 3).to(a.dtype)
        half_turn = torch.cat((torch.zeros_like(a[..., :1]), torch.linalg.cross(a, helper)), -1)
        q = torch.where(opposite[..., None], half_turn, q)
    return quat_normalize(q)


def _check_order(order: str) -> str:
    order = order.upper()
    if order not in EULER_ORDERS:
        raise ValueError(f"order must be one of {', '.join(EULER_ORDERS)}, got {order!r}")
    return order


def euler_to_quat(angles_rad: Tensor, order: str) -> Tensor:
    """Quaternions of intrinsic Euler angles: order "XYZ" gives q_x(a0) ⊗ q_y(a1) ⊗ q_z(a2).

    Args:
        angles_rad: (..., 3) angles in radians, in the order's axis order.
        order: one of ``EULER_ORDERS``.
    Returns:
        (..., 4) unit quaternions (sign as the product gives, not standardised).
    """
    check_last_dims("angles_rad", angles_rad, (3,))
    order = _check_order(order)
    eye = torch.eye(3, dtype=angles_rad.dtype, device=angles_rad.device)
    q = None
    for k, axis in enumerate(order):
        qk = axis_angle_to_quat(eye[_AXIS[axis]], angles_rad[..., k])
        q = qk if q is None else quat_mul(q, qk)
    return q


def quat_to_euler(q: Tensor, order: str) -> Tensor:
    """Intrinsic Euler angles of quaternions; inverse of ``euler_to_quat``.

    The middle angle lies in [-π/2, π/2]; at gimbal lock (middle angle ±π/2) the split
    between the first and last angle is arbitrary but the rotation is exact.

    Args:
        q: (..., 4) quaternions (normalised first).
        order: one of ``EULER_ORDERS``.
    Returns:
        (..., 3) angles in radians, in the order's axis order.
    """
    order = _check_order(order)
    m = quat_to_matrix(q)
    i, j, k = (_AXIS[a] for a in order)
    # R = R_i(a) R_j(b) R_k(c): R[i, k] = s sin b, with s = +1 for cyclic orders (XYZ, YZX, ZXY).
    s = 1.0 if (j - i) % 3 == 1 else -1.0
    a = torch.atan2(-s * m[..., j, k], m[..., k, k])
    b = torch.atan2(s * m[..., i, k], torch.sqrt(m[..., i, i] ** 2 + m[..., i, j] ** 2))
    c = torch.atan2(-s * m[..., i, j], m[..., i, i])
    return torch.stack((a, b, c), dim=-1)


def quat_to_rot6d(q: Tensor) -> Tensor:
    """The 6D rotation representation (Zhou et al. 2019): the first two matrix columns.

    (..., 4) -> (..., 6), laid out as (column 0, column 1).
    """
    m = quat_to_matrix(q)
    return torch.cat((m[..., :, 0], m[..., :, 1]), dim=-1)


def rot6d_to_quat(d6: Tensor, eps: float = 1e-12) -> Tensor:
    """Inverse of ``quat_to_rot6d`` by Gram-Schmidt; any (..., 6) input gives a rotation.

    (..., 6) -> (..., 4) with w >= 0.
    """
    check_last_dims("d6", d6, (6,))
    a, b = d6[..., :3], d6[..., 3:]
    x = a / torch.sqrt((a * a).sum(-1, keepdim=True) + eps)
    b = b - (x * b).sum(-1, keepdim=True) * x
    y = b / torch.sqrt((b * b).sum(-1, keepdim=True) + eps)
    z = torch.linalg.cross(x, y)
    return matrix_to_quat(torch.stack((x, y, z), dim=-1))


def quat_standardize(q: Tensor) -> Tensor:
    """The same rotation with w >= 0. (..., 4) -> (..., 4)."""
    check_last_dims("q", q, (4,))
    return torch.where(q[..., :1] < 0, -q, q)


def quat_make_continuous(q: Tensor, dim: int = 0) -> Tensor:
    """Flip signs along ``dim`` (time) so that consecutive quaternions have q_t · q_t-1 >= 0.

    Args:
        q: (..., 4) quaternions; ``dim`` indexes time and must not be the last axis.
    Returns:
        quaternions of the same rotations, sign-continuous along ``dim``.
    """
    check_last_dims("q", q, (4,))
    dim = dim % q.ndim
    if dim == q.ndim - 1:
        raise ValueError("dim must not be the quaternion axis")
    dots = (q.narrow(dim, 1, q.shape[dim] - 1) * q.narrow(dim, 0, q.shape[dim] - 1)).sum(-1)
    flips = torch.cumsum((dots < 0).to(torch.int64), dim=dim)
    flips = torch.cat((torch.zeros_like(flips.narrow(dim, 0, 1)), flips), dim=dim)
    sign = 1.0 - 2.0 * (flips % 2).to(q.dtype)
    return q * sign[..., None]


def quat_slerp(q0: Tensor, q1: Tensor, t: Tensor | float, eps: float = 1e-7) -> Tensor:
    """Spherical linear interpolation along the shorter arc.

    Args:
        q0, q1: (..., 4) unit quaternions.
        t: interpolation weight(s), broadcastable to (...); 0 gives q0, 1 gives ±q1.
    Returns:
        (..., 4) unit quaternions.
    """
    check_last_dims("q0", q0, (4,))
    check_last_dims("q1", q1, (4,))
    t = torch.as_tensor(t, dtype=q0.dtype, device=q0.device)[..., None]
    dot = (q0 * q1).sum(-1, keepdim=True)
    q1 = torch.where(dot < 0, -q1, q1)
    dot = dot.abs().clamp(max=1.0)
    theta = torch.acos(dot.clamp(max=1.0 - eps))
    sin_theta = torch.sin(theta)
    near = dot > 1.0 - 1e-4  # nearly parallel: lerp is exact to O(θ²) and avoids 0/0
    w0 = torch.where(near, 1.0 - t, torch.sin((1.0 - t) * theta) / sin_theta)
    w1 = torch.where(near, t, torch.sin(t * theta) / sin_theta)
    return quat_normalize(w0 * q0 + w1 * q1)


def quat_angle(q: Tensor) -> Tensor:
    """Rotation angle in [0, π] of unit quaternions, via atan2. (..., 4) -> (...)."""
    check_last_dims("q", q, (4,))
    return 2.0 * torch.atan2(torch.linalg.vector_norm(q[..., 1:], dim=-1), q[..., 0].abs())
