"""Blender poses to star-retarget's frame and back: plain numpy, no bpy.

Blender's world is Z up, in metres (one Blender unit); star-retarget's and glTF's are Y up,
star-retarget in centimetres and glTF in metres. The change of axes is the glTF exporter's:
(x, y, z) in Blender is (x, z, -y) in Y up. Every matrix is a 4 x 4 column-vector transform.

A bone's motion is carried as its world delta D(t) = W(t) @ W_rest^-1, the transform that takes
the rest pose to the pose. It does not depend on the bone's own axes (Blender's bones point
along +Y, a glTF joint or a BVH joint along anything), so the source's and the target's bone
orientations never have to agree with star-retarget's.
"""

import numpy as np

from .bvh_write import BvhRig
from .errors import RetargetError

__all__ = [
    "BLENDER_TO_Y_UP",
    "CM_PER_METRE",
    "bone_basis",
    "bvh_rig",
    "check_inheritance",
    "matrix_to_quat_wxyz",
    "target_pose",
]

CM_PER_METRE = 100.0
# (x, y, z) Blender -> (x, z, -y) Y up: a proper rotation (-90° about X).
BLENDER_TO_Y_UP = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])
# A source bone whose pose scales it beyond this (a singular value of its delta) cannot be
# carried by BVH, which has no scale channels.
_SCALE_TOL = 1e-3
# A non-root joint whose offset from its parent moves less than this does not translate: it is
# float32 noise (Blender poses in float32; 5.5e-4 cm on a Mixamo clip's legs, whose location
# curves are constant). Beyond it the joint gets BVH position channels.
_TRANSLATION_TOL_CM = 0.01


def _axes4() -> np.ndarray:
    out = np.eye(4)
    out[:3, :3] = BLENDER_TO_Y_UP
    return out


