"""L_rec, L_con, L_j and the twist constraint (Decisions 7, 8)."""

from __future__ import annotations

import math

import pytest
import torch

from star_retarget.core import CANONICAL_PARENTS
from star_retarget.geometry import euler_to_quat, forward_kinematics, quat_identity
from star_retarget.losses import (
    ATTENTION_JOINTS,
    constraint_loss,
    default_joint_weights,
    joint_vector_loss,
    reconstruction_loss,
    twist_loss,
)


def _rotations(seed: int, shape=(2, 3, 22)) -> torch.Tensor:
    gen = torch.Generator().manual_seed(seed)
    return euler_to_quat(0.5 * torch.randn(*shape, 3, generator=gen, dtype=torch.float64), "XYZ")


def test_default_joint_weights() -> None:
    w = default_joint_weights(dtype=torch.float64)
    assert w.shape == (22,) and w.sum().item() == 22 + len(ATTENTION_JOINTS)
    assert w[list(ATTENTION_JOINTS)].eq(2.0).all() and w[0].item() == 1.0


def test_reconstruction_loss_is_the_weighted_frame_mean() -> None:
    p = torch.zeros(2, 3, 22, 3, dtype=torch.float64)
    q = p.clone()
    q[..., 7, :] = torch.tensor([3.0, 4.0, 0.0], dtype=torch.float64)  # 25 cm² on an x2 joint
    q[..., 0, :] = torch.tensor([0.0, 0.0, 1.0], dtype=torch.float64)  # 1 cm² on an x1 joint
    w = default_joint_weights(dtype=torch.float64)
    assert reconstruction_loss(q, p, w).item() == pytest.approx(2 * 25 + 1)
    mask = torch.tensor([[1.0, 0.0, 0.0], [0.0, 0.0, 0.0]], dtype=torch.float64)
    assert reconstruction_loss(q, p, w, mask).item() == pytest.approx(51.0)
    # All frames masked: the divisor is max(Σ mask, 1), so the loss is 0, not NaN.
    assert reconstruction_loss(q, p, w, torch.zeros(2, 3, dtype=torch.float64)).item() == 0.0


def test_constraint_loss_adds_the_quaternion_term() -> None:
    qa, qb = _rotations(0), _rotations(1)
    pa, pb = (
        torch.randn(2, 3, 22, 3, dtype=torch.float64),
        torch.randn(2, 3, 22, 3, dtype=torch.float64),
    )
    w = default_joint_weights(dtype=torch.float64)
    want = reconstruction_loss(pb, pa, w) + ((qb - qa) ** 2).sum(-1).mul(w).sum() / 6
    torch.testing.assert_close(constraint_loss(pb, pa, qb, qa, w), want)
    assert constraint_loss(pa, pa, qa, qa, w).item() == 0.0


def test_joint_vector_loss_gradcheck_through_fk() -> None:
    offsets = torch.randn(22, 3, dtype=torch.float64, generator=torch.Generator().manual_seed(2))
    qa = _rotations(3, (1, 2, 22))
    qb = _rotations(4, (1, 2, 22)).requires_grad_(True)
    w = default_joint_weights(dtype=torch.float64)
    ga, _ = forward_kinematics(qa, offsets, CANONICAL_PARENTS)

    def loss_of(q: torch.Tensor) -> torch.Tensor:
        gb, _ = forward_kinematics(q, offsets, CANONICAL_PARENTS)
        return joint_vector_loss(gb, ga, w)

    assert loss_of(qb).item() > 0
    assert torch.autograd.gradcheck(loss_of, (qb,))


def test_joint_vector_loss_sees_only_the_changed_joint_and_descendants() -> None:
    offsets = torch.zeros(22, 3, dtype=torch.float64)
    qa = quat_identity((1, 22), like=offsets)
    qb = qa.clone()
    # Turn LeftForeArm (16) by 90° about X: its +Z vector and LeftHand's (17) turn to −Y.
    qb[0, 16] = euler_to_quat(torch.tensor([math.pi / 2, 0.0, 0.0], dtype=torch.float64), "XYZ")
    ga, _ = forward_kinematics(qa, offsets, CANONICAL_PARENTS)
    gb, _ = forward_kinematics(qb, offsets, CANONICAL_PARENTS)
    w = default_joint_weights(dtype=torch.float64)
    # ‖(0,0,1) − (0,−1,0)‖² = 2 on joint 16 (×2) and joint 17 (×1): 6.
    assert joint_vector_loss(gb, ga, w).item() == pytest.approx(6.0, abs=1e-12)


def test_twist_loss_penalises_only_beyond_the_limit() -> None:
    q = quat_identity((1, 22), like=torch.zeros(1, dtype=torch.float64))
    # The yzx "y" angle ψ of a pure Y rotation is the angle itself.
    q[0, 5] = euler_to_quat(
        torch.tensor([0.0, math.radians(150.0), 0.0], dtype=torch.float64), "XYZ"
    )
    q[0, 6] = euler_to_quat(
        torch.tensor([0.0, math.radians(90.0), 0.0], dtype=torch.float64), "XYZ"
    )
    want = math.radians(50.0) ** 2 / 21  # one joint of 21 beyond 100° by 50°
    assert twist_loss(q).item() == pytest.approx(want, rel=1e-10)
    # The root is never penalised.
    q[0, 0] = q[0, 5]
    assert twist_loss(q).item() == pytest.approx(want, rel=1e-10)


def test_twist_loss_gradcheck_and_singular_point() -> None:
    q = _rotations(5, (2, 22)) * 1.3  # not unit: the loss normalises
    # (w, x, y, z) = (1, 1, 1, 1)/2: w y − x z = 0 and w² + x² − y² − z² = 0, atan2's (0, 0).
    q[0, 3] = torch.full((4,), 0.5, dtype=torch.float64)
    q.requires_grad_(True)
    loss = twist_loss(q, limit_rad=0.3)
    loss.backward()
    assert torch.isfinite(q.grad).all()
    r = _rotations(6, (2, 22)).requires_grad_(True)
    assert torch.autograd.gradcheck(lambda x: twist_loss(x, limit_rad=0.3), (r,))
