"""Nearest neighbours and signed penetration depth.

Shared by the limb penetration loss and the penetration metric (Decisions 4 and 5), so the
metric's count of phi > 0 is exactly the loss's. Two searches: brute force in pure torch (a
matrix product gives all query-reference distances of a chunk, argmin picks the nearest; the
same code on CPU and CUDA) and a k-d tree per frame on the CPU (pykdtree). The search carries
no gradient; distances and depths are recomputed from the gathered neighbours, so they are
differentiable.
"""

from __future__ import annotations

from typing import Literal

import numpy as np
import torch
from pykdtree.kdtree import KDTree
from torch import Tensor

from ._checks import broadcast_shapes, check_last_dims

__all__ = [
    "DEFAULT_NN_CHUNK_SIZE",
    "nearest_neighbor",
    "nearest_neighbor_idx_kdtree",
    "penetration_depth",
]

# 2**20 float32 scores = 4 MB per chunk: on CPU measured 0.77 s vs 3.2 s for 2**24 and
# 1.0 s for 2**18 at 960 frames x 400 queries x 4000 references (the loss_speed sizes).
DEFAULT_NN_CHUNK_SIZE = 2**20

# pykdtree points per leaf: 16 and 32 tie on Ortiz and Man, 8 is slower on AJ
# (benchmarks/nearest_speed.py).
_LEAF_SIZE = 16


def _check_pair(queries: Tensor, references: Tensor) -> tuple[torch.Size, int, int]:
    check_last_dims("queries", queries, (3,))
    check_last_dims("references", references, (3,))
    if queries.ndim < 2 or references.ndim < 2:
        raise ValueError("queries and references must have shape (..., N, 3) and (..., M, 3)")
    if references.shape[-2] == 0:
        raise ValueError("references must hold at least one point")
    batch = broadcast_shapes(queries.shape[:-2], references.shape[:-2])
    return batch, queries.shape[-2], references.shape[-2]


