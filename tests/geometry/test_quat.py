"""Quaternion kernels: analytic cases, round trips, broadcasting, gradients (float64, seeded)."""

from __future__ import annotations

import math

import pytest
import torch
from torch.testing import assert_close

from star_retarget.geometry import (
    EULER_ORDERS,
    axis_angle_to_quat,
    euler_to_quat,
    matrix_to_quat,
    quat_angle,
    quat_between,
    quat_conjugate,
    quat_identity,
    quat_inverse,
    quat_make_continuous,
    quat_mul,
    quat_normalize,
    quat_rotate,
    quat_slerp,
    quat_standardize,
    quat_to_euler,
    quat_to_matrix,
    quat_to_rot6d,
    rot6d_to_quat,
)

# float64 maths on unit quaternions is exact to ~1e-15 per op; 1e-10 leaves room for chains.
ATOL = 1e-10


def random_quats(*shape: int, seed: int = 0) -> torch.Tensor:
    g = torch.Generator().manual_seed(seed)
    return quat_normalize(torch.randn(*shape, 4, generator=g, dtype=torch.float64))


def test_quarter_turn_about_y_takes_z_to_x() -> None:
    q = axis_angle_to_quat(
        torch.tensor([0.0, 1.0, 0.0], dtype=torch.float64),
        torch.tensor(math.pi / 2, dtype=torch.float64),
    )
    assert_close(quat_rotate(q, torch.tensor([0.0, 0.0, 1.0], dtype=torch.float64)),
                 torch.tensor([1.0, 0.0, 0.0], dtype=torch.float64), atol=ATOL, rtol=0)  # fmt: skip


def test_product_is_matrix_product_and_applies_b_first() -> None:
    a, b = random_quats(100, seed=1), random_quats(100, seed=2)
    assert_close(
        quat_to_matrix(quat_mul(a, b)), quat_to_matrix(a) @ quat_to_matrix(b), atol=ATOL, rtol=0
    )
    v = torch.randn(100, 3, dtype=torch.float64)
    assert_close(
        quat_rotate(quat_mul(a, b), v), quat_rotate(a, quat_rotate(b, v)), atol=ATOL, rtol=0
    )


def test_inverse_and_identity() -> None:
    q = random_quats(50)
    ident = quat_identity((50,), like=q)
    assert_close(quat_mul(q, quat_conjugate(q)), ident, atol=ATOL, rtol=0)
    assert_close(quat_mul(quat_inverse(3.0 * q), 3.0 * q), ident, atol=ATOL, rtol=0)
    assert_close(quat_mul(ident, q), q)


def test_broadcasting() -> None:
    assert quat_mul(random_quats(3, 1), random_quats(5)).shape == (3, 5, 4)
    assert quat_rotate(random_quats(3, 1), torch.zeros(5, 3, dtype=torch.float64)).shape == (
        3,
        5,
        3,
    )


def test_shape_errors_name_the_argument() -> None:
    with pytest.raises(ValueError, match=r"a must have shape \(\.\.\., 4\), got \(120, 22, 3\)"):
        quat_mul(torch.zeros(120, 22, 3), torch.zeros(4))


def test_matrix_round_trip_including_half_turns() -> None:
    q = random_quats(200)
    half_turns = torch.tensor([[0.0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1], [0, 0.6, 0.8, 0]],
                              dtype=torch.float64)  # fmt: skip
    q = torch.cat((q, half_turns, quat_identity((1,), like=q)))
    assert_close(matrix_to_quat(quat_to_matrix(q)), quat_standardize(q), atol=ATOL, rtol=0)


@pytest.mark.parametrize("order", EULER_ORDERS)
def test_euler_round_trip(order: str) -> None:
    q = random_quats(300, seed=3)
    angles = quat_to_euler(q, order)
    assert_close(
        quat_standardize(euler_to_quat(angles, order)), quat_standardize(q), atol=ATOL, rtol=0
    )
    assert angles[..., 1].abs().max() <= math.pi / 2 + 1e-12


@pytest.mark.parametrize("order", EULER_ORDERS)
def test_euler_is_intrinsic_in_channel_order(order: str) -> None:
    angles = torch.tensor([0.3, -0.7, 1.1], dtype=torch.float64)
    eye = torch.eye(3, dtype=torch.float64)
    parts = [axis_angle_to_quat(eye["XYZ".index(a)], angles[k]) for k, a in enumerate(order)]
    assert_close(euler_to_quat(angles, order), quat_mul(quat_mul(parts[0], parts[1]), parts[2]))


