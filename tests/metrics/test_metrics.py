"""Analytic truths of the Decision 5 metrics."""

from __future__ import annotations

import pytest
import torch

from star_retarget.core import CURVATURE_JOINTS
from star_retarget.metrics import (
    curvature,
    joint_curvature,
    mse,
    mse_sq,
    penetration_counts,
    penetration_mask,
    penetration_rate,
)


def test_mse_identical_motions_is_zero() -> None:
    x = torch.randn(2, 120, 22, 3, dtype=torch.float64, generator=torch.Generator().manual_seed(0))
    assert torch.equal(mse(x, x, 150.0), torch.zeros(2, dtype=torch.float64))


def test_mse_is_mean_distance_over_height() -> None:
    x = torch.randn(120, 22, 3, dtype=torch.float64, generator=torch.Generator().manual_seed(1))
    shift = torch.tensor([3.0, 4.0, 0.0], dtype=torch.float64)  # |shift| = 5 cm on every joint
    assert mse(x + shift, x, 150.0).item() == pytest.approx(5.0 / 150.0, rel=1e-12)
    # [C]'s squared form averages over the 3 coordinates too: 25 cm² / 3 per element.
    assert mse_sq(x + shift, x, 150.0).item() == pytest.approx(25.0 / 3 / 150.0, rel=1e-12)


def test_mse_height_normalisation_scales_as_the_formula() -> None:
    g = torch.Generator().manual_seed(2)
    x, y = (torch.randn(4, 60, 22, 3, dtype=torch.float64, generator=g) for _ in range(2))
    base = mse(x, y, 100.0)
    # 1/h: doubling h halves the error; scaling the scene and h together leaves it unchanged.
    torch.testing.assert_close(mse(x, y, 200.0), base / 2, rtol=1e-12, atol=0)
    torch.testing.assert_close(mse(3 * x, 3 * y, 300.0), base, rtol=1e-12, atol=0)
    heights = torch.tensor([100.0, 200.0, 50.0, 25.0], dtype=torch.float64)
    torch.testing.assert_close(mse(x, y, heights), base * 100.0 / heights, rtol=1e-12, atol=0)


def test_mse_rejects_mismatched_shapes() -> None:
    with pytest.raises(ValueError, match="target_cm"):
        mse(torch.zeros(10, 22, 3), torch.zeros(10, 21, 3), 1.0)


def test_constant_velocity_has_zero_curvature() -> None:
    t = torch.arange(120, dtype=torch.float64)[:, None, None]
    positions = torch.randn(1, 22, 3, dtype=torch.float64) + t * torch.tensor([1.0, -2.0, 0.5])
    # Only rounding of the second difference (values up to 240 cm) remains: atol 1e-9 m/s².
    torch.testing.assert_close(
        joint_curvature(positions, 60.0), torch.zeros(22, dtype=torch.float64), atol=1e-9, rtol=0
    )


def test_parabola_has_its_exact_acceleration() -> None:
    fps = 60.0
    accel_m_s2 = torch.tensor([0.0, -9.81, 3.0], dtype=torch.float64)
    time_s = torch.arange(120, dtype=torch.float64)[:, None, None] / fps
    positions_cm = 100.0 * 0.5 * accel_m_s2 * time_s**2 + torch.zeros(1, 22, 3, dtype=torch.float64)
    expected = torch.linalg.vector_norm(accel_m_s2).item()  # the second difference is exact
    c = joint_curvature(positions_cm, fps)
    torch.testing.assert_close(
        c, torch.full((22,), expected, dtype=torch.float64), rtol=1e-9, atol=0
    )
    assert curvature(positions_cm, fps).item() == pytest.approx(expected, rel=1e-9)


def test_curvature_averages_the_twelve_limb_joints_only() -> None:
    fps = 30.0
    time_s = torch.arange(10, dtype=torch.float64)[:, None] / fps
    positions_cm = torch.zeros(10, 22, 3, dtype=torch.float64)
    positions_cm[:, 16, 1] = 100.0 * 0.5 * 2.0 * time_s[:, 0] ** 2  # 2 m/s² on LeftForeArm only
    positions_cm[:, 0, 1] = 100.0 * 0.5 * 50.0 * time_s[:, 0] ** 2  # the root is not in the set
    assert CURVATURE_JOINTS == (7, 8, 9, 11, 12, 13, 15, 16, 17, 19, 20, 21)
    assert curvature(positions_cm, fps).item() == pytest.approx(2.0 / 12, rel=1e-9)


