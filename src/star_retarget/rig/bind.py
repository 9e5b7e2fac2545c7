"""From a file's rig (bind matrices, arbitrary rest rotations) to our identity-rest convention.

glTF and FBX rigs carry a non-identity rotation in every joint's bind pose, and often a scale
(Mixamo rigs in cm under an armature scaled by 0.01). Our ``Skeleton`` has identity rest
rotations: the rest pose is given by offsets alone (spec §0.1). The conversion, with B_j the
bind-pose world transform of joint j and G_j(t) its world transform in frame t:

- rest position p_j = translation of B_j, in cm; offset_j = p_j - p_parent (row 0: p_0);
- world rotation relative to the bind pose G'_j = R(G_j) ⊗ R(B_j)^-1, so identity = bind pose;
- local rotation Q_j = G'_parent^-1 ⊗ G'_j; the root's is G'_0, its position that of G_0.

R(M) is the rotation of a similarity matrix M (its polar factor), so a uniform scale anywhere
in the hierarchy drops out. FK of the result reproduces every joint's world position exactly
when the file's bones keep their bind lengths (local translations equal to the bind ones).
"""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np
import torch

from ..core import CANONICAL_JOINTS, Character, Motion, Skeleton
from ..errors import StarInputError
from ..geometry import matrix_to_quat, quat_to_matrix
from .canonical import canonical_mapping, fold_skeleton, strip_namespace

__all__ = [
    "trs_matrices",
    "rotation_part",
    "bind_skeleton",
    "rig_motion",
    "fold_character",
    "depth_first_order",
    "clip_index",
]


def _xyzw_to_matrix(xyzw: np.ndarray) -> np.ndarray:
    """(..., 4) (x, y, z, w) quaternions, glTF's and ufbx's layout -> (..., 3, 3) matrices."""
    wxyz = torch.from_numpy(np.asarray(xyzw, dtype=np.float64)[..., [3, 0, 1, 2]])
    return quat_to_matrix(wxyz).numpy()


def trs_matrices(t: np.ndarray, r: np.ndarray, s: np.ndarray) -> np.ndarray:
    """(..., 4, 4) T · R · S of (..., 3) translations, (..., 4) xyzw rotations, (..., 3) scales."""
    m = np.zeros(t.shape[:-1] + (4, 4))
    m[..., :3, :3] = _xyzw_to_matrix(r) * s[..., None, :]
    m[..., :3, 3] = t
    m[..., 3, 3] = 1.0
    return m


def rotation_part(matrices: np.ndarray) -> np.ndarray:
    """The rotation of each (scaled) linear map: its orthogonal polar factor.

    Args:
        matrices: (..., 3, 3) linear parts, each a rotation times a positive scale.
    Returns:
        (..., 3, 3) float64 rotation matrices (det +1).
    """
    u, _, vt = np.linalg.svd(np.asarray(matrices, dtype=np.float64))
    return u @ vt


def depth_first_order(roots: Sequence[int], children: dict[int, Sequence[int]]) -> list[int]:
    """Nodes of the trees under ``roots`` in depth-first pre-order (every parent first).

    Args:
        roots: the node ids to start from, in order.
        children: node id -> its child ids, in file order.
    Returns:
        The node ids visited.
    """
    order: list[int] = []
    stack = list(reversed(roots))
    while stack:
        node = stack.pop()
        order.append(node)
        stack.extend(reversed(children.get(node, ())))
    return order


def bind_skeleton(
    joint_names: Sequence[str],
    parents: Sequence[int],
    bind_world: np.ndarray,
    cm_per_unit: float,
) -> tuple[Skeleton, np.ndarray]:
    """The identity-rest skeleton of a rig given its bind-pose world transforms.

    Args:
        joint_names: J names; namespaces are stripped (``mixamorig:Hips`` -> ``Hips``).
        parents: J parent indices, ``parents[j] < j``, root first with -1.
        bind_world: (J, 4, 4) bind-pose world transforms (column vectors), file units.
        cm_per_unit: centimetres per file unit (100 for metres).
    Returns:
        The skeleton (offsets in cm) and the (J, 3, 3) bind world rotations R(B_j).
    """
    bind_world = np.asarray(bind_world, dtype=np.float64)
    positions = bind_world[:, :3, 3] * cm_per_unit  # (J, 3) world, cm
    offsets = positions.copy()
    for j, p in enumerate(parents):
        if p >= 0:
            offsets[j] = positions[j] - positions[p]
    names = tuple(strip_namespace(n) for n in joint_names)
    return Skeleton(names, tuple(parents), offsets), rotation_part(bind_world[:, :3, :3])


