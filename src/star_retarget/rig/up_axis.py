"""A rig's up and forward axes, found from its skeleton or given, and the turn to ours.

Our convention is Y up, facing +Z, the character's left at +X (spec §0). A rig in another
(Z up, as Blender and pybvh's examples write it, legs along -Z) is turned as a whole before it
is mapped: every offset and the root path by the rotation R that takes its up to +Y and its
forward to +Z, every local rotation conjugated (q' = r ⊗ q ⊗ r⁻¹), so the motion is the same
motion seen in our axes and its bone directions are kept.

Found from the skeleton: up is the axis nearest head minus the mean of the feet, over the
clip's frames and in the pose the rig is aligned in (the joint map's reference frame, else
the zero pose); the rig is turned only when both say the same axis, other than +Y. Forward
is the axis (other than up) nearest left × up in that pose, left the left thigh minus the
right one: a Z-up rig facing -Y (Blender's front) then faces +Z. A rig found Y up keeps its
axes (its facing is the alignment's business, ``rest_pose``); ``--up`` and ``--forward``
override both.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import torch

from ..core import Motion
from ..errors import StarError
from ..geometry import forward_kinematics
from ..geometry.quat import matrix_to_quat, quat_conjugate, quat_mul
from .joint_maps import JointMap

__all__ = ["AXES", "axis_vector", "find_axes", "to_our_axes"]

AXES = ("+x", "-x", "+y", "-y", "+z", "-z")
_SAMPLED_FRAMES = 64  # frames posed to find the clip's up: FK of 64 frames is a millisecond


def axis_vector(axis: str) -> np.ndarray:
    """The unit vector of "+x", "-z", ... (a bare "y" is "+y").

    Raises:
        StarError: for anything else.
    """
    name = axis.strip().lower()
    name = name if name[:1] in "+-" else f"+{name}"
    if name not in AXES:
        raise StarError(f"axis {axis!r}: expected one of x, y, z, -x, -y, -z")
    vector = np.zeros(3)
    vector["xyz".index(name[1])] = 1.0 if name[0] == "+" else -1.0
    return vector


def _nearest_axis(vector: np.ndarray, exclude: np.ndarray | None = None) -> np.ndarray:
    v = vector.copy()
    if exclude is not None:
        v[np.abs(exclude) > 0] = 0.0  # forward is orthogonal to up
    k = int(np.argmax(np.abs(v)))
    axis = np.zeros(3)
    axis[k] = np.sign(v[k]) or 1.0
    return axis


def _positions(motion: Motion, frames: np.ndarray) -> np.ndarray:
    """(F, J, 3) world joint positions of some frames (only those are converted: a long
    clip's arrays are not copied)."""
    rotations = torch.tensor(motion.rotations[frames], dtype=torch.float64)
    root = torch.tensor(motion.root_positions_cm[frames], dtype=torch.float64)
    offsets = torch.tensor(motion.skeleton.offsets_cm, dtype=torch.float64)
    _, positions = forward_kinematics(rotations, offsets, motion.skeleton.parents, root)
    return positions.numpy()


def find_axes(motion: Motion, joint_map: JointMap) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A mapped rig's up axis in its motion and in its reference pose, and its left.

    Returns:
        (the unit axis nearest head minus the mean of the feet, over up to
        ``_SAMPLED_FRAMES`` frames of the clip; the same in the pose the rig is aligned in
        (the map's reference frame, else the zero pose); left, the left thigh minus the
        right one in that pose, cm).
    """
    index = {name: j for j, name in enumerate(motion.skeleton.joint_names)}
    head, *feet = (index[joint_map.joints[c]] for c in ("Head", "LeftFoot", "RightFoot"))
    thighs = [index[joint_map.joints[c]] for c in ("LeftUpLeg", "RightUpLeg")]
    frames = np.unique(np.linspace(0, motion.num_frames - 1, _SAMPLED_FRAMES).round().astype(int))
    posed = _positions(motion, frames)  # (F, J, 3)
    heights = posed[:, head] - posed[:, feet].mean(axis=1)  # (F, 3)
    norms = np.linalg.norm(heights, axis=-1, keepdims=True)
    motion_up = _nearest_axis((heights / np.maximum(norms, 1e-9)).mean(axis=0))
    frame = joint_map.reference_frame
    if frame is None or not 0 <= frame < motion.num_frames:
        pose = motion.skeleton.rest_positions_cm
    else:
        pose = _positions(motion, np.array([frame]))[0]
    pose_up = _nearest_axis(pose[head] - pose[feet].mean(axis=0))
    return motion_up, pose_up, pose[thighs[0]] - pose[thighs[1]]


def to_our_axes(
    motion: Motion, joint_map: JointMap, up: str | None = None, forward: str | None = None
) -> Motion:
    """``motion`` turned into Y up, facing +Z (module docstring); unchanged when it is.

    Args:
        motion: a mapped clip of the rig (``RigMapping.apply``).
        joint_map: its map (the reference pose and the anchor joints' names).
        up, forward: the rig's axes ("z", "-y", ...), or None to find them.
    Raises:
        StarError: for a bad axis name, or a forward given along the up axis.
        ValueError: when no forward is given and the thighs give none.
    """
    motion_up, pose_up, left = find_axes(motion, joint_map)
    # Turned only when the clip and its pose agree: a rig whose zero pose lies along +X in a
    # Y-up clip (Bandai's), or a Y-up clip of someone lying down, keeps its axes.
    is_ours = not np.array_equal(motion_up, pose_up) or motion_up[1] == 1.0
    if up is None and forward is None and is_ours:
        return motion  # Y up: the alignment finds its facing
    u = motion_up if up is None else axis_vector(up)
    f = _nearest_axis(np.cross(left, u), exclude=u) if forward is None else axis_vector(forward)
    if float(f @ u) != 0.0 and forward is None:  # the thighs give no left across the up axis
        raise ValueError(
            "cannot find the rig's facing: its thighs are not side by side across its up "
            "axis; give --up and --forward"
        )
    if float(f @ u) != 0.0:
        along = f"--up {up}" if up is not None else "the rig's up axis"
        raise StarError(f"--forward {forward} lies along {along}: give two different axes")
    turn = np.stack([np.cross(u, f), u, f])  # rows: the rig's left, up, forward -> X, Y, Z
    if np.array_equal(turn, np.eye(3)):
        return motion
    r = matrix_to_quat(torch.tensor(turn))  # (4,)
    rotations = torch.tensor(motion.rotations, dtype=torch.float64)  # (T, J, 4) local
    r_all = r.expand_as(rotations)
    turned = quat_mul(quat_mul(r_all, rotations), quat_conjugate(r_all))
    skeleton = dataclasses.replace(motion.skeleton, offsets_cm=motion.skeleton.offsets_cm @ turn.T)
    return dataclasses.replace(
        motion,
        skeleton=skeleton,
        rotations=turned.numpy().astype(motion.rotations.dtype),
        root_positions_cm=motion.root_positions_cm @ turn.T,
    )