def test_rot6d_round_trip_and_any_input() -> None:
    q = random_quats(100, seed=4)
    assert_close(rot6d_to_quat(quat_to_rot6d(q)), quat_standardize(q), atol=ATOL, rtol=0)
    r = quat_to_matrix(rot6d_to_quat(torch.randn(10, 6, dtype=torch.float64)))
    assert_close(r @ r.transpose(-1, -2), torch.eye(3, dtype=torch.float64).expand(10, 3, 3))


def test_slerp_endpoints_midpoint_and_shorter_arc() -> None:
    q0, q1 = random_quats(20, seed=5), random_quats(20, seed=6)
    assert_close(quat_slerp(q0, q1, 0.0), q0, atol=ATOL, rtol=0)
    assert_close(quat_standardize(quat_slerp(q0, q1, 1.0)), quat_standardize(q1), atol=ATOL, rtol=0)
    mid = quat_slerp(q0, q1, 0.5)
    assert_close(quat_angle(quat_mul(quat_conjugate(q0), mid)),
                 quat_angle(quat_mul(quat_conjugate(mid), q1)), atol=1e-9, rtol=0)  # fmt: skip
    assert_close(quat_slerp(q0, -q0, 0.3), q0, atol=ATOL, rtol=0)  # -q0 is the same rotation


def test_make_continuous_removes_sign_flips() -> None:
    q = random_quats(1, seed=7).expand(6, 4).clone()
    q[[1, 3, 4]] *= -1
    fixed = quat_make_continuous(q, dim=0)
    assert ((fixed[1:] * fixed[:-1]).sum(-1) > 0).all()
    assert_close(quat_to_matrix(fixed), quat_to_matrix(q))


def test_angle_of_small_and_half_turns() -> None:
    axis = torch.tensor([0.0, 0.0, 1.0], dtype=torch.float64)
    for angle in (1e-9, 0.5, math.pi):
        assert_close(quat_angle(axis_angle_to_quat(axis, torch.tensor(angle, dtype=torch.float64))),
                     torch.tensor(angle, dtype=torch.float64), atol=1e-12, rtol=0)  # fmt: skip


@pytest.mark.parametrize(
    "fn",
    [
        quat_to_matrix,
        quat_normalize,
        lambda q: quat_to_euler(q, "ZXY"),
        quat_to_rot6d,
        lambda q: quat_mul(q, q.flip(0)),
    ],
)
def test_gradcheck(fn) -> None:
    q = random_quats(6, seed=8).requires_grad_(True)
    assert torch.autograd.gradcheck(fn, (q,))


def test_gradcheck_matrix_and_6d_inverses() -> None:
    m = quat_to_matrix(random_quats(6, seed=9)).requires_grad_(True)
    assert torch.autograd.gradcheck(matrix_to_quat, (m,))
    d6 = torch.randn(6, 6, dtype=torch.float64, requires_grad=True)
    assert torch.autograd.gradcheck(rot6d_to_quat, (d6,))


def test_finite_gradients_at_singular_points() -> None:
    q = torch.zeros(1, 4, dtype=torch.float64, requires_grad=True)
    quat_normalize(q).sum().backward()
    assert torch.isfinite(q.grad).all()
    m = torch.eye(3, dtype=torch.float64).requires_grad_(True)  # identity: three zero sqrt args
    matrix_to_quat(m).sum().backward()
    assert torch.isfinite(m.grad).all()


def test_quat_between_takes_a_to_b_by_the_shortest_arc() -> None:
    g = torch.Generator().manual_seed(3)
    a = torch.randn(5, 3, generator=g, dtype=torch.float64)
    b = 2.5 * torch.randn(5, 3, generator=g, dtype=torch.float64)
    q = quat_between(a, b)
    unit = lambda v: v / torch.linalg.vector_norm(v, dim=-1, keepdim=True)  # noqa: E731
    torch.testing.assert_close(quat_rotate(q, unit(a)), unit(b), atol=ATOL, rtol=0)
    # Shortest: the angle of q is the angle between a and b.
    cos = (unit(a) * unit(b)).sum(-1)
    torch.testing.assert_close(quat_angle(q), torch.acos(cos), atol=1e-7, rtol=0)
    # Opposite directions: a half turn about an axis perpendicular to a.
    z = torch.tensor([0.0, 0.0, 1.0], dtype=torch.float64)
    half = quat_between(z, -z)
    torch.testing.assert_close(quat_rotate(half, z), -z, atol=ATOL, rtol=0)
    assert float(half[0]) == 0.0
