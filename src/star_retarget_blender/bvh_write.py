"""A BVH file of a posed rig, in star-retarget's convention: centimetres, Y up.

Plain numpy, no bpy. Every joint's rotation channels are ``Xrotation Yrotation Zrotation``:
the local rotation is R = Rx(a) @ Ry(b) @ Rz(c) (intrinsic X, then Y, then Z, as Mixamo's
files write them), in degrees. The root has position channels; another joint has them only
when it translates, else its OFFSET places it. Identity rotations are the rest pose.
"""

import os
from dataclasses import dataclass

import numpy as np

from .errors import RetargetError

__all__ = ["BvhRig", "matrix_to_euler_xyz", "write_bvh"]

# Below this, cos(b) is a gimbal lock: a and c turn about one axis, so c is set to 0.
_GIMBAL_COS = 1e-9


@dataclass(frozen=True, eq=False)
class BvhRig:
    """A rig and its motion, ready to write.

    Attributes:
        names: J joint names, parents before children.
        parents: J parent indices, -1 for the one root.
        offsets_cm: (J, 3) rest offset of each joint from its parent (the root: its rest
            position), cm.
        local_rotations: (T, J, 3, 3) local rotation matrices (parent frame), identity = rest.
        root_positions_cm: (T, 3) the root's position in every frame, cm.
        joint_positions_cm: joint index -> (T, 3) its position in its parent's frame, cm, for
            the non-root joints that translate.
        fps: frames per second.
    """

    names: list[str]
    parents: list[int]
    offsets_cm: np.ndarray
    local_rotations: np.ndarray
    root_positions_cm: np.ndarray
    joint_positions_cm: dict[int, np.ndarray]
    fps: float


def matrix_to_euler_xyz(rotations: np.ndarray) -> np.ndarray:
    """Angles (a, b, c) with R = Rx(a) @ Ry(b) @ Rz(c).

    Args:
        rotations: (..., 3, 3) rotation matrices.
    Returns:
        (..., 3) angles in radians; b in [-pi/2, pi/2], c = 0 at a gimbal lock.
    """
    r = rotations
    cos_b = np.hypot(r[..., 0, 0], r[..., 0, 1])
    b = np.arctan2(r[..., 0, 2], cos_b)  # atan2, not asin: exact near b = ±90°
    locked = cos_b < _GIMBAL_COS
    a = np.where(
        locked, np.arctan2(r[..., 2, 1], r[..., 1, 1]), np.arctan2(-r[..., 1, 2], r[..., 2, 2])
    )
    c = np.where(locked, 0.0, np.arctan2(-r[..., 0, 1], r[..., 0, 0]))
    return np.stack([a, b, c], axis=-1)


def _hierarchy(rig: BvhRig) -> tuple[list[str], list[int]]:
    """The HIERARCHY lines, and the joints in the order they list them (depth first)."""
    children: dict[int, list[int]] = {j: [] for j in range(len(rig.names))}
    for j, p in enumerate(rig.parents):
        if p >= 0:
            children[p].append(j)
    lines, order = ["HIERARCHY"], []

    def joint(j: int, depth: int) -> None:
        order.append(j)
        pad = "\t" * depth
        lines.append(f"{pad}{'ROOT' if depth == 0 else 'JOINT'} {rig.names[j]}")
        lines.append(f"{pad}{{")
        lines.append(f"{pad}\tOFFSET {' '.join(f'{v:.6f}' for v in rig.offsets_cm[j])}")
        position = j == 0 or j in rig.joint_positions_cm
        channels = "Xposition Yposition Zposition " if position else ""
        count = 6 if position else 3
        lines.append(f"{pad}\tCHANNELS {count} {channels}Xrotation Yrotation Zrotation")
        for child in children[j]:
            joint(child, depth + 1)
        if not children[j]:
            # Nothing tells where a leaf ends; a stub of half its offset, as star writes.
            stub = rig.offsets_cm[j] * 0.5 if np.any(rig.offsets_cm[j]) else (0.0, 1.0, 0.0)
            lines.extend([f"{pad}\tEnd Site", f"{pad}\t{{"])
            lines.append(f"{pad}\t\tOFFSET {' '.join(f'{v:.6f}' for v in stub)}")
            lines.append(f"{pad}\t}}")
        lines.append(f"{pad}}}")

    joint(0, 0)
    return lines, order


def write_bvh(rig: BvhRig, path: str | os.PathLike) -> None:
    """Write ``rig`` as a BVH file.

    Raises:
        RetargetError: if the rig is not one tree rooted at joint 0 with parents first, or
            the file cannot be written.
    """
    parents = rig.parents
    if parents[0] != -1 or any(not 0 <= p < j for j, p in enumerate(parents) if j > 0):
        raise RetargetError("the rig must be one tree, joint 0 its root, parents first")
    lines, order = _hierarchy(rig)
    angles_deg = np.degrees(matrix_to_euler_xyz(rig.local_rotations))  # (T, J, 3)
    columns = []
    for j in order:
        if j == 0:
            columns.append(rig.root_positions_cm)
        elif j in rig.joint_positions_cm:
            columns.append(rig.joint_positions_cm[j])
        columns.append(angles_deg[:, j])
    values = np.concatenate(columns, axis=1)
    lines += ["MOTION", f"Frames: {len(values)}", f"Frame Time: {1.0 / rig.fps:.10g}"]
    lines += [" ".join(f"{v:.6f}" for v in row) for row in values]
    try:
        with open(path, "w", encoding="utf-8", newline="\n") as stream:
            stream.write("\n".join(lines) + "\n")
    except OSError as err:
        raise RetargetError(f"{path}: cannot write: {err.strerror or err}") from err
