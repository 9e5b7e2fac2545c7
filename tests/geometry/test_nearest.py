"""Tests of geometry/nearest.py: brute-force agreement, chunking, sign, gradients."""

from __future__ import annotations

import math

import pytest
import torch

from star_retarget.geometry.nearest import nearest_neighbor, penetration_depth


def _brute_force(
    queries: torch.Tensor, references: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor]:
    sq = torch.cdist(queries, references, compute_mode="donot_use_mm_for_euclid_dist") ** 2
    return sq.argmin(-1), sq.min(-1).values


@pytest.mark.parametrize("chunk_size", [1, 7, 50, 2**24])
def test_nearest_matches_brute_force(chunk_size: int) -> None:
    gen = torch.Generator().manual_seed(0)
    # Offset far from the origin: the centring inside must keep the expanded form exact.
    queries = torch.randn(3, 4, 9, 3, generator=gen, dtype=torch.float64) * 30 + 500
    references = torch.randn(3, 4, 11, 3, generator=gen, dtype=torch.float64) * 30 + 500
    idx, sq_dist = nearest_neighbor(queries, references, chunk_size=chunk_size)
    want_idx, want_sq = _brute_force(queries, references)
    assert idx.dtype == torch.int64 and idx.shape == (3, 4, 9)
    assert torch.equal(idx, want_idx)
    # 1e-9 cm²: float64 rounding of squared distances ~1e4 cm².
    torch.testing.assert_close(sq_dist, want_sq, atol=1e-9, rtol=0)


def test_nearest_float32_far_from_origin() -> None:
    gen = torch.Generator().manual_seed(1)
    queries = torch.randn(2, 300, 3, generator=gen) * 20 + torch.tensor([0.0, 100.0, 400.0])
    references = torch.randn(2, 500, 3, generator=gen) * 20 + torch.tensor([0.0, 100.0, 400.0])
    idx, _ = nearest_neighbor(queries, references)
    want_idx, _ = _brute_force(queries.double(), references.double())
    # Random points have no near-ties at this density, so float32 must find the same argmin.
    assert torch.equal(idx, want_idx)


def test_nearest_broadcasts_references() -> None:
    gen = torch.Generator().manual_seed(2)
    queries = torch.randn(5, 6, 3, generator=gen, dtype=torch.float64)
    references = torch.randn(8, 3, generator=gen, dtype=torch.float64)
    idx, _ = nearest_neighbor(queries, references.unsqueeze(0))
    assert torch.equal(idx, _brute_force(queries, references.expand(5, 8, 3))[0])


def test_nearest_gradient_is_the_distance_gradient() -> None:
    gen = torch.Generator().manual_seed(3)
    queries = torch.randn(4, 3, generator=gen, dtype=torch.float64, requires_grad=True)
    references = torch.randn(6, 3, generator=gen, dtype=torch.float64)
    idx, sq_dist = nearest_neighbor(queries, references)
    sq_dist.sum().backward()
    # d‖q − r‖²/dq = 2 (q − r); exact in float64 up to rounding.
    torch.testing.assert_close(queries.grad, 2 * (queries - references[idx]).detach())


def test_penetration_depth_sign_on_a_sphere() -> None:
    # References on a unit sphere with outward normals; queries on radius 0.5 and 1.5.
    gen = torch.Generator().manual_seed(4)
    directions = torch.randn(2000, 3, generator=gen, dtype=torch.float64)
    directions = directions / directions.norm(dim=-1, keepdim=True)
    probe = torch.randn(50, 3, generator=gen, dtype=torch.float64)
    probe = probe / probe.norm(dim=-1, keepdim=True)
    inside = penetration_depth(0.5 * probe, directions, directions)
    outside = penetration_depth(1.5 * probe, directions, directions)
    assert (inside > 0).all() and (outside < 0).all()
    # The nearest of 2000 sphere points lies within ~0.1 rad, so depth ≈ 0.5 to within
    # 1 − cos(0.1) ≈ 5e-3 plus the radial term.
    torch.testing.assert_close(inside, torch.full_like(inside, 0.5), atol=0.02, rtol=0)


def test_penetration_depth_analytic_and_gradient() -> None:
    references = torch.tensor([[0.0, 0.0, 0.0], [10.0, 0.0, 0.0]], dtype=torch.float64)
    normals = torch.tensor([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0]], dtype=torch.float64)
    references.requires_grad_(True)
    normals.requires_grad_(True)
    queries = torch.tensor([[1.0, -2.0, 0.0], [9.0, 0.0, 3.0]], dtype=torch.float64)
    queries.requires_grad_(True)
    phi = penetration_depth(queries, references, normals)
    torch.testing.assert_close(phi, torch.tensor([2.0, 1.0], dtype=torch.float64))
    phi.sum().backward()
    torch.testing.assert_close(queries.grad, -normals.detach())
    assert references.grad is None and normals.grad is None


def test_penetration_depth_gradcheck() -> None:
    gen = torch.Generator().manual_seed(5)
    queries = torch.randn(2, 5, 3, generator=gen, dtype=torch.float64, requires_grad=True)
    references = torch.randn(2, 7, 3, generator=gen, dtype=torch.float64)
    normals = torch.nn.functional.normalize(torch.randn(2, 7, 3, generator=gen), dim=-1).double()
    assert torch.autograd.gradcheck(lambda q: penetration_depth(q, references, normals), (queries,))


def test_empty_queries_and_bad_shapes() -> None:
    idx, sq = nearest_neighbor(torch.zeros(2, 0, 3), torch.zeros(2, 4, 3))
    assert idx.shape == (2, 0) and sq.shape == (2, 0)
    with pytest.raises(ValueError, match="references must hold"):
        nearest_neighbor(torch.zeros(3, 3), torch.zeros(0, 3))
    with pytest.raises(ValueError, match=r"queries must have shape \(\.\.\., 3\)"):
        nearest_neighbor(torch.zeros(3, 2), torch.zeros(4, 3))
    with pytest.raises(ValueError, match="reference_normals"):
        penetration_depth(torch.zeros(3, 3), torch.zeros(4, 3), torch.zeros(5, 3))
    with pytest.raises(ValueError, match="chunk_size"):
        nearest_neighbor(torch.zeros(3, 3), torch.zeros(4, 3), chunk_size=0)
    assert math.isfinite(
        float(penetration_depth(torch.ones(1, 3), torch.zeros(1, 3), torch.ones(1, 3)).sum())
    )


@pytest.mark.parametrize("search", ["kdtree", "auto"])
def test_kdtree_search_matches_brute_force(search: str) -> None:
    gen = torch.Generator().manual_seed(6)
    queries = torch.randn(3, 40, 3, generator=gen, dtype=torch.float64, requires_grad=True)
    references = torch.randn(3, 70, 3, generator=gen, dtype=torch.float64)
    normals = torch.nn.functional.normalize(torch.randn(3, 70, 3, generator=gen), dim=-1).double()
    idx, sq_dist = nearest_neighbor(queries, references, search=search)
    want_idx, want_sq = _brute_force(queries.detach(), references)
    assert torch.equal(idx, want_idx)
    torch.testing.assert_close(sq_dist.detach(), want_sq, atol=1e-12, rtol=0)
    phi = penetration_depth(queries, references, normals, search=search)
    torch.testing.assert_close(phi, penetration_depth(queries, references, normals))
    phi.sum().backward()
    assert queries.grad is not None


def test_unknown_search_raises() -> None:
    with pytest.raises(ValueError, match="search must be"):
        nearest_neighbor(torch.zeros(3, 3), torch.zeros(4, 3), search="faiss")  # type: ignore[arg-type]