def _nearest_rotation(linear: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The rotations nearest to (..., 3, 3) matrices and their (..., 3) singular values."""
    u, s, vt = np.linalg.svd(linear)
    return u @ vt, s


def bvh_rig(
    names: list[str],
    parents: list[int],
    rest_world: np.ndarray,
    frames_world: np.ndarray,
    fps: float,
) -> BvhRig:
    """A source armature's motion as a BVH rig in cm, Y up, identity = its rest pose.

    Args:
        names: J bone names (whitespace, which BVH cannot hold, becomes "_").
        parents: J parent indices, -1 for the one root (joint 0), parents first.
        rest_world: (J, 4, 4) Blender world matrices of the bones at rest
            (``object.matrix_world @ bone.matrix_local``), metres.
        frames_world: (T, J, 4, 4) their world matrices in each frame
            (``object.matrix_world @ pose_bone.matrix``), metres.
        fps: frames per second.
    Returns:
        The rig: offsets from the rest heads, local rotations from the world deltas.
    Raises:
        RetargetError: if a bone is scaled in some frame (BVH carries no scale).
    """
    delta, sigma = _nearest_rotation(
        frames_world[..., :3, :3] @ np.linalg.inv(rest_world[:, :3, :3])
    )
    if (bad := np.abs(sigma - 1.0) > _SCALE_TOL).any():
        frame, joint = np.argwhere(bad.any(-1))[0]
        raise RetargetError(
            f"bone '{names[joint]}' is scaled in frame {frame} of the clip's frames; "
            "star-retarget takes rotations and the root's path only"
        )
    k = BLENDER_TO_Y_UP
    rotation = k @ delta @ k.T  # (T, J, 3, 3) world deltas, Y up
    heads = frames_world[..., :3, 3] @ k.T * CM_PER_METRE  # (T, J, 3)
    rest_heads = rest_world[:, :3, 3] @ k.T * CM_PER_METRE  # (J, 3)
    parent_idx = np.array([max(p, 0) for p in parents])
    offsets = rest_heads - np.where(np.array(parents)[:, None] >= 0, rest_heads[parent_idx], 0.0)
    parent_rotation = rotation[:, parent_idx]
    local = np.swapaxes(parent_rotation, -1, -2) @ rotation
    local[:, 0] = rotation[:, 0]
    relative = np.einsum(
        "tjki,tjk->tji", parent_rotation, heads - heads[:, parent_idx]
    )  # R_parent^T (head - parent head): the joint in its parent's frame
    joint_positions = {}
    for j in range(1, len(names)):
        mean = relative[:, j].mean(axis=0)
        if np.abs(relative[:, j] - mean).max() > _TRANSLATION_TOL_CM:
            joint_positions[j] = relative[:, j]  # it translates: star-retarget decides
        elif np.abs(mean - offsets[j]).max() > _TRANSLATION_TOL_CM:
            offsets[j] = mean  # held away from its rest place all clip long
    return BvhRig(
        names=["_".join(name.split()) for name in names],
        parents=list(parents),
        offsets_cm=offsets,
        local_rotations=local,
        root_positions_cm=heads[:, 0],
        joint_positions_cm=joint_positions,
        fps=fps,
    )


def target_pose(
    glb_rest_world: np.ndarray,
    glb_frames_world: np.ndarray,
    object_world: np.ndarray,
    bone_rest: np.ndarray,
) -> np.ndarray:
    """The armature-space pose matrices of a target's bones from its glTF nodes.

    Args:
        glb_rest_world: (J, 4, 4) world matrices of the bones' nodes in the GLB file the
            target was exported to (its rest pose), glTF metres, Y up.
        glb_frames_world: (T, J, 4, 4) their world matrices in each frame of the result.
        object_world: (4, 4) the armature object's world matrix in Blender.
        bone_rest: (J, 4, 4) the bones' rest matrices in armature space (``bone.matrix_local``).
    Returns:
        (T, J, 4, 4) the bones' pose matrices in armature space (``pose_bone.matrix``).
    """
    axes = _axes4()
    delta = glb_frames_world @ np.linalg.inv(glb_rest_world)  # (T, J, 4, 4), Y up
    delta = axes.T @ delta @ axes  # Blender world
    return np.linalg.inv(object_world) @ delta @ object_world @ bone_rest


def bone_basis(pose: np.ndarray, bone_rest: np.ndarray, parents: list[int]) -> np.ndarray:
    """Each bone's pose relative to its rest (``pose_bone.matrix_basis``).

    Blender poses a bone that inherits its parent's rotation and scale, with its location in
    its own rest frame, as P_j = P_p @ (B_p^-1 @ B_j) @ basis_j (root: P_j = B_j @ basis_j).

    Args:
        pose: (T, J, 4, 4) armature-space pose matrices.
        bone_rest: (J, 4, 4) armature-space rest matrices.
        parents: J parent indices, -1 for a root.
    Returns:
        (T, J, 4, 4) basis matrices.
    """
    basis = np.empty_like(pose)
    for j, p in enumerate(parents):
        if p < 0:
            basis[:, j] = np.linalg.inv(bone_rest[j]) @ pose[:, j]
        else:
            rest_local = np.linalg.inv(bone_rest[p]) @ bone_rest[j]
            basis[:, j] = np.linalg.inv(rest_local) @ np.linalg.inv(pose[:, p]) @ pose[:, j]
    return basis


def matrix_to_quat_wxyz(rotations: np.ndarray) -> np.ndarray:
    """Unit quaternions (w, x, y, z) of rotation matrices, continuous along the first axis.

    Args:
        rotations: (T, ..., 3, 3) rotation matrices.
    Returns:
        (T, ..., 4) quaternions; frame t's sign is the one nearer frame t - 1's.
    """
    r = rotations
    # Shepperd: build from the largest of 1 + trace, 1 + 2 r_ii - trace; the others divide by it.
    m00, m11, m22 = r[..., 0, 0], r[..., 1, 1], r[..., 2, 2]
    candidates = np.stack(
        [1 + m00 + m11 + m22, 1 + m00 - m11 - m22, 1 - m00 + m11 - m22, 1 - m00 - m11 + m22], -1
    )
    best = candidates.argmax(-1)
    c = np.maximum(np.take_along_axis(candidates, best[..., None], -1)[..., 0], 1e-300)  # 4 q_k^2
    w = np.stack(
        [c, r[..., 2, 1] - r[..., 1, 2], r[..., 0, 2] - r[..., 2, 0], r[..., 1, 0] - r[..., 0, 1]],
        -1,
    )
    x = np.stack(
        [r[..., 2, 1] - r[..., 1, 2], c, r[..., 0, 1] + r[..., 1, 0], r[..., 0, 2] + r[..., 2, 0]],
        -1,
    )
    y = np.stack(
        [r[..., 0, 2] - r[..., 2, 0], r[..., 0, 1] + r[..., 1, 0], c, r[..., 1, 2] + r[..., 2, 1]],
        -1,
    )
    z = np.stack(
        [r[..., 1, 0] - r[..., 0, 1], r[..., 0, 2] + r[..., 2, 0], r[..., 1, 2] + r[..., 2, 1], c],
        -1,
    )
    q = np.choose(best[..., None], [w, x, y, z])  # 4 q_k q, normalised below
    q /= np.linalg.norm(q, axis=-1, keepdims=True)
    for t in range(1, len(q)):
        q[t] *= np.where((q[t] * q[t - 1]).sum(-1, keepdims=True) < 0, -1.0, 1.0)
    return q


def check_inheritance(
    name: str, inherits_rotation: bool, inherit_scale: str, local_location: bool
) -> None:
    """Refuse a bone that ``bone_basis``'s formula does not describe.

    Raises:
        RetargetError: naming the bone and the setting.
    """
    if not (inherits_rotation and inherit_scale == "FULL" and local_location):
        raise RetargetError(
            f"target bone '{name}' does not inherit its parent's rotation and scale with a "
            "local location (Bone Properties > Relations); the add-on keys plain FK bones"
        )
