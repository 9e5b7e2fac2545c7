"""Penetration rate: the share of limb vertices inside another body part (Decision 5).

[C] ``method/metric.py:penetrate_1``: all target vertices are skinned (no sampling); for each
limb l of ``core.LIMBS`` every query vertex e ∈ E_l (the limb's parts) finds its nearest
reference vertex e_r among **all** vertices of the parts outside the limb's excluded parts (the
other limbs included: limb-limb penetration), with the outward area-weighted normal n_r
(Decision 4), and counts as penetrating iff

    phi(e) = (e_r − e) · n_r > 0        (strict, no threshold)

the sign and formula of ``geometry.nearest.penetration_depth``, the function the limb
penetration loss uses (``search="brute"`` calls it; the tests check that the default search
counts the same phi > 0 on a real character). The rate of a window is

    Pen = Σ_t Σ_l #{e ∈ E_l : phi_t(e) > 0} / (T · Σ_l |E_l|)

Nearest-neighbour search. The definition is the exact Euclidean nearest reference. Brute
force over (frames × queries × references) costs 2.7e10 distances per 120-frame window on
Ortiz (24,798 vertices), so the default ``search="kdtree"`` finds the same nearest vertex with
one scipy ``cKDTree`` per frame and limb (float64 distances, exact up to ties), in a thread
pool (scipy releases the GIL), 8x faster than brute force on AJ (measured);
``search="brute"`` calls ``penetration_depth`` on the whole reference set.
"""

from __future__ import annotations

from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor
from typing import Literal

import numpy as np
import torch
from scipy.spatial import cKDTree
from torch import Tensor

from ..geometry._checks import check_last_dims
from ..geometry.nearest import penetration_depth

__all__ = ["LimbGroup", "penetration_counts", "penetration_rate"]

LimbGroup = tuple[Tensor, Tensor]
"""(query vertex idx (N,), reference vertex idx (M,)) int64 of one limb (Decision 4)."""


def _kdtree_nearest(points: np.ndarray, query_idx: np.ndarray, ref_idx: np.ndarray) -> np.ndarray:
    """(N,) position in ``ref_idx`` of each query's nearest reference, one frame (V, 3)."""
    tree = cKDTree(points[ref_idx], balanced_tree=False, compact_nodes=False)
    return tree.query(points[query_idx], k=1)[1]


def penetration_counts(
    vertices: Tensor,
    normals: Tensor,
    limb_groups: Sequence[LimbGroup],
    search: Literal["kdtree", "brute"] = "kdtree",
    num_threads: int = 2,
) -> Tensor:
    """Number of penetrating limb vertices per frame, phi = (e_r − e) · n_r > 0.

    Args:
        vertices: (T, V, 3) posed vertices of one character, cm.
        normals: (T, V, 3) their outward unit normals.
        limb_groups: per limb, (query idx (N_l,), reference idx (M_l,)) into V, e.g. from
            ``Character.limb_vertex_idx``; a limb with no queries contributes 0.
        search: "kdtree" (exact nearest vertex by scipy, fast) or "brute" (all distances).
        num_threads: threads for the k-d tree searches.
    Returns:
        (T,) int64 count, summed over the limbs.
    Raises:
        ValueError: on bad shapes, an unknown search, or queries with no reference.
    """
    check_last_dims("vertices", vertices, (3,))
    check_last_dims("normals", normals, tuple(vertices.shape[-2:]))
    if vertices.ndim != 3:
        raise ValueError(f"vertices must have shape (T, V, 3), got {tuple(vertices.shape)}")
    if search not in ("kdtree", "brute"):
        raise ValueError(f"search must be 'kdtree' or 'brute', got {search!r}")
    vertices, normals = vertices.detach(), normals.detach()
    num_frames = vertices.shape[0]
    counts = torch.zeros(num_frames, dtype=torch.int64)
    groups = [(q.to(torch.int64), r.to(torch.int64)) for q, r in limb_groups if q.numel() > 0]
    if any(r.numel() == 0 for _, r in groups):
        raise ValueError("a limb has query vertices but no reference vertices")
    if search == "brute":
        for query_idx, ref_idx in groups:
            phi = penetration_depth(
                vertices[:, query_idx], vertices[:, ref_idx], normals[:, ref_idx]
            )  # (T, N)
            counts += (phi > 0).sum(dim=-1)
        return counts
    points = vertices.to(torch.float64).numpy()  # scipy searches in float64 anyway
    jobs = [(t, g) for g in range(len(groups)) for t in range(num_frames)]
    np_groups = [(q.numpy(), r.numpy()) for q, r in groups]
    with ThreadPoolExecutor(max(1, num_threads)) as pool:
        found = list(
            pool.map(lambda job: _kdtree_nearest(points[job[0]], *np_groups[job[1]]), jobs)
        )
    frames = torch.arange(num_frames)[:, None]
    for g, (query_idx, ref_idx) in enumerate(groups):
        nearest = torch.from_numpy(np.stack(found[g * num_frames : (g + 1) * num_frames]))
        nearest_idx = ref_idx[nearest]  # (T, N) vertex index of each query's nearest reference
        queries = vertices[:, query_idx]
        # phi = (e_r − e) · n_r exactly as penetration_depth forms it; calling it with one
        # candidate per query costs as much as the search itself (measured), and the test
        # suite checks that both searches count the same phi > 0.
        phi = ((vertices[frames, nearest_idx] - queries) * normals[frames, nearest_idx]).sum(-1)
        counts += (phi > 0).sum(dim=-1)
    return counts


def penetration_rate(
    vertices: Tensor,
    normals: Tensor,
    limb_groups: Sequence[LimbGroup],
    search: Literal["kdtree", "brute"] = "kdtree",
    num_threads: int = 2,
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
    counts = penetration_counts(vertices, normals, limb_groups, search, num_threads)
    return counts.to(torch.float64) / num_queries
