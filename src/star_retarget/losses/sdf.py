"""R2ET-style signed-distance penetration loss L_sdf (Decision 10): the paper's baseline.

Per frame: skin the whole mesh, normalise it into its box (centre, s = 0.6 · longest side),
build convex hulls of the body (parts 0-3) and head (part 5) from the detached vertices
(scipy), evaluate the inside depth of each hull on a 32³ grid from its facet equations
(inside ⇔ n_f · c + d_f ≤ 0 for all facets; depth = min_f −(n_f · c + d_f)), sum the grids,
and sample them at the limb vertices (trilinear, align_corners=False, as [R]). Per limb and
frame: 1000 · mean depth, zeroed below the limb's threshold; L_sdf = Σ_limbs mean over frames.
The "w/ limb" variant adds the hulls of every segment of the three other limbs.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch
from scipy.spatial import ConvexHull, QhullError
from torch import Tensor
from torch.nn.functional import grid_sample

from ..geometry import forward_kinematics, quat_identity, skin

__all__ = ["SDF_LIMBS", "SDF_LIMB_THRESHOLDS", "SDF_SEGMENTS", "sdf_loss"]

# Decision 10 limb vertex groups of [R] (legs include the thigh), in order la, ra, ll, rl.
SDF_LIMBS: tuple[tuple[int, ...], ...] = (
    (15, 16, 17),
    (19, 20, 21),
    (6, 7, 8, 9),
    (10, 11, 12, 13),
)
# [R] training thresholds on 1000 · mean depth, per limb.
SDF_LIMB_THRESHOLDS: tuple[float, ...] = (3.0, 6.0, 10.0, 15.0)
# "w/ limb" segments of each limb: upper arm, forearm, hand / thigh, shin, foot + toe.
SDF_SEGMENTS: tuple[tuple[tuple[int, ...], ...], ...] = (
    ((15,), (16,), (17,)),
    ((19,), (20,), (21,)),
    ((6,), (7,), (8, 9)),
    ((10,), (11,), (12, 13)),
)
_BODY_PARTS = (0, 1, 2, 3)
_HEAD_PARTS = (5,)
# Facets padded to a common count get n = 0, d = −_PAD: their −(n · c + d) never wins the min.
_PAD = 1e6


def _grid_centres(grid_size: int, dtype: torch.dtype, device: torch.device) -> Tensor:
    """(G³, 3) voxel centres (x, y, z), z slowest, with [R]'s −1 + (i + 0.5) · 2 / (G − 1)."""
    axis = -1.0 + (torch.arange(grid_size, dtype=dtype, device=device) + 0.5) * 2.0 / (
        grid_size - 1
    )
    z, y, x = torch.meshgrid(axis, axis, axis, indexing="ij")
    return torch.stack((x, y, z), dim=-1).reshape(-1, 3)


def _hull_equations(points: np.ndarray) -> np.ndarray:
    """(F, 4) outward facet equations of the hull of (P, 3) points; (0, 4) if degenerate."""
    if len(points) < 4:
        return np.zeros((0, 4))
    try:
        return ConvexHull(points).equations
    except QhullError:  # flat or collinear part: no volume, no penetration field
        return np.zeros((0, 4))


def _depth_grids(
    equations: list[list[np.ndarray]], centres: Tensor, grid_size: int, frame_chunk: int
) -> Tensor:
    """(N, H, G, G, G) inside depth of each frame's H hulls on the grid, zero outside."""
    num_frames, num_hulls = len(equations), len(equations[0])
    max_facets = max((e.shape[0] for row in equations for e in row), default=0)
    padded = np.zeros((num_frames, num_hulls, max(max_facets, 1), 4))
    padded[..., 3] = -_PAD
    for n, row in enumerate(equations):
        for h, eq in enumerate(row):
            padded[n, h, : eq.shape[0]] = eq
    planes = torch.as_tensor(padded, dtype=centres.dtype, device=centres.device)
    has_hull = torch.as_tensor(
        [[e.shape[0] > 0 for e in row] for row in equations], device=centres.device
    )
    homogeneous = torch.cat((centres, torch.ones_like(centres[:, :1])), -1)  # (G³, 4)
    grids = []
    for start in range(0, num_frames, frame_chunk):
        chunk = planes[start : start + frame_chunk]  # (n, H, F, 4)
        signed = torch.einsum("pc,nhfc->nhpf", homogeneous, chunk)  # n · c + d
        depth = (-signed).amin(-1).clamp_min(0.0)  # (n, H, G³)
        grids.append(depth * has_hull[start : start + frame_chunk, :, None])
    return torch.cat(grids).reshape(num_frames, num_hulls, grid_size, grid_size, grid_size)


