"""L_tc and L_t (Decision 11): naive-formula agreement, chunking, invariances, gradcheck."""

from __future__ import annotations

import pytest
import torch

from star_retarget.losses import (
    default_joint_weights,
    smoothness_loss,
    temporal_consistency_loss,
    trajectory_scale,
)


def _naive_tc(
    xb: torch.Tensor, xa: torch.Tensor, w: torch.Tensor, mask: torch.Tensor
) -> torch.Tensor:
    """Decision 11 written out with the full (B, T, T, J, 3) matrices."""

    def matrix(x: torch.Tensor) -> torch.Tensor:
        side = (x.amax(1) - x.amin(1)).amax(-1).detach()  # (B, J), detached (Decision 11)
        xs = x / (side + 0.01)[:, None, :, None]
        return xs[:, None] - xs.detach()[:, :, None]  # m_ij = x_j − stopgrad(x_i)

    m = (mask[:, :, None] * mask[:, None, :])[..., None, None]
    per = ((m * (matrix(xb) - matrix(xa))) ** 2).sum(-1)  # (B, T, T, J)
    return (per * w).sum() / mask.sum() / xb.shape[1]


def _positions(seed: int, shape=(2, 7, 4, 3)) -> tuple[torch.Tensor, torch.Tensor]:
    gen = torch.Generator().manual_seed(seed)
    a = torch.randn(shape, generator=gen, dtype=torch.float64) * 10
    b = a + torch.randn(shape, generator=gen, dtype=torch.float64)
    return b, a


def test_tc_matches_the_written_out_formula() -> None:
    b, a = _positions(0)
    w = torch.tensor([1.0, 2.0, 1.0, 2.0], dtype=torch.float64)
    ones = torch.ones(2, 7, dtype=torch.float64)
    got = temporal_consistency_loss(b, a, w)
    torch.testing.assert_close(got, _naive_tc(b, a, w, ones), rtol=1e-12, atol=0)
    mask = ones.clone()
    mask[1, 5:] = 0.0
    # The scale ignores masked frames; the naive version sees them, so compare on data whose
    # masked frames lie inside the valid frames' box (copies of frame 0).
    b[1, 5:], a[1, 5:] = b[1, 0], a[1, 0]
    got = temporal_consistency_loss(b, a, w, mask=mask)
    torch.testing.assert_close(got, _naive_tc(b, a, w, mask), rtol=1e-12, atol=0)


def test_tc_gradient_gradcheck_with_detached_parts_held() -> None:
    b, a = _positions(1, (1, 5, 3, 3))
    w = torch.tensor([1.0, 2.0, 1.0], dtype=torch.float64)
    b.requires_grad_(True)
    (grad,) = torch.autograd.grad(temporal_consistency_loss(b, a, w), b)
    (want,) = torch.autograd.grad(_naive_tc(b, a, w, torch.ones(1, 5, dtype=torch.float64)), b)
    torch.testing.assert_close(grad, want, rtol=1e-10, atol=1e-12)
    # Decision 11 detaches the scale and the start points, so the loss's gradient is the
    # derivative with those held at their values: gradcheck that function, the same kernel
    # with the end points free, and check it is the gradient autograd gives the loss.
    from star_retarget.losses.temporal import _pairwise_sum

    scale_b, scale_a = trajectory_scale(b), trajectory_scale(a)
    start_b, end_a = (b / scale_b).detach(), a / scale_a

    def held(x: torch.Tensor) -> torch.Tensor:
        return _pairwise_sum(x / scale_b, start_b, end_a, end_a, w, None) / 5 / 5

    assert torch.autograd.gradcheck(held, (b,))
    (held_grad,) = torch.autograd.grad(held(b), b)
    torch.testing.assert_close(grad, held_grad, rtol=1e-12, atol=1e-15)