@torch.no_grad()
def _nearest_idx(queries: Tensor, references: Tensor, chunk_size: int) -> Tensor:
    """(L, N) int64 argmin over M of ‖q − r‖ for (L, N, 3) queries, (L, M, 3) references."""
    num_items, num_queries, num_refs = queries.shape[0], queries.shape[1], references.shape[1]
    # Centre each item on its references: the argmin is translation-invariant, and small
    # coordinates keep the expanded form ‖r‖² − 2 q·r accurate in float32.
    centre = references.mean(dim=1, keepdim=True)  # (L, 1, 3)
    references = references - centre
    queries = queries - centre
    # ‖q‖² is constant along the argmin axis, so the score is [−2q, 1] · [r, ‖r‖²]: one
    # K = 4 matrix product (measured 1.4x faster on CPU than baddbmm with a broadcast ‖r‖²).
    ref_aug = torch.cat((references, (references * references).sum(-1, keepdim=True)), -1)
    ref_aug = ref_aug.transpose(1, 2).contiguous()  # (L, 4, M)
    query_aug = torch.cat((-2.0 * queries, torch.ones_like(queries[..., :1])), -1)  # (L, N, 4)
    idx = torch.empty(num_items, num_queries, dtype=torch.int64, device=queries.device)
    rows = max(1, chunk_size // num_refs)  # query rows (item x query) per chunk
    items_per_chunk = max(1, rows // max(num_queries, 1))
    queries_per_chunk = max(1, min(num_queries, rows))
    for i in range(0, num_items, items_per_chunk):
        item = slice(i, i + items_per_chunk)
        for n in range(0, num_queries, queries_per_chunk):
            query = slice(n, n + queries_per_chunk)
            scores = torch.bmm(query_aug[item, query], ref_aug[item])  # (l, n, M)
            # min(...).indices: measured 2.8x faster than argmin on CPU (torch 2.13).
            idx[item, query] = scores.min(dim=-1).indices
    return idx


def _gather(points: Tensor, idx: Tensor) -> Tensor:
    """(..., N, C) rows ``points[..., idx, :]`` for (..., M, C) points and (..., N) idx."""
    return torch.gather(points, -2, idx.unsqueeze(-1).expand(idx.shape + points.shape[-1:]))


Search = Literal["brute", "kdtree", "auto"]


def nearest_neighbor(
    queries: Tensor,
    references: Tensor,
    chunk_size: int = DEFAULT_NN_CHUNK_SIZE,
    search: Search = "brute",
) -> tuple[Tensor, Tensor]:
    """Index of and squared distance to each query's nearest reference (Euclidean).

    Args:
        queries: (..., N, 3) points, cm.
        references: (..., M, 3) points, M >= 1, leading axes broadcastable against queries'.
        chunk_size: query-reference distances formed at once. Peak extra memory is about
            chunk_size · itemsize bytes (4 MB in float32 at the default) plus the (..., N)
            outputs.
        search: "brute" (all distances, pure torch, any device), "kdtree"
            (``nearest_neighbor_idx_kdtree``: exact in float64 up to ties, CPU; on one
            thread 4.5x faster than brute on AJ's limb sets, 15x on Ortiz's: 16 vs 244 ms
            per frame, ``benchmarks/nearest_speed.py``) or "auto" (kdtree for CPU tensors,
            else brute).
    Returns:
        idx (..., N) int64 into the M axis (no gradient) and sq_dist (..., N) = ‖q − r_idx‖²,
        differentiable with respect to both inputs. Ties go to the lowest index up to
        rounding (the expanded form ‖r‖² − 2 q·r is compared, not the exact distance).
    Raises:
        ValueError: on shapes that are not (..., N, 3) / (..., M, 3) or an empty reference set.
    """
    if chunk_size < 1:
        raise ValueError(f"chunk_size must be >= 1, got {chunk_size}")
    if search not in ("brute", "kdtree", "auto"):
        raise ValueError(f"search must be 'brute', 'kdtree' or 'auto', got {search!r}")
    batch, num_queries, num_refs = _check_pair(queries, references)
    queries = queries.expand(batch + (num_queries, 3))
    references = references.expand(batch + (num_refs, 3))
    if search == "kdtree" or (search == "auto" and queries.device.type == "cpu"):
        idx = nearest_neighbor_idx_kdtree(queries, references)
    else:
        num_items = batch.numel()  # explicit: reshape(-1, 0, 3) is ambiguous when N = 0
        idx = _nearest_idx(
            queries.detach().reshape(num_items, num_queries, 3),
            references.detach().reshape(num_items, num_refs, 3),
            chunk_size,
        ).reshape(batch + (num_queries,))
    diff = queries - _gather(references, idx)
    return idx, (diff * diff).sum(-1)


def penetration_depth(
    queries: Tensor,
    references: Tensor,
    reference_normals: Tensor,
    chunk_size: int = DEFAULT_NN_CHUNK_SIZE,
    search: Search = "brute",
) -> Tensor:
    """Signed depth phi of each query below its nearest reference's surface (Decision 4).

    phi(e) = (e_r − e) · n_r with e_r the nearest reference vertex and n_r its outward unit
    normal, so phi > 0 means e is inside (the code's sign; the paper prints the opposite).
    References and normals are detached: the gradient reaches the queries only.

    Args:
        queries: (..., N, 3) query vertices, cm.
        references: (..., M, 3) reference vertices, cm, M >= 1.
        reference_normals: (..., M, 3) outward unit normals of the references.
        chunk_size, search: as ``nearest_neighbor``.
    Returns:
        phi (..., N), cm; count ``phi > 0`` for the penetration rate (Decision 5).
    Raises:
        ValueError: on mismatched shapes or an empty reference set.
    """
    check_last_dims("reference_normals", reference_normals, references.shape[-2:])
    batch, num_queries, num_refs = _check_pair(queries, references)
    references = references.detach().expand(batch + (num_refs, 3))
    normals = reference_normals.detach().expand(batch + (num_refs, 3))
    queries = queries.expand(batch + (num_queries, 3))
    idx, _ = nearest_neighbor(queries, references, chunk_size, search)
    return ((_gather(references, idx) - queries) * _gather(normals, idx)).sum(-1)


def nearest_neighbor_idx_kdtree(queries: Tensor, references: Tensor) -> Tensor:
    """Index of each query's nearest reference by one k-d tree per item (CPU).

    The same neighbours as ``nearest_neighbor`` up to ties, far faster on the CPU for large
    sets (a tree per frame instead of every query-reference distance). The trees are
    pykdtree's: on real limb sets they return scipy cKDTree's neighbours exactly, in 0.61-0.63x
    its time (``benchmarks/nearest_speed.py``). Queries run on pykdtree's OpenMP threads (all
    cores unless OMP_NUM_THREADS says otherwise). No gradient: gather the neighbours and
    recompute.

    Args:
        queries: (..., N, 3) points.
        references: (..., M, 3) points, M >= 1, same leading axes as queries.
    Returns:
        (..., N) int64 indices into the M axis, on the queries' device.
    """
    batch, num_queries, num_refs = _check_pair(queries, references)
    q = queries.detach().expand(batch + (num_queries, 3)).reshape(-1, num_queries, 3).cpu()
    r = references.detach().expand(batch + (num_refs, 3)).reshape(-1, num_refs, 3).cpu()
    found = np.zeros((q.shape[0], num_queries), dtype=np.int64)
    if num_queries:
        for item, (q_item, r_item) in enumerate(zip(q.numpy(), r.numpy(), strict=True)):
            # float64 keeps the search exact for float32 inputs.
            tree = KDTree(np.ascontiguousarray(r_item, dtype=np.float64), leafsize=_LEAF_SIZE)
            found[item] = tree.query(np.ascontiguousarray(q_item, dtype=np.float64))[1]
    return torch.from_numpy(found).reshape(batch + (num_queries,)).to(queries.device)
