"""Limb penetration loss L_lp (paper Eq. 7, Decision 4).

For each limb, its query vertices and the vertices of every other body part (the references,
other limbs included) are skinned with the target's rotations; each query's nearest reference
e_r with outward normal n_r gives phi = (e_r − e) · n_r, positive inside. L_lp is the sum of
ReLU(phi) over all limb queries divided by their count (Eq. 7 form; Decision 4 weights it).
Lengths are cm. The vertex groups come from the caller (``Character.limb_vertex_idx``):
losses never see a Character.

The vertex samples are drawn once per character (``sample_limb_vertices``) and reused for
every frame and item of a batch, as [C] does once per epoch.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from functools import cached_property

import numpy as np
import torch
from torch import Tensor

from ..geometry import forward_kinematics, quat_identity, skin
from ..geometry.nearest import DEFAULT_NN_CHUNK_SIZE, Search, penetration_depth

__all__ = [
    "LimbSamples",
    "sample_limb_vertices",
    "limb_penetration_depths",
    "limb_penetration_loss",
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
        """A copy with every tensor moved to ``device`` and cast to ``dtype``."""
        return LimbSamples(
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


def limb_penetration_depths(
    local_rotations: Tensor,
    offsets: Tensor,
    parents: Sequence[int],
    samples: LimbSamples,
    chunk_size: int = DEFAULT_NN_CHUNK_SIZE,
    search: Search = "auto",
) -> list[Tensor]:
    """Signed depth phi of every limb query (Decision 4), posed by ``local_rotations``.

    Skins only the sampled vertices. The root stays at its rest position: penetration does
    not depend on translation.

    Args:
        local_rotations: (..., J, 4) local joint rotations (w, x, y, z), e.g. (B, T, J, 4).
        offsets: (J, 3) the mesh's bind skeleton offsets, cm (row 0: root rest position).
        parents: J parent indices.
        samples: the character's ``LimbSamples``, same dtype and device as the rotations.
        chunk_size: of the brute-force nearest-neighbour search (``geometry.nearest``).
        search: "auto" (k-d tree on CPU, brute force on CUDA), "brute" or "kdtree"; the
            same nearest vertex up to exact ties.
    Returns:
        One (..., N_l) tensor of phi per limb, cm; phi > 0 inside.
    """
    # Bind pose = identity rotations (spec §0.1): joint positions are the cumulative offsets.
    _, bind_positions = forward_kinematics(
        quat_identity(tuple(offsets.shape[:-1]), like=offsets), offsets, parents
    )
    global_rotations, global_positions = forward_kinematics(local_rotations, offsets, parents)
    vertices, weights, rest_normals, query_pos, reference_pos = samples.distinct
    posed, normals = skin(
        vertices, weights, bind_positions, global_rotations, global_positions, rest_normals
    )  # (..., U, 3)
    posed_refs, normals = posed.detach(), normals.detach()  # constants (Decision 4)
    depths = []
    query_parts = query_pos.split(samples.query_counts)
    reference_parts = reference_pos.split(samples.reference_counts)
    for query_idx, reference_idx in zip(query_parts, reference_parts, strict=True):
        # A repeated reference is the same point: searching each once gives the same phi.
        reference_idx = torch.unique(reference_idx)
        depths.append(
            penetration_depth(
                posed[..., query_idx, :],
                posed_refs[..., reference_idx, :],
                normals[..., reference_idx, :],
                chunk_size,
                search,
            )
        )
    return depths


def limb_penetration_loss(
    local_rotations: Tensor,
    offsets: Tensor,
    parents: Sequence[int],
    samples: LimbSamples,
    mask: Tensor | None = None,
    chunk_size: int = DEFAULT_NN_CHUNK_SIZE,
    search: Search = "auto",
) -> Tensor:
    """L_lp = Σ_l Σ_{frames, e ∈ E_l} ReLU(phi(e)) / (N_frames · Σ_l N_l), cm (Eq. 7).

    With equal N_l this is [C]'s sum of four per-limb means divided by 4 (Decision 4: the
    `code` preset's λ_lp = 40 compensates).

    Args:
        local_rotations: (..., J, 4) local rotations, e.g. (B, T, J, 4).
        offsets: (J, 3) the mesh's bind skeleton offsets, cm.
        parents: J parent indices.
        samples: the character's ``LimbSamples``.
        mask: optional (...) frame weights (1 valid, 0 padded or masked); N_frames = max(Σ mask, 1).
        chunk_size, search: of the nearest-neighbour search (``limb_penetration_depths``).
    Returns:
        () loss, cm.
    """
    depths = limb_penetration_depths(local_rotations, offsets, parents, samples, chunk_size, search)
    penetration = torch.cat(depths, dim=-1).relu().sum(-1)  # (...) per frame
    num_queries = max(sum(samples.query_counts), 1)
    if mask is None:
        return penetration.sum() / (max(penetration.numel(), 1) * num_queries)
    return (penetration * mask).sum() / (mask.sum().clamp_min(1.0) * num_queries)
