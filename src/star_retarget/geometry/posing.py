"""Motions and characters to posed tensors: the one bridge from objects to FK and skinning."""

from __future__ import annotations

import torch
from torch import Tensor

from ..core import Character, Motion
from .fk import forward_kinematics
from .skinning import DEFAULT_CHUNK_SIZE, skin

__all__ = ["motion_fk", "skin_character"]


def motion_fk(motion: Motion, dtype: torch.dtype = torch.float64) -> tuple[Tensor, Tensor]:
    """World joint rotations and positions of every frame of a motion, on its own skeleton.

    Returns:
        global rotations (T, J, 4) and positions (T, J, 3), cm, in ``dtype``.
    """
    return forward_kinematics(
        torch.tensor(motion.rotations, dtype=dtype),
        torch.tensor(motion.skeleton.offsets_cm, dtype=dtype),
        motion.skeleton.parents,
        torch.tensor(motion.root_positions_cm, dtype=dtype),
    )


def skin_character(
    character: Character,
    global_rotations: Tensor,
    global_positions: Tensor,
    *,
    with_normals: bool = False,
    chunk_size: int = DEFAULT_CHUNK_SIZE,
) -> tuple[Tensor, Tensor | None]:
    """Skin a character's whole mesh by posed joints (``geometry.skin`` on its bind pose).

    Args:
        character: the skinned character; its skeleton's rest positions are the bind pose.
        global_rotations: (..., J, 4) posed global rotations, e.g. from ``motion_fk``.
        global_positions: (..., J, 3) posed global positions, cm.
        with_normals: also skin the area-weighted rest normals.
        chunk_size: as ``geometry.skin``.
    Returns:
        vertices (..., V, 3), cm, and unit normals (..., V, 3) or None; dtype of the pose.
    """
    dtype = global_rotations.dtype

    def tensor(array) -> Tensor:
        return torch.tensor(array, dtype=dtype, device=global_rotations.device)

    return skin(
        tensor(character.rest_vertices_cm),
        tensor(character.skinning_weights),
        tensor(character.skeleton.rest_positions_cm),
        global_rotations,
        global_positions,
        tensor(character.rest_vertex_normals) if with_normals else None,
        chunk_size,
    )
