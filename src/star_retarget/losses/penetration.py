"""Limb penetration loss L_lp (paper Eq. 7, Decision 4).

For each limb, its query vertices and the vertices of every other body part (the references,
other limbs included) are skinned with the target's rotations; each query's nearest reference
e_r with outward normal n_r gives phi = (e_r − e) · n_r, positive inside. L_lp is the sum of
ReLU(phi) over all limb queries divided by their count (Eq. 7 form; Decision 4 weights it).
Lengths are cm. The vertex groups come from the caller (``Character.limb_vertex_idx``):
losses never see a Character.

The vertex samples are drawn once per character (``sample_limb_vertices``) and reused for
every frame and item of a batch, as [C] does once per epoch. The loss is split in two: the
exact nearest-reference assignment (``nearest_references``, no autograd) and the depth of each
query below its assigned reference (``limb_penetration_loss``), so a caller can reuse an
assignment for a few steps.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from functools import cached_property

import numpy as np
import torch
from torch import Tensor

from ..geometry import forward_kinematics, rest_positions, skin
from ..geometry.nearest import DEFAULT_NN_CHUNK_SIZE, Search, nearest_neighbor

__all__ = [
    "LimbSamples",
    "sample_limb_vertices",
    "limb_penetration_depths",
    "limb_penetration_loss",
    "nearest_references",
]


@dataclass(frozen=True, eq=False)
class LimbSamples:
    """Bind-pose vertex samples of one character for L_lp, all limbs concatenated.

    Attributes:
        limb_names: the L limb names, in the order of the counts below.
        query_vertices: (Nq, 3) bind-pose world positions of every limb's queries, cm,
            limb after limb.
        query_weights: (Nq, J) their skinning weights.
        query_counts: L query counts N_l (sum Nq).
        reference_vertices: (Nr, 3) bind-pose world positions of every limb's references, cm.
        reference_normals: (Nr, 3) their outward unit bind-pose normals.
        reference_weights: (Nr, J) their skinning weights.
        reference_counts: L reference counts N_l^r (sum Nr), each >= 1.
        query_vertex_idx: optional (Nq,) int64 mesh index of each query; with
            ``reference_vertex_idx`` it lets the loss skin each distinct vertex once.
        reference_vertex_idx: optional (Nr,) int64 mesh index of each reference.
    """

    limb_names: tuple[str, ...]
    query_vertices: Tensor
    query_weights: Tensor
    query_counts: tuple[int, ...]
    reference_vertices: Tensor
    reference_normals: Tensor
    reference_weights: Tensor
    reference_counts: tuple[int, ...]
    query_vertex_idx: Tensor | None = None
    reference_vertex_idx: Tensor | None = None

    def __post_init__(self) -> None:
        if sum(self.query_counts) != self.query_vertices.shape[0]:
            raise ValueError("query_counts do not sum to the number of query vertices")
        if sum(self.reference_counts) != self.reference_vertices.shape[0]:
            raise ValueError("reference_counts do not sum to the number of reference vertices")
        if min(self.reference_counts, default=1) < 1:
            raise ValueError("every limb needs at least one reference vertex")

    def to(
        self, device: torch.device | str | None = None, dtype: torch.dtype | None = None
    ) -> LimbSamples:
        """A copy with every tensor moved to ``device`` and cast to ``dtype``.

        The distinct-vertex tables are computed here, before the move, and moved with the
        rest: ``torch.unique`` has no result shape on the meta device.
        """

        def move(t: Tensor) -> Tensor:
            return t.to(device, dtype) if t.is_floating_point() else t.to(device)

        moved = LimbSamples(
            self.limb_names,
            self.query_vertices.to(device, dtype),
            self.query_weights.to(device, dtype),
            self.query_counts,
            self.reference_vertices.to(device, dtype),
            self.reference_normals.to(device, dtype),
            self.reference_weights.to(device, dtype),
            self.reference_counts,
            None if self.query_vertex_idx is None else self.query_vertex_idx.to(device),
            None if self.reference_vertex_idx is None else self.reference_vertex_idx.to(device),
        )
        # cached_property stores in the instance dict, which a frozen dataclass allows.
        moved.__dict__["distinct"] = tuple(move(t) for t in self.distinct)
        moved.__dict__["reference_slots"] = tuple(
            (move(u), move(f)) for u, f in self.reference_slots
        )
        return moved

    @cached_property
    def reference_slots(self) -> tuple[tuple[Tensor, Tensor], ...]:
        """Per limb: its distinct reference vertices (positions into ``distinct``'s U) and,
        for each, the first slot of the limb's references that holds it. A repeated
        reference is the same point: the search looks at each once."""
        reference_pos = self.distinct[4]
        return tuple(_first_slots(part) for part in reference_pos.split(self.reference_counts))

    @cached_property
    def distinct(self) -> tuple[Tensor, Tensor, Tensor, Tensor, Tensor]:
        """Each sampled mesh vertex once: draws with replacement repeat vertices (4 x 4000
        references of a 4,034-vertex Kaya hold about 3,000 distinct ones), so the loss skins
        (U, ...) distinct vertices and gathers.

        Returns:
            vertices (U, 3), weights (U, J), normals (U, 3) (zero for query-only vertices),
            query positions (Nq,) and reference positions (Nr,) int64 into U.
        """
        if self.query_vertex_idx is None or self.reference_vertex_idx is None:
            vertices = torch.cat((self.query_vertices, self.reference_vertices))
            weights = torch.cat((self.query_weights, self.reference_weights))
            normals = torch.cat((torch.zeros_like(self.query_vertices), self.reference_normals))
            num_queries = self.query_vertices.shape[0]
            positions = torch.arange(vertices.shape[0], device=vertices.device)
            return vertices, weights, normals, positions[:num_queries], positions[num_queries:]
        num_queries = self.query_vertex_idx.shape[0]
        unique, inverse = torch.unique(
            torch.cat((self.query_vertex_idx, self.reference_vertex_idx)), return_inverse=True
        )
        query_pos, reference_pos = inverse[:num_queries], inverse[num_queries:]
        vertices = self.query_vertices.new_zeros(unique.shape[0], 3)
        weights = self.query_weights.new_zeros(unique.shape[0], self.query_weights.shape[1])
        normals = torch.zeros_like(vertices)
        # Duplicates hold identical rows, so the order of these writes does not matter.
        vertices[query_pos], weights[query_pos] = self.query_vertices, self.query_weights
        vertices[reference_pos], weights[reference_pos] = (
            self.reference_vertices,
            self.reference_weights,
        )
        normals[reference_pos] = self.reference_normals
        return vertices, weights, normals, query_pos, reference_pos


def _draw(idx: np.ndarray, count: int | None, generator: torch.Generator) -> np.ndarray:
    """``count`` entries of ``idx`` drawn uniformly with replacement, or all when None."""
    if count is None:
        return idx
    if count < 1:
        raise ValueError(f"a sample size must be >= 1, got {count}")
    if len(idx) == 0:  # an empty query group (Mutant's LeftHand is only a part) stays empty
        return idx
    pick = torch.randint(len(idx), (count,), generator=generator).numpy()
    return idx[pick]


def sample_limb_vertices(
    rest_vertices: np.ndarray | Tensor,
    rest_normals: np.ndarray | Tensor,
    skinning_weights: np.ndarray | Tensor,
    limb_vertex_idx: Mapping[str, tuple[np.ndarray, np.ndarray]],
    generator: torch.Generator,
    num_query: int | None = 300,
    num_reference: int | None = 4000,
    dtype: torch.dtype = torch.float32,
    device: torch.device | str | None = None,
) -> LimbSamples:
    """Draw each limb's query and reference vertices (Decision 4: with replacement).

    Args:
        rest_vertices: (V, 3) bind-pose world vertices, cm (``Character.rest_vertices_cm``).
        rest_normals: (V, 3) outward unit normals (``Character.rest_vertex_normals``).
        skinning_weights: (V, J) weights.
        limb_vertex_idx: limb name -> (query vertex idx, reference vertex idx), as
            ``Character.limb_vertex_idx``; the mapping's order is kept.
        generator: the torch generator of the draw (one draw per character, reused).
        num_query: N_l per limb (300 in the `code` preset, 400 in `paper`); None keeps the
            whole query group (the penetration metric's setting).
        num_reference: N_l^r per limb (4000); None keeps the whole reference group.
        dtype, device: of the returned tensors.
    Returns:
        The samples.
    Raises:
        ValueError: on an empty reference group or a sample size below 1.
    """
    vertices = np.asarray(rest_vertices, dtype=np.float64)
    normals = np.asarray(rest_normals, dtype=np.float64)
    weights = np.asarray(skinning_weights, dtype=np.float64)
    queries, references = [], []
    for name, (query_idx, reference_idx) in limb_vertex_idx.items():
        if len(reference_idx) == 0:
            raise ValueError(f"limb {name} has no reference vertices")
        queries.append(_draw(np.asarray(query_idx, dtype=np.int64), num_query, generator))
        references.append(
            _draw(np.asarray(reference_idx, dtype=np.int64), num_reference, generator)
        )
    q_idx = np.concatenate(queries) if queries else np.zeros(0, dtype=np.int64)
    r_idx = np.concatenate(references) if references else np.zeros(0, dtype=np.int64)

    def tensor(array: np.ndarray) -> Tensor:
        return torch.as_tensor(array, dtype=dtype, device=device)

    return LimbSamples(
        tuple(limb_vertex_idx),
        tensor(vertices[q_idx]),
        tensor(weights[q_idx]),
        tuple(len(i) for i in queries),
        tensor(vertices[r_idx]),
        tensor(normals[r_idx]),
        tensor(weights[r_idx]),
        tuple(len(i) for i in references),
        torch.as_tensor(q_idx, device=device),
        torch.as_tensor(r_idx, device=device),
    )


GlobalPose = tuple[Tensor, Tensor]
"""(global rotations (..., J, 4), global positions (..., J, 3)) of ``forward_kinematics``."""


def _pose(
    local_rotations: Tensor,
    offsets: Tensor,
    parents: Sequence[int],
    global_pose: GlobalPose | None = None,
) -> tuple[Tensor, Tensor, Tensor]:
    """Bind joint positions (J, 3) and posed global rotations / positions of the mesh skeleton.

    The bind pose has identity rotations (spec §0.1): its joints are the cumulative offsets.
    """
    if global_pose is None:
        global_pose = forward_kinematics(local_rotations, offsets, parents)
    return rest_positions(offsets, parents), *global_pose


@torch.no_grad()
def _search(
    pose: tuple[Tensor, Tensor, Tensor], samples: LimbSamples, chunk_size: int, search: Search
) -> Tensor:
    """``nearest_references`` of the pose ``_pose`` returned: (..., Nq) int64."""
    vertices, weights, _, query_pos, _ = samples.distinct
    posed, _ = skin(vertices, weights, *pose)  # (..., U, 3)
    idx = []
    first_reference = 0
    query_parts = query_pos.split(samples.query_counts)
    for query_idx, (unique, slot), count in zip(
        query_parts, samples.reference_slots, samples.reference_counts, strict=True
    ):
        found, _ = nearest_neighbor(
            posed[..., query_idx, :], posed[..., unique, :], chunk_size, search
        )
        idx.append(slot[found] + first_reference)
        first_reference += count
    return torch.cat(idx, dim=-1)


@torch.no_grad()
def nearest_references(
    local_rotations: Tensor,
    offsets: Tensor,
    parents: Sequence[int],
    samples: LimbSamples,
    chunk_size: int = DEFAULT_NN_CHUNK_SIZE,
    search: Search = "auto",
) -> Tensor:
    """The exact nearest reference of every limb query among its limb's references.

    The assignment half of L_lp, without autograd: ``limb_penetration_loss`` takes it, so a
    caller may search once and reuse it for a few steps (test-time optimisation) or search
    every step (training).

    Args:
        local_rotations: (..., J, 4) local rotations posing the mesh, e.g. (B, T, J, 4).
        offsets: (J, 3) the mesh's bind skeleton offsets, cm.
        parents: J parent indices.
        samples: the character's ``LimbSamples``, same device as the rotations.
        chunk_size, search: of ``geometry.nearest.nearest_neighbor``.
    Returns:
        (..., Nq) int64 index into the concatenated references (``samples.reference_*``)
        of each query's nearest one of its own limb.
    """
    return _search(_pose(local_rotations, offsets, parents), samples, chunk_size, search)


def _first_slots(positions: Tensor) -> tuple[Tensor, Tensor]:
    """Distinct values of ``positions`` and, for each, the first slot holding it."""
    unique, inverse = torch.unique(positions, return_inverse=True)
    slots = torch.arange(positions.shape[0], device=positions.device)
    first = torch.full_like(unique, positions.shape[0]).scatter_reduce(
        0, inverse, slots, reduce="amin"
    )
    return unique, first


def limb_penetration_depths(
    local_rotations: Tensor,
    offsets: Tensor,
    parents: Sequence[int],
    samples: LimbSamples,
    reference_idx: Tensor | None = None,
    chunk_size: int = DEFAULT_NN_CHUNK_SIZE,
    search: Search = "auto",
    *,
    global_pose: GlobalPose | None = None,
) -> list[Tensor]:
    """Signed depth phi of every limb query (Decision 4), posed by ``local_rotations``.

    phi = (e_r − e) · n_r against each query's assigned reference e_r, skinned at the same
    pose with its normal n_r; references and normals are constants (detached). The root
    stays at its rest position: penetration does not depend on translation.

    Args:
        local_rotations: (..., J, 4) local joint rotations (w, x, y, z), e.g. (B, T, J, 4).
        offsets: (J, 3) the mesh's bind skeleton offsets, cm (row 0: root rest position).
        parents: J parent indices.
        samples: the character's ``LimbSamples``, same dtype and device as the rotations.
        reference_idx: (..., Nq) assignment from ``nearest_references`` (possibly of an
            earlier pose); None searches the exact nearest references of this pose.
        chunk_size, search: of the search when ``reference_idx`` is None.
        global_pose: optional ``forward_kinematics(local_rotations, offsets, parents)``,
            computed by the caller (``retarget_loss`` poses every mesh's items in one call).
    Returns:
        One (..., N_l) tensor of phi per limb, cm; phi > 0 inside.
    """
    bind, rotations, positions = _pose(local_rotations, offsets, parents, global_pose)
    if reference_idx is None:  # the search poses the same skeleton: reuse it, detached
        pose = (bind, rotations.detach(), positions.detach())
        reference_idx = _search(pose, samples, chunk_size, search)
    vertices, weights, normals, query_pos, reference_pos = samples.distinct
    queries, _ = skin(
        vertices[query_pos], weights[query_pos], bind, rotations, positions
    )  # (..., Nq, 3)
    with torch.no_grad():  # constants of L_lp (Decision 4); each query's own reference
        slot = reference_pos[reference_idx]  # (..., Nq) into the distinct vertices
        references, reference_normals = skin(
            vertices[slot], weights[slot], bind, rotations, positions, normals[slot]
        )
    phi = ((references - queries) * reference_normals).sum(-1)
    return list(phi.split(samples.query_counts, dim=-1))


def limb_penetration_loss(
    local_rotations: Tensor,
    offsets: Tensor,
    parents: Sequence[int],
    samples: LimbSamples,
    reference_idx: Tensor | None = None,
    mask: Tensor | None = None,
    max_depth_cm: float | None = None,
    chunk_size: int = DEFAULT_NN_CHUNK_SIZE,
    search: Search = "auto",
    *,
    global_pose: GlobalPose | None = None,
) -> Tensor:
    """L_lp = Σ_l Σ_{frames, e ∈ E_l} ReLU(phi(e)) / (N_frames · Σ_l N_l), cm (Eq. 7).

    With equal N_l this is [C]'s sum of four per-limb means divided by 4 (Decision 4: the
    `code` preset's λ_lp = 40 compensates). The one L_lp of the project: training and the
    test-time optimisation both call it.

    Args:
        local_rotations: (..., J, 4) local rotations, e.g. (B, T, J, 4).
        offsets: (J, 3) the mesh's bind skeleton offsets, cm.
        parents: J parent indices.
        samples: the character's ``LimbSamples``.
        reference_idx: the queries' references (``nearest_references``); None: exact.
        mask: optional (...) frame weights (1 valid, 0 padded or masked); N_frames = max(Σ mask, 1).
        max_depth_cm: optional cap on each query's depth, min(ReLU(phi), cap): a query deeper
            than the cap adds the cap and no gradient. Not in [C] (None, the default, is
            Eq. 7); the test-time optimisation uses it (``retarget/optimize.py``).
        chunk_size, search: of the nearest-reference search when ``reference_idx`` is None.
        global_pose: optional precomputed FK of the rotations (``limb_penetration_depths``).
    Returns:
        () loss, cm.
    """
    depths = limb_penetration_depths(
        local_rotations,
        offsets,
        parents,
        samples,
        reference_idx,
        chunk_size,
        search,
        global_pose=global_pose,
    )
    depth = torch.cat(depths, dim=-1).relu()
    if max_depth_cm is not None:
        depth = depth.clamp(max=max_depth_cm)
    penetration = depth.sum(-1)  # (...) per frame
    num_queries = max(sum(samples.query_counts), 1)
    if mask is None:
        return penetration.sum() / (max(penetration.numel(), 1) * num_queries)
    return (penetration * mask).sum() / (mask.sum().clamp_min(1.0) * num_queries)