def rig_motion(
    skeleton: Skeleton,
    bind_rotations: np.ndarray,
    world: np.ndarray,
    cm_per_unit: float,
    fps: float,
    name: str,
) -> Motion:
    """A motion in our convention from the rig's world transforms in every frame.

    Args:
        skeleton: from ``bind_skeleton``.
        bind_rotations: (J, 3, 3) R(B_j) from ``bind_skeleton``.
        world: (T, J, 4, 4) world transforms G_j(t), file units.
        cm_per_unit: centimetres per file unit.
        fps: frames per second.
        name: the clip's name.
    Returns:
        The motion: local rotations relative to the bind pose, root world positions in cm.
    """
    world = np.asarray(world, dtype=np.float64)
    relative = rotation_part(world[..., :3, :3]) @ np.swapaxes(bind_rotations, -1, -2)  # G'
    local = relative.copy()
    parents = np.asarray(skeleton.parents[1:])
    local[:, 1:] = np.swapaxes(relative[:, parents], -1, -2) @ relative[:, 1:]
    rotations = matrix_to_quat(torch.from_numpy(local)).numpy()  # (T, J, 4)
    return Motion(skeleton, rotations, world[:, 0, :3, 3] * cm_per_unit, fps, name)


def fold_character(character: Character, source: str | os.PathLike) -> Character:
    """The character on the canonical 22 joints (Decision 1).

    Each vertex weight on a non-canonical joint (fingers, ``HeadTop_End``, eyes, folded
    intermediates) goes to the joint's nearest canonical ancestor; rows are renormalised to
    sum to 1 (the files' own sums are 1 to float32 precision or, on a few meshes, to 2%).

    Raises:
        StarInputError: if a canonical joint is missing or the tree contradicts the canonical one.
    """
    source = Path(source)
    skeleton = character.skeleton
    mapping = canonical_mapping(skeleton, source)
    if mapping.missing:
        raise StarInputError(source, f"canonical joints missing: {', '.join(mapping.missing)}")
    canonical_of = {j: CANONICAL_JOINTS.index(n) for n, j in mapping.source_idx.items()}
    target = np.empty(skeleton.num_joints, dtype=np.int64)
    for j, p in enumerate(skeleton.parents):
        # Joints come parents first, so an ancestor's target is known; every rig's root is Hips.
        target[j] = canonical_of.get(j, target[p] if p >= 0 else 0)
    weights = np.zeros((character.num_vertices, len(CANONICAL_JOINTS)))
    np.add.at(weights.T, target, character.skinning_weights.T)
    sums = weights.sum(axis=1, keepdims=True)
    if (sums <= 0).any():
        raise StarInputError(source, f"{int((sums <= 0).sum())} vertices have no skin weight")
    return Character(
        character.name,
        fold_skeleton(skeleton, source),
        character.rest_vertices_cm,
        character.faces,
        weights / sums,
        dict(character.metadata),
    )


def clip_index(
    clip: int | str, names: Sequence[str], kind: str, error: Callable[[str], Exception]
) -> int:
    """Index of ``clip``, given as an index or a name, among a file's clip ``names``.

    Args:
        kind: what the file calls a clip, for the messages ("animation", "animation stack").
        error: builds the exception to raise from a message (the file's own, naming it).
    Raises:
        error("no {kind} 'NAME'; ...") or error("{kind} index N out of range; ...").
    """
    if isinstance(clip, str):
        if clip not in names:
            raise error(f"no {kind} {clip!r}; the file has {list(names)}")
        clip = list(names).index(clip)
    if not 0 <= clip < len(names):
        raise error(f"{kind} index {clip} out of range; the file has {len(names)}")
    return clip