def test_curvature_needs_three_frames() -> None:
    with pytest.raises(ValueError, match="T >= 3"):
        joint_curvature(torch.zeros(2, 22, 3), 60.0)


def _sphere_body(num_frames: int = 3) -> tuple[torch.Tensor, torch.Tensor, list]:
    """A unit-sphere reference body (outward normals) and limb points inside and outside."""
    g = torch.Generator().manual_seed(3)
    surface = torch.randn(2000, 3, dtype=torch.float64, generator=g)
    surface = surface / surface.norm(dim=-1, keepdim=True)
    directions = torch.randn(10, 3, dtype=torch.float64, generator=g)
    directions = directions / directions.norm(dim=-1, keepdim=True)
    inside = 0.5 * directions[:4]  # 4 points at radius 0.5
    outside = 1.5 * directions[4:]  # 6 points at radius 1.5
    vertices = torch.cat((surface, inside, outside)).expand(num_frames, -1, -1).clone()
    normals = torch.cat((surface, torch.zeros(10, 3, dtype=torch.float64)))
    normals = normals.expand(num_frames, -1, -1).clone()
    groups = [(torch.arange(2000, 2010), torch.arange(2000))]
    return vertices, normals, groups


@pytest.mark.parametrize("search", ["kdtree", "brute"])
def test_sphere_body_counts_the_points_inside(search: str) -> None:
    vertices, normals, groups = _sphere_body()
    counts = penetration_counts(vertices, normals, groups, search=search)
    assert counts.tolist() == [4, 4, 4]
    torch.testing.assert_close(
        penetration_rate(vertices, normals, groups, search=search),
        torch.full((3,), 0.4, dtype=torch.float64),
    )


def test_penetration_mask_marks_the_counted_vertices() -> None:
    vertices, normals, groups = _sphere_body()
    mask = penetration_mask(vertices, normals, groups)
    assert mask.shape == (3, 2010) and mask.dtype == torch.bool
    assert torch.equal(mask.sum(-1), penetration_counts(vertices, normals, groups))
    assert not mask[:, :2000].any()  # references that are no limb's query are never marked
    inside = (vertices[0, 2000:] - vertices[0, :2000].mean(0)).norm(dim=-1) < 1.0
    assert torch.equal(mask[0, 2000:], inside)


def test_a_point_on_the_surface_does_not_count() -> None:
    vertices, normals, groups = _sphere_body(1)
    # A query exactly at a reference vertex: phi = 0, and the rate is strict (phi > 0).
    vertices[0, 2000] = vertices[0, 0]
    assert penetration_counts(vertices, normals, groups).tolist() == [3]


def test_empty_limb_contributes_nothing() -> None:
    vertices, normals, groups = _sphere_body(1)
    groups = groups + [(torch.zeros(0, dtype=torch.int64), torch.arange(2000))]
    assert penetration_counts(vertices, normals, groups).tolist() == [4]


def test_kdtree_matches_brute_force_on_a_random_cloud() -> None:
    g = torch.Generator().manual_seed(4)
    vertices = torch.randn(5, 600, 3, dtype=torch.float64, generator=g) * 10.0
    normals = torch.randn(5, 600, 3, dtype=torch.float64, generator=g)
    normals = normals / normals.norm(dim=-1, keepdim=True)
    groups = [
        (torch.arange(0, 100), torch.arange(100, 600)),
        (torch.arange(500, 600), torch.arange(0, 450)),
    ]
    brute = penetration_counts(vertices, normals, groups, search="brute")
    fast = penetration_counts(vertices, normals, groups, search="kdtree")
    assert torch.equal(brute, fast)
    assert 0 < int(brute.sum()) < 5 * 200  # a random cloud has some of both


def test_penetration_rate_without_queries_is_an_error() -> None:
    vertices, normals, _ = _sphere_body(1)
    with pytest.raises(ValueError, match="no limb"):
        penetration_rate(vertices, normals, [(torch.zeros(0, dtype=torch.int64), torch.arange(3))])


def test_penetration_rejects_bad_search() -> None:
    vertices, normals, groups = _sphere_body(1)
    with pytest.raises(ValueError, match="search"):
        penetration_counts(vertices, normals, groups, search="grid")  # type: ignore[arg-type]