def test_tc_is_zero_for_the_same_trajectories_up_to_scale_and_translation() -> None:
    b, a = _positions(2)
    w = torch.tensor([1.0, 2.0, 1.0, 2.0], dtype=torch.float64)
    moved = 3.0 * a + torch.tensor([10.0, -4.0, 7.0], dtype=torch.float64)
    # Isotropic self-normalisation: only the +0.01 cm term differs (relative 0.01/side
    # ~ 3e-4 per entry), so a residual far below the unrelated pair's value remains.
    assert (
        temporal_consistency_loss(moved, a, w).item()
        < 1e-3 * temporal_consistency_loss(b, a, w).item()
    )
    assert temporal_consistency_loss(a, a, w).item() == 0.0
    assert temporal_consistency_loss(b, a, w).item() > 1e-3


def test_tc_fits_a_240_frame_window() -> None:
    b, a = _positions(3, (2, 240, 22, 3))
    b.requires_grad_(True)
    loss = temporal_consistency_loss(b, a, default_joint_weights(dtype=torch.float64))
    # 2 x 240 x 240 x 22 x 3 = 7.6e6 entries per matrix, never formed: O(T) memory.
    loss.backward()
    assert torch.isfinite(b.grad).all() and loss.item() > 0


def test_smoothness_matches_its_definition_and_gradcheck() -> None:
    b, a = _positions(4, (2, 6, 3, 3))
    w = torch.tensor([1.0, 2.0, 1.0], dtype=torch.float64)
    sb, sa = trajectory_scale(b), trajectory_scale(a)
    step = (b[:, 1:] - b[:, :-1]) / sb - (a[:, 1:] - a[:, :-1]) / sa
    want = ((step**2).sum(-1) * w).sum() / (2 * 6)
    torch.testing.assert_close(smoothness_loss(b, a, w), want, rtol=1e-12, atol=0)
    # Gradient: starts and scales held (detached, Decision 11), gradcheck of that function.
    b.requires_grad_(True)
    (grad,) = torch.autograd.grad(smoothness_loss(b, a, w), b)
    start = b[:, :-1].detach().clone()  # gradcheck perturbs b in place

    def held(x: torch.Tensor) -> torch.Tensor:
        d = x[:, 1:] / sb - start / sb - (a[:, 1:] - a[:, :-1]) / sa
        return ((d**2).sum(-1) * w).sum() / 12

    assert torch.autograd.gradcheck(held, (b,))
    # atol 1e-15: float64 rounding of gradients of order 1e-2.
    torch.testing.assert_close(grad, torch.autograd.grad(held(b), b)[0], rtol=1e-12, atol=1e-15)


def test_bad_shapes_raise() -> None:
    w = torch.ones(4)
    with pytest.raises(ValueError, match=r"\(B, T, J, 3\)"):
        temporal_consistency_loss(torch.zeros(7, 4, 3), torch.zeros(7, 4, 3), w)
    with pytest.raises(ValueError, match="source_positions"):
        temporal_consistency_loss(torch.zeros(1, 7, 4, 3), torch.zeros(1, 6, 4, 3), w)
    with pytest.raises(ValueError, match="joint_weights"):
        smoothness_loss(torch.zeros(1, 7, 4, 3), torch.zeros(1, 7, 4, 3), torch.ones(3))


def test_tc_in_float32_near_copy_has_no_cancellation() -> None:
    """A result that barely differs from the source (Copy, the optimisation's start): the
    float32 loss must keep its small value, not the rounding of two large sums."""
    b, a = _positions(5, (2, 120, 22, 3))
    b = a + 1e-3 * (b - a)
    w = default_joint_weights(dtype=torch.float64)
    want = _naive_tc(b, a, w, torch.ones(2, 120, dtype=torch.float64))
    got = temporal_consistency_loss(b.float(), a.float(), w.float())
    # float32 rounding of positions (~1e-7 relative to 30 cm) bounds the agreement.
    torch.testing.assert_close(got.double(), want, rtol=1e-3, atol=0)
