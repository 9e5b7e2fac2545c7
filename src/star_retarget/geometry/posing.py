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
    rotations, root_positions, offsets = motion.to_tensors(dtype)
    return forward_kinematics(rotations, offsets, motion.skeleton.parents, root_positions)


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
    mesh = character.to_tensors(global_rotations.dtype, global_rotations.device)
    return skin(
        mesh.rest_vertices_cm,
        mesh.skinning_weights,
        mesh.bind_positions_cm,
        global_rotations,
        global_positions,
        mesh.rest_normals if with_normals else None,
        chunk_size,
    )
