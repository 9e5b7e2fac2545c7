"""Pure torch kinematics: quaternions, forward kinematics, skinning, windows of a clip."""

from .fk import forward_kinematics, joint_vectors, rest_positions
from .nearest import DEFAULT_NN_CHUNK_SIZE, nearest_neighbor, penetration_depth
from .posing import motion_fk, skin_character
from .quat import (
    EULER_ORDERS,
    axis_angle_to_quat,
    euler_to_quat,
    matrix_to_quat,
    quat_angle,
    quat_between,
    quat_conjugate,
    quat_identity,
    quat_inverse,
    quat_make_continuous,
    quat_mul,
    quat_normalize,
    quat_rotate,
    quat_slerp,
    quat_standardize,
    quat_to_euler,
    quat_to_matrix,
    quat_to_rot6d,
    rot6d_to_quat,
)
from .skinning import DEFAULT_CHUNK_SIZE, skin
from .windows import join_windows, random_window_start, window_spans, window_starts

__all__ = [
    "join_windows",
    "random_window_start",
    "window_spans",
    "window_starts",
    "DEFAULT_CHUNK_SIZE",
    "DEFAULT_NN_CHUNK_SIZE",
    "EULER_ORDERS",
    "axis_angle_to_quat",
    "euler_to_quat",
    "forward_kinematics",
    "joint_vectors",
    "rest_positions",
    "matrix_to_quat",
    "motion_fk",
    "nearest_neighbor",
    "penetration_depth",
    "quat_angle",
    "quat_between",
    "quat_conjugate",
    "quat_identity",
    "quat_inverse",
    "quat_make_continuous",
    "quat_mul",
    "quat_normalize",
    "quat_rotate",
    "quat_slerp",
    "quat_standardize",
    "quat_to_euler",
    "quat_to_matrix",
    "quat_to_rot6d",
    "rot6d_to_quat",
    "skin",
    "skin_character",
]
