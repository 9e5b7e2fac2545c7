"""Penetration rate: the share of limb vertices inside another body part (Decision 5).

[C] ``method/metric.py:penetrate_1``: all target vertices are skinned (no sampling); for each
limb l of ``core.LIMBS`` every query vertex e ∈ E_l (the limb's parts) finds its nearest
reference vertex e_r among **all** vertices of the parts outside the limb's excluded parts (the
other limbs included: limb-limb penetration), with the outward area-weighted normal n_r
(Decision 4), and counts as penetrating iff

    phi(e) = (e_r − e) · n_r > 0        (strict, no threshold)

computed by ``geometry.nearest.penetration_depth``, the function the limb penetration loss
uses, so both count the same phi > 0. The rate of a window is

    Pen = Σ_t Σ_l #{e ∈ E_l : phi_t(e) > 0} / (T · Σ_l |E_l|)

Nearest-neighbour search. The definition is the exact Euclidean nearest reference. Brute
force over (frames × queries × references) costs 2.7e10 distances per 120-frame window on
Ortiz (24,798 vertices), so the default is ``penetration_depth``'s k-d tree search (one
pykdtree tree per frame and limb, float64, exact up to ties; 15x faster than brute force on
Ortiz, 4.5x on AJ, measured by benchmarks/nearest_speed.py); ``search="brute"`` forms every
distance. Coincident vertices, the exact ties seen on real meshes, are a single reference
(``Character.limb_vertex_idx``).
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence

import torch
from torch import Tensor

from ..geometry._checks import check_last_dims
from ..geometry.nearest import Search, penetration_depth

__all__ = ["LimbGroup", "penetration_counts", "penetration_mask", "penetration_rate"]

LimbGroup = tuple[Tensor, Tensor]
"""(query vertex idx (N,), reference vertex idx (M,)) int64 of one limb (Decision 4)."""


def _limb_phi(
    vertices: Tensor, normals: Tensor, limb_groups: Sequence[LimbGroup], search: Search
) -> Iterator[tuple[Tensor, Tensor]]:
    """Per limb with queries: (query idx (N,), phi (T, N)), the one phi of this metric."""
    check_last_dims("vertices", vertices, (3,))
    check_last_dims("normals", normals, tuple(vertices.shape[-2:]))
    if vertices.ndim != 3:
        raise ValueError(f"vertices must have shape (T, V, 3), got {tuple(vertices.shape)}")
    vertices, normals = vertices.detach(), normals.detach()
    for query_idx, ref_idx in limb_groups:
        if query_idx.numel() == 0:
            continue
        if ref_idx.numel() == 0:
            raise ValueError("a limb has query vertices but no reference vertices")
        yield (
            query_idx,
            penetration_depth(
                vertices.index_select(1, query_idx),  # index_select: 1.9x faster than [:, idx]
                vertices.index_select(1, ref_idx),
                normals.index_select(1, ref_idx),
                search=search,
            ),
        )  # (T, N)


def penetration_counts(
    vertices: Tensor,
    normals: Tensor,
    limb_groups: Sequence[LimbGroup],
    search: Search = "kdtree",
) -> Tensor:
    """Number of penetrating limb vertices per frame, phi = (e_r − e) · n_r > 0.

    Args:
        vertices: (T, V, 3) posed vertices of one character, cm.
        normals: (T, V, 3) their outward unit normals.
        limb_groups: per limb, (query idx (N_l,), reference idx (M_l,)) into V, e.g. from
            ``Character.limb_vertex_idx``; a limb with no queries contributes 0.
        search: nearest-neighbour search of ``penetration_depth``: "kdtree" (default, exact
            in float64, CPU), "brute" (all distances) or "auto".
    Returns:
        (T,) int64 count, summed over the limbs.
    Raises:
        ValueError: on bad shapes, an unknown search, or queries with no reference.
    """
    zero = torch.zeros(vertices.shape[0], dtype=torch.int64, device=vertices.device)
    phis = _limb_phi(vertices, normals, limb_groups, search)
    return sum(((phi > 0).sum(dim=-1) for _, phi in phis), start=zero)


def penetration_mask(
    vertices: Tensor,
    normals: Tensor,
    limb_groups: Sequence[LimbGroup],
    search: Search = "kdtree",
) -> Tensor:
    """Which vertices penetrate in each frame: the same phi > 0 test as ``penetration_counts``.

    For limb groups with disjoint query sets (``core.LIMBS``' query parts are disjoint),
    ``mask.sum(-1)`` equals ``penetration_counts``. Same arguments as ``penetration_counts``.

    Returns:
        (T, V) bool, True where a limb's query vertex has phi > 0; False elsewhere (every
        vertex that is no limb's query).
    Raises:
        ValueError: as ``penetration_counts``.
    """
    mask = torch.zeros(vertices.shape[:2], dtype=torch.bool, device=vertices.device)
    for query_idx, phi in _limb_phi(vertices, normals, limb_groups, search):
        mask[:, query_idx] |= phi > 0
    return mask


def penetration_rate(
    vertices: Tensor,
    normals: Tensor,
    limb_groups: Sequence[LimbGroup],
    search: Search = "kdtree",
) -> Tensor:
    """Per-frame penetration rate Σ_l #{phi > 0} / Σ_l |E_l| (a fraction, not percent).

    The window's rate is the mean over frames (every frame has the same Σ_l |E_l|). Same
    arguments as ``penetration_counts``.

    Returns:
        (T,) float64 fraction of limb vertices inside another part, in [0, 1].
    Raises:
        ValueError: as ``penetration_counts``, or if no limb has a query vertex.
    """
    num_queries = sum(int(q.numel()) for q, _ in limb_groups)
    if num_queries == 0:
        raise ValueError("no limb has a query vertex: the penetration rate is undefined")
    counts = penetration_counts(vertices, normals, limb_groups, search)
    return counts.to(torch.float64) / num_queries
