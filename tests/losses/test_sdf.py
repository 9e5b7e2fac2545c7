"""R2ET-style L_sdf (Decision 10) on a synthetic canonical character of boxes."""

from __future__ import annotations

import itertools

import pytest
import torch

from star_retarget.core import CANONICAL_PARENTS
from star_retarget.geometry import euler_to_quat, quat_identity
from star_retarget.losses import sdf_loss

OFFSETS = torch.zeros(22, 3, dtype=torch.float64)  # every joint at the origin


def _box(centre: tuple[float, float, float], half: float) -> torch.Tensor:
    """(27, 3) corners, edge midpoints and centre of a cube."""
    steps = (-half, 0.0, half)
    grid = torch.tensor(list(itertools.product(steps, steps, steps)), dtype=torch.float64)
    return grid + torch.tensor(centre, dtype=torch.float64)


def _character(limb_points: torch.Tensor, limb_part: int = 15, extra=()):
    """Body cube (part 0, half side 10 cm) with a head cube (part 5) above it, plus limb points."""
    groups = [(_box((0, 0, 0), 10.0), 0), (_box((0, 14, 0), 2.0), 5), (limb_points, limb_part)]
    groups += list(extra)
    vertices = torch.cat([g for g, _ in groups])
    parts = torch.cat([torch.full((len(g),), p, dtype=torch.int64) for g, p in groups])
    weights = torch.zeros(len(vertices), 22, dtype=torch.float64)
    weights[torch.arange(len(vertices)), parts] = 1.0
    return vertices, weights, parts


def _limb_idx(parts: torch.Tensor) -> list[torch.Tensor]:
    return [
        torch.nonzero(torch.isin(parts, torch.tensor(p))).flatten()
        for p in ((15, 16, 17), (19, 20, 21), (6, 7, 8, 9), (10, 11, 12, 13))
    ]


def _loss(vertices, weights, parts, rotations=None, **kwargs) -> torch.Tensor:
    if rotations is None:
        rotations = quat_identity((1, 1, 22), like=OFFSETS)
    return sdf_loss(
        rotations, OFFSETS, CANONICAL_PARENTS, vertices, weights, parts, _limb_idx(parts), **kwargs
    )


def test_limb_outside_costs_nothing() -> None:
    v, w, p = _character(_box((30.0, 0.0, 0.0), 1.0))
    assert _loss(v, w, p, use_thresholds=False).item() == 0.0


def test_limb_at_the_body_centre_reads_the_hull_depth() -> None:
    v, w, p = _character(torch.zeros(1, 3, dtype=torch.float64))
    # Box: x, z in [-10, 10], y in [-10, 16]: centre y = 3, s = 0.6 · 26 = 15.6 cm. The body
    # centre (0, 0, 0) lies 10 cm = 0.641 units inside every side face but is 0.192 units
    # below the box centre: nearest face distance 10/15.6 = 0.641 → 1000 · 0.641 = 641.
    # The grid's half-voxel shift and trilinear reading (Decision 10) move the reading by
    # at most ~one voxel, 2/31 · 1000 = 65.
    value = _loss(v, w, p, use_thresholds=False).item()
    assert value == pytest.approx(1000 * 10 / 15.6, abs=65)


def test_thresholds_zero_small_values() -> None:
    # Right-arm points (threshold 6) near the body's +X face at x = 10 cm. Measured raw
    # readings: x = 9.2 gives 3.87 (zeroed), x = 9.0 gives 16.3 (kept); the 32³ grid and its
    # half-voxel shift (Decision 10) read 0 closer than ~0.7 cm to the face.
    shallow = _character(torch.tensor([[9.2, 0.0, 0.0]], dtype=torch.float64), limb_part=20)
    deep = _character(torch.tensor([[9.0, 0.0, 0.0]], dtype=torch.float64), limb_part=20)
    assert 0.0 < _loss(*shallow, use_thresholds=False).item() < 6.0
    assert _loss(*shallow).item() == 0.0
    raw = _loss(*deep, use_thresholds=False).item()
    assert raw > 6.0 and _loss(*deep).item() == raw


def test_gradient_reaches_the_limb_rotation() -> None:
    v, w, p = _character(torch.tensor([[2.0, 1.0, 0.0], [4.0, -1.0, 1.0]], dtype=torch.float64))
    q = quat_identity((1, 2, 22), like=OFFSETS)
    q[0, 0, 15] = euler_to_quat(torch.tensor([0.1, 0.2, 0.3], dtype=torch.float64), "XYZ")
    q.requires_grad_(True)
    loss = _loss(v, w, p, rotations=q, use_thresholds=False)
    loss.backward()
    assert loss.item() > 0
    assert torch.isfinite(q.grad).all() and q.grad[0, :, 15].abs().sum() > 0


def test_with_limb_adds_the_other_limbs_hulls() -> None:
    # A right-forearm point inside a left-forearm box (part 16), far from the body.
    left_forearm = (_box((40.0, 0.0, 0.0), 4.0), 16)
    v, w, p = _character(
        torch.tensor([[40.0, 0.5, 0.0]], dtype=torch.float64), limb_part=20, extra=[left_forearm]
    )
    assert _loss(v, w, p, use_thresholds=False).item() == 0.0
    assert _loss(v, w, p, use_thresholds=False, with_limb=True).item() > 0.0


def test_empty_head_gives_no_field_and_needs_four_limbs() -> None:
    v, w, p = _character(torch.zeros(1, 3, dtype=torch.float64))
    keep = p != 5
    assert _loss(v[keep], w[keep], p[keep], use_thresholds=False).item() > 0
    with pytest.raises(ValueError, match="4 limb index tensors"):
        sdf_loss(
            quat_identity((1, 1, 22), like=OFFSETS),
            OFFSETS,
            CANONICAL_PARENTS,
            v,
            w,
            p,
            _limb_idx(p)[:3],
        )


def test_depth_grid_equals_the_full_evaluation() -> None:
    # The bounding-box culling must not change the grid: compare with every voxel evaluated.
    from scipy.spatial import ConvexHull

    from star_retarget.losses.sdf import _depth_grid, _grid_axis

    gen = torch.Generator().manual_seed(0)
    points = (0.4 * torch.randn(200, 3, generator=gen, dtype=torch.float64) + 0.1).clamp(-1, 1)
    axis = _grid_axis(16, torch.float64, torch.device("cpu"))
    culled = torch.zeros(16, 16, 16, dtype=torch.float64)
    _depth_grid(points.numpy(), axis, culled)
    planes = torch.as_tensor(ConvexHull(points.numpy()).equations)
    z, y, x = torch.meshgrid(axis, axis, axis, indexing="ij")
    centres = torch.stack((x, y, z, torch.ones_like(x)), dim=-1)
    full = (-(centres @ planes.T)).amin(-1).clamp_min(0.0)
    assert full.count_nonzero() > 0
    torch.testing.assert_close(culled, full, rtol=0, atol=0)
    uncull = torch.zeros(16, 16, 16, dtype=torch.float64)
    _depth_grid(points.numpy(), axis, uncull, cull=False)
    # The same matrix product on all voxels: equal up to float64 summation order.
    torch.testing.assert_close(uncull, full, rtol=0, atol=1e-12)