def sdf_loss(
    local_rotations: Tensor,
    offsets: Tensor,
    parents: Sequence[int],
    rest_vertices: Tensor,
    skinning_weights: Tensor,
    vertex_part: Tensor,
    limb_query_idx: Sequence[Tensor],
    with_limb: bool = False,
    use_thresholds: bool = True,
    grid_size: int = 32,
    frame_chunk: int = 8,
) -> Tensor:
    """L_sdf of Decision 10 (R2ET's repulsion term; optionally "w/ limb").

    Args:
        local_rotations: (B, T, J, 4) target local rotations.
        offsets: (J, 3) the mesh's bind skeleton offsets, cm.
        parents: J parent indices (canonical skeleton: the part indices above assume it).
        rest_vertices: (V, 3) bind-pose world vertices, cm.
        skinning_weights: (V, J) weights.
        vertex_part: (V,) int64 part of each vertex (argmax of the weights).
        limb_query_idx: 4 index tensors into V, the query vertices of la, ra, ll, rl
            (all of each SDF_LIMBS group in [R]; a sample of it in the speed benchmark).
        with_limb: add the other limbs' segment hulls to each limb's field.
        use_thresholds: apply SDF_LIMB_THRESHOLDS (on in [R] training).
        grid_size: G, 32 in [R].
        frame_chunk: frames per chunk of the grid evaluation; peak memory about
            frame_chunk · H · G³ · F floats for H hulls of up to F facets.
    Returns:
        () loss (1000 × normalised depth units).
    """
    if len(limb_query_idx) != len(SDF_LIMBS):
        raise ValueError(f"need {len(SDF_LIMBS)} limb index tensors, got {len(limb_query_idx)}")
    batch, num_frames = local_rotations.shape[:2]
    _, bind_positions = forward_kinematics(
        quat_identity(tuple(offsets.shape[:-1]), like=offsets), offsets, parents
    )
    global_rotations, global_positions = forward_kinematics(local_rotations, offsets, parents)
    vertices, _ = skin(
        rest_vertices, skinning_weights, bind_positions, global_rotations, global_positions
    )
    vertices = vertices.reshape(batch * num_frames, -1, 3)  # (N, V, 3)
    # [R] normalises each frame into its box and does not detach the box.
    high, low = vertices.amax(dim=1, keepdim=True), vertices.amin(dim=1, keepdim=True)
    centre = 0.5 * (high + low)
    scale = 0.6 * (high - low).amax(dim=-1, keepdim=True)
    normalised = (vertices - centre) / scale

    hull_parts: list[tuple[int, ...]] = [_BODY_PARTS, _HEAD_PARTS]
    if with_limb:
        hull_parts += [segment for limb in SDF_SEGMENTS for segment in limb]
    part = vertex_part.cpu().numpy()
    members = [np.flatnonzero(np.isin(part, parts)) for parts in hull_parts]
    points = normalised.detach().cpu().numpy().astype(np.float64)
    equations = [[_hull_equations(frame[idx]) for idx in members] for frame in points]
    centres = _grid_centres(grid_size, vertices.dtype, vertices.device)
    grids = _depth_grids(equations, centres, grid_size, frame_chunk)  # (N, H, G, G, G)
    base = grids[:, 0] + grids[:, 1]  # body + head

    total = vertices.new_zeros(())
    for limb, (idx, threshold) in enumerate(zip(limb_query_idx, SDF_LIMB_THRESHOLDS, strict=True)):
        if idx.numel() == 0:  # a limb without vertices has nothing to push out
            continue
        field = base
        if with_limb:
            others = [2 + 3 * other + s for other in range(4) if other != limb for s in range(3)]
            field = base + grids[:, others].sum(1)
        # grid_sample reads (x, y, z) against a (D=z, H=y, W=x) volume, as [R] stores it.
        sample_at = normalised[:, idx].reshape(batch * num_frames, 1, 1, -1, 3)
        depth = grid_sample(field[:, None], sample_at, mode="bilinear", align_corners=False)
        value = 1000.0 * depth.reshape(batch, num_frames, -1).mean(-1)  # (B, T)
        if use_thresholds:
            value = torch.where(value > threshold, value, torch.zeros_like(value))
        total = total + value.mean()
    return total
