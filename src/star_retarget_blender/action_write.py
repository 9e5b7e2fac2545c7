"""A new action on an armature from its bones' basis matrices in every frame.

Each bone gets location, rotation (in the pose bone's own rotation mode) and scale curves,
one key a frame with linear interpolation, as the glTF result samples it. Blender 4.4 made
actions slotted; ``fcurve_ensure_for_datablock`` exists from there on, ``Action.fcurves`` up
to 4.5, so the curves are made through whichever this Blender has.
"""

import bpy
import numpy as np
from mathutils import Euler, Matrix

from .pose_math import matrix_to_quat_wxyz

__all__ = ["write_action"]

_LINEAR = bpy.types.Keyframe.bl_rna.properties["interpolation"].enum_items["LINEAR"].value


def _new_fcurve(action, obj, data_path: str, index: int, group: str):
    if hasattr(action, "fcurve_ensure_for_datablock"):  # Blender 4.4+: slotted actions
        return action.fcurve_ensure_for_datablock(obj, data_path, index=index, group_name=group)
    return action.fcurves.new(data_path, index=index, action_group=group)


def _key(fcurve, frames: np.ndarray, values: np.ndarray) -> None:
    points = fcurve.keyframe_points
    points.add(len(frames))
    points.foreach_set("co", np.stack([frames, values], axis=1).ravel())
    points.foreach_set("interpolation", np.full(len(frames), _LINEAR, dtype=np.int32))
    fcurve.update()


def _rotation_channels(mode: str, rotations: np.ndarray) -> tuple[str, np.ndarray]:
    """The pose-bone property and (T, k) values of (T, 3, 3) rotations in ``mode``."""
    quaternions = matrix_to_quat_wxyz(rotations)  # (T, 4), sign-continuous
    if mode == "QUATERNION":
        return "rotation_quaternion", quaternions
    if mode == "AXIS_ANGLE":
        w = np.clip(quaternions[:, 0], -1.0, 1.0)
        axis = quaternions[:, 1:] / np.maximum(np.sqrt(1.0 - w * w), 1e-12)[:, None]
        axis[np.sqrt(1.0 - w * w) < 1e-12] = (0.0, 1.0, 0.0)  # no rotation: any axis
        return "rotation_axis_angle", np.concatenate([2.0 * np.arccos(w)[:, None], axis], 1)
    eulers, previous = [], Euler((0.0, 0.0, 0.0), mode)
    for rotation in rotations:
        previous = Matrix(rotation.tolist()).to_euler(mode, previous)  # no 360° jumps
        eulers.append(tuple(previous))
    return "rotation_euler", np.array(eulers)


def write_action(
    obj: bpy.types.Object,
    name: str,
    bone_names: list[str],
    first_frame: int,
    basis: np.ndarray,
) -> bpy.types.Action:
    """Make a new action on ``obj`` and make it its active action.

    Args:
        obj: the armature object.
        name: the action's name (Blender adds .001 and so on when it is taken).
        bone_names: J bone names.
        first_frame: the scene frame of the first key.
        basis: (T, J, 4, 4) each bone's ``matrix_basis`` in each frame.
    Returns:
        The action, with a fake user so that it is kept when another action plays.
    """
    action = bpy.data.actions.new(name)
    action.use_fake_user = True
    if obj.animation_data is None:
        obj.animation_data_create()
    obj.animation_data.action = action  # first: from 4.4 this gives the action its slot
    frames = first_frame + np.arange(len(basis), dtype=np.float64)
    scale = np.linalg.norm(basis[..., :3, :3], axis=-2)  # (T, J, 3) column norms
    rotations = basis[..., :3, :3] / scale[..., None, :]
    for j, bone in enumerate(bone_names):
        mode = obj.pose.bones[bone].rotation_mode
        rotation_path, rotation = _rotation_channels(mode, rotations[:, j])
        prefix = f'pose.bones["{bpy.utils.escape_identifier(bone)}"]'
        channels = (
            ("location", basis[:, j, :3, 3]),
            (rotation_path, rotation),
            ("scale", scale[:, j]),
        )
        for path, values in channels:
            for index in range(values.shape[1]):
                fcurve = _new_fcurve(action, obj, f"{prefix}.{path}", index, bone)
                _key(fcurve, frames, values[:, index])
    return action
