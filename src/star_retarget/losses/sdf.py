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

from ..geometry import forward_kinematics, rest_positions, skin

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


def _grid_axis(grid_size: int, dtype: torch.dtype, device: torch.device) -> Tensor:
    """(G,) voxel centre coordinates of [R]'s kernel: −1 + (i + 0.5) · 2 / (G − 1)."""
    index = torch.arange(grid_size, dtype=dtype, device=device)
    return -1.0 + (index + 0.5) * 2.0 / (grid_size - 1)


def _hull_equations(points: np.ndarray) -> np.ndarray:
    """(F, 4) outward facet equations of the hull of (P, 3) points; (0, 4) if degenerate."""
    if len(points) < 4:
        return np.zeros((0, 4))
    try:
        return ConvexHull(points).equations
    except QhullError:  # flat or collinear part: no volume, no penetration field
        return np.zeros((0, 4))


def _depth_grid(points: np.ndarray, axis: Tensor, out: Tensor, cull: bool = True) -> None:
    """Add the inside depth of the hull of (P, 3) points to the (G, G, G) grid ``out``.

    Depth = min_f −(n_f · c + d_f) where every facet has n_f · c + d_f ≤ 0, else 0
    (Decision 10). With ``cull`` only voxels in the points' bounding box are evaluated:
    every other voxel is outside the hull, so the grid is the same as a full evaluation.
    """
    equations = _hull_equations(points)
    if equations.shape[0] == 0:
        return
    grid_size = axis.shape[0]
    step = 2.0 / (grid_size - 1)
    # Voxels i with lo ≤ c_i ≤ hi, c_i = −1 + (i + 0.5) · step.
    first = np.clip(np.ceil((points.min(0) + 1.0) / step - 0.5), 0, grid_size).astype(int)
    last = np.clip(np.floor((points.max(0) + 1.0) / step - 0.5), -1, grid_size - 1).astype(int)
    if not cull:
        first, last = np.zeros(3, dtype=int), np.full(3, grid_size - 1)
    if (last < first).any():
        return
    x, y, z = (axis[first[k] : last[k] + 1] for k in range(3))
    zz, yy, xx = torch.meshgrid(z, y, x, indexing="ij")
    centres = torch.stack((xx, yy, zz, torch.ones_like(xx)), dim=-1)  # (nz, ny, nx, 4)
    planes = torch.as_tensor(equations, dtype=axis.dtype, device=axis.device)  # (F, 4)
    depth = (-(centres @ planes.T)).amin(-1).clamp_min(0.0)  # (nz, ny, nx)
    out[first[2] : last[2] + 1, first[1] : last[1] + 1, first[0] : last[0] + 1] += depth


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
    cull_grid: bool = True,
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
        grid_size: G, 32 in [R]. Memory: B · T · G³ floats of fields (x5 with
            ``with_limb``): 960 frames x 5 x 32³ = 629 MB in float32.
        cull_grid: evaluate each hull only on the voxels inside its bounding box (the
            same grid, measured about 6x faster on CPU); False evaluates all G³ voxels
            against all facets, as Decision 10's text and [R]'s kernel do.
    Returns:
        () loss (1000 × normalised depth units).
    """
    if len(limb_query_idx) != len(SDF_LIMBS):
        raise ValueError(f"need {len(SDF_LIMBS)} limb index tensors, got {len(limb_query_idx)}")
    batch, num_frames = local_rotations.shape[:2]
    bind_positions = rest_positions(offsets, parents)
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

    # Fields: 0 = body + head hulls; 1 + l = the sum of limb l's segment hulls ("w/ limb").
    hull_groups: list[list[tuple[int, ...]]] = [[_BODY_PARTS, _HEAD_PARTS]]
    if with_limb:
        hull_groups += [list(segments) for segments in SDF_SEGMENTS]
    part = vertex_part.cpu().numpy()
    members = [[np.flatnonzero(np.isin(part, parts)) for parts in group] for group in hull_groups]
    points = normalised.detach().cpu().numpy().astype(np.float64)
    axis = _grid_axis(grid_size, vertices.dtype, vertices.device)
    # Stored (z, y, x) as [R]: grid_sample reads (x, y, z) against (D, H, W).
    fields = vertices.new_zeros(len(points), len(members), grid_size, grid_size, grid_size)
    for n, frame in enumerate(points):  # per frame, as [R]; hulls are constants of the loss
        for g, group in enumerate(members):
            for idx in group:
                _depth_grid(frame[idx], axis, fields[n, g], cull_grid)

    total = vertices.new_zeros(())
    for limb, (idx, threshold) in enumerate(zip(limb_query_idx, SDF_LIMB_THRESHOLDS, strict=True)):
        if idx.numel() == 0:  # a limb without vertices has nothing to push out
            continue
        field = fields[:, 0]
        if with_limb:  # plus every other limb's segments
            field = field + fields[:, [1 + o for o in range(4) if o != limb]].sum(1)
        sample_at = normalised[:, idx].reshape(batch * num_frames, 1, 1, -1, 3)
        depth = grid_sample(field[:, None], sample_at, mode="bilinear", align_corners=False)
        value = 1000.0 * depth.reshape(batch, num_frames, -1).mean(-1)  # (B, T)
        if use_thresholds:
            value = torch.where(value > threshold, value, torch.zeros_like(value))
        total = total + value.mean()
    return total
