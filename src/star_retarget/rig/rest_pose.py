"""Rest-pose alignment: another rig's motion re-expressed on the canonical T-pose.

Our canonical rest is a Mixamo T-pose: identity local rotations stand facing +Z, Y up, arms
along ±X (spec §0). A CMU or Bandai rig's zero pose is something else (CMU: legs spread
21°, arm bone axes along ±X or -Y; Bandai: every bone along its own local X), so its local
rotations cannot be copied onto a Mixamo character. ``align_to_canonical`` maps the rig onto
the 22 joints (``joint_maps.JointMap``) and changes each joint's frame so that identity
means the canonical T-pose while every frame keeps its world bone directions.

Maths, per canonical joint c driven by source joint s. G_s(t) is s's world rotation, Ĝ_c and
p̂ the world rotations and positions of a reference pose with its facing turned to +Z (yaw Y
removed, root at the origin), b̂_c the reference direction of c's bone (c to its main child,
the first canonical child; past zero-length bones down the chain), d_c the T-pose direction
of that bone, and A_c = S_c ⊗ A_parent(c) the rotation that re-poses the reference as the
T-pose, root first: S_c the least rotation taking A_parent(c)·b̂_c to d_c (a leaf: S_c = I):

    G'_c(t) = G_s(t) ⊗ M_c,   M_c = Ĝ_c^-1 ⊗ A_c^-1                      (1)
    offset'_k = A_parent(k) · (p̂_k - p̂_parent(k))                         (2)

So G'_c(t)·offset'_k = G_s(t)·Ĝ_c^-1·(p̂_k - p̂_c): the source's world bone vector at t
whenever joint k hangs rigidly from s. The T-pose (G' = identity) has each bone c along
A_c·b̂_c = d_c; at the reference frame G'_c = Y ⊗ A_c^-1: the reference pose itself, each
bone turned by the least rotation from the T-pose. Local rotations follow from (1),
Q'_c = G'_parent(c)^-1 ⊗ G'_c; the root keeps its world trajectory (cm).

Where a dropped source joint rotates (CMU's lower neck), the canonical chain is rigid
where the source's bends, and the canonical positions below it drift from the source's:
``alignment_position_error_cm`` measures it.
"""

from __future__ import annotations

import logging
import os
from pathlib import Path

import numpy as np
import torch
from torch import Tensor

from ..core import CANONICAL_JOINTS, CANONICAL_PARENTS, Motion, Skeleton
from ..errors import StarInputError
from ..geometry import (
    axis_angle_to_quat,
    forward_kinematics,
    quat_angle,
    quat_between,
    quat_conjugate,
    quat_identity,
    quat_mul,
    quat_rotate,
    rest_positions,
)
from ..geometry.posing import motion_fk
from .canonical import MAX_INTERMEDIATE_ANGLE_RAD, to_canonical
from .joint_maps import JointMap, NameMap, unmapped_joints
from .rig_mapping import RigMapping, map_rig
from .up_axis import to_our_axes

__all__ = [
    "REFERENCE_T_POSE",
    "align_to_canonical",
    "alignment_position_error_cm",
    "canonicalize_motion",
]

# An idealised Mixamo T-pose: only its bone directions are used. The main-chain bones lie
# on the axes, feet forward-down at 41° (the 13 shared characters' mean foot direction is
# (0.05, -0.65, 0.74)). Measured on those 13 skeletons, each bone is within a median 10° of
# this (neck 10°, arms and legs 2-8°) except the clavicles (16°, they rise on Mixamo rigs);
# pass the target's own skeleton as ``t_pose`` to match it exactly.
REFERENCE_T_POSE = Skeleton.canonical(
    np.array([
        (0.0, 95.0, 0.0), (0.0, 10.0, 0.0), (0.0, 11.0, 0.0), (0.0, 13.0, 0.0),
        (0.0, 15.0, 0.0), (0.0, 9.0, 0.0),
        (9.0, -3.0, 0.0), (0.0, -41.0, 0.0), (0.0, -41.0, 0.0), (0.0, -9.0, 10.3),
        (-9.0, -3.0, 0.0), (0.0, -41.0, 0.0), (0.0, -41.0, 0.0), (0.0, -9.0, 10.3),
        (6.0, 12.0, 0.0), (12.0, 0.0, 0.0), (27.0, 0.0, 0.0), (25.0, 0.0, 0.0),
        (-6.0, 12.0, 0.0), (-12.0, 0.0, 0.0), (-27.0, 0.0, 0.0), (-25.0, 0.0, 0.0),
    ])
)  # fmt: skip

log = logging.getLogger(__name__)

# Folding errors below this are float round-off or identity tolerance, not worth a log line.
_STATED_ERROR_CM = 0.01

# A bone shorter than this is zero-length (CMU writes "OFFSET 0 0 0"): its direction is
# taken further down the chain.
_MIN_BONE_CM = 1e-6

_CHILDREN: tuple[tuple[int, ...], ...] = tuple(
    tuple(k for k, p in enumerate(CANONICAL_PARENTS) if p == c)
    for c in range(len(CANONICAL_JOINTS))
)
_UP = (0.0, 1.0, 0.0)


def _canonical_frames(
    global_rotations: Tensor, positions: Tensor, skeleton: Skeleton, joint_map: JointMap
) -> tuple[Tensor, Tensor]:
    """World rotations and positions of the 22 canonical joints from the source's.

    Args:
        global_rotations: (T, J, 4) source world rotations.
        positions: (T, J, 3) source world positions, cm.
        skeleton: the source rig.
        joint_map: a map whose source joints are all in ``skeleton``.
    Returns:
        (T, 22, 4) world rotations and (T, 22, 3) positions; an inserted joint turns with
        its canonical parent and lies on the segment from its parent to its child.
    """
    idx = {c: skeleton.index(s) for c, s in joint_map.joints.items()}
    rotations, points = [], []
    for c, name in enumerate(CANONICAL_JOINTS):
        if name in idx:
            rotations.append(global_rotations[:, idx[name]])
            points.append(positions[:, idx[name]])
        else:
            fraction = joint_map.inserted[name]
            parent = idx[CANONICAL_JOINTS[CANONICAL_PARENTS[c]]]
            child = idx[CANONICAL_JOINTS[_CHILDREN[c][0]]]
            rotations.append(global_rotations[:, parent])
            points.append((1.0 - fraction) * positions[:, parent] + fraction * positions[:, child])
    return torch.stack(rotations, dim=1), torch.stack(points, dim=1)


def _swings(positions: Tensor, t_pose_positions: Tensor) -> Tensor:
    """Per canonical joint, the rotation A_c that re-poses the reference pose as the T-pose.

    Root first, each joint is carried by its parent's A and then turned by the least
    rotation S_c that lays its bone on the T-pose direction: A_c = S_c ⊗ A_parent(c). So a
    chain keeps the twist it had relative to its parent (CMU's zero pose spreads the legs
    21°; turning the thigh in turns the foot with it, as the actor's do).

    Args:
        positions: (22, 3) reference-pose canonical positions, cm.
        t_pose_positions: (22, 3) T-pose canonical positions (any scale).
    Returns:
        (22, 4) rotations A_c; a leaf, or a joint whose whole main chain has zero length,
        takes its parent's (S_c = identity).
    """
    swings: list[Tensor] = []
    for c in range(len(CANONICAL_JOINTS)):
        carried = swings[CANONICAL_PARENTS[c]] if c > 0 else quat_identity(like=positions)
        k = _CHILDREN[c][0] if _CHILDREN[c] else None
        while (
            k is not None and torch.linalg.vector_norm(positions[k] - positions[c]) < _MIN_BONE_CM
        ):
            k = _CHILDREN[k][0] if _CHILDREN[k] else None
        if k is None:
            swings.append(carried)
            continue
        bone = quat_rotate(carried, positions[k] - positions[c])
        swings.append(
            quat_mul(quat_between(bone, t_pose_positions[k] - t_pose_positions[c]), carried)
        )
    return torch.stack(swings)


def _facing_yaw(positions: Tensor) -> Tensor:
    """The yaw Y about +Y that turns +Z to a pose's facing. (22, 3) -> (4,).

    Facing as Decision 2 step 5, across = (LeftArm - RightArm) + (LeftUpLeg - RightUpLeg),
    forward = across × Y; the arms stand in for the shoulders, which coincide on CMU rigs.
    """
    name = CANONICAL_JOINTS.index
    across = (positions[name("LeftArm")] - positions[name("RightArm")]) + (
        positions[name("LeftUpLeg")] - positions[name("RightUpLeg")]
    )
    up = positions.new_tensor(_UP)
    forward = torch.linalg.cross(across, up)
    return axis_angle_to_quat(up, torch.atan2(forward[0], forward[2]))


def _source_frames(motion: Motion, joint_map: JointMap) -> tuple[Tensor, Tensor]:
    """(T, 22, 4) canonical world rotations and (T, 22, 3) positions (cm) of a source clip."""
    skeleton = motion.skeleton
    offsets = torch.tensor(skeleton.offsets_cm * joint_map.cm_per_unit)
    roots = torch.tensor(motion.root_positions_cm * joint_map.cm_per_unit)
    rotations, positions = forward_kinematics(
        torch.tensor(motion.rotations), offsets, skeleton.parents, roots
    )
    return _canonical_frames(rotations, positions, skeleton, joint_map)


def _check_map(motion: Motion, joint_map: JointMap, source: Path) -> None:
    if not joint_map.aligns_rest_pose:
        raise ValueError(f"{joint_map.name} rigs fold by Decision 1: use rig.to_canonical")
    if missing := unmapped_joints(motion.skeleton.joint_names, joint_map):
        raise StarInputError(
            source,
            f"not a {joint_map.name} rig: canonical joints missing: {', '.join(missing)}",
        )


def align_to_canonical(
    motion: Motion,
    joint_map: JointMap,
    source: str | os.PathLike = "<motion>",
    *,
    t_pose: Skeleton | None = None,
    reference: int | str = "map",
    keep_rest_frame: bool = False,
) -> Motion:
    """Map a motion of another rig onto the 22 canonical joints, rest = T-pose.

    Args:
        motion: a clip of the source rig (``io.bvh.read``), in the rig's own units.
        joint_map: the rig's map (``joint_maps.match_joint_map``).
        source: the file it came from, for error messages.
        t_pose: canonical skeleton whose bone directions define the T-pose (e.g. the
            target character's bind skeleton, so that copying rotations onto it keeps the
            source's world bone directions); default ``REFERENCE_T_POSE``.
        reference: the pose aligned onto the T-pose: "map" (the map's
            ``reference_frame``), "zero" (the rig's zero pose) or a frame index (counted
            after a dropped rest frame). A frame is turned to face +Z first.
        keep_rest_frame: keep the synthetic T-pose frame 0 of a map with
            ``has_rest_frame`` (found by its identity root rotation); default: drop it.
    Returns:
        A canonical motion: (T, 22, 4) local rotations, the rig's rest bones re-posed as a
        T-pose in cm (root rest height: feet joints at y >= 0), the source root's world
        trajectory in cm, same fps and name; T is one less when the rest frame is dropped.
    Raises:
        StarInputError: if a source joint of the map is missing from the rig.
        ValueError: for a map that does not align (Mixamo), or a bad ``reference``.
    """
    source = Path(source)
    _check_map(motion, joint_map, source)
    is_rest_frame = np.array_equal(motion.rotations[0, 0], (1.0, 0.0, 0.0, 0.0))
    if joint_map.has_rest_frame and is_rest_frame and motion.num_frames > 1 and not keep_rest_frame:
        motion = motion.slice(1, motion.num_frames)
    rotations, positions = _source_frames(motion, joint_map)  # (T, 22, 4), (T, 22, 3)
    frame = joint_map.reference_frame if reference == "map" else reference
    if frame == "zero" or frame is None:
        zero = Motion(
            motion.skeleton,
            np.broadcast_to((1.0, 0.0, 0.0, 0.0), (1, motion.skeleton.num_joints, 4)),
            motion.skeleton.offsets_cm[None, 0],
            motion.fps,
        )
        ref_rotations, ref_positions = (x[0] for x in _source_frames(zero, joint_map))
        yaw = quat_identity(like=ref_rotations)  # a zero pose faces +Z by convention
    elif isinstance(frame, int) and 0 <= frame < motion.num_frames:
        ref_rotations, ref_positions = rotations[frame], positions[frame]
        yaw = _facing_yaw(ref_positions)
    elif isinstance(frame, int) and frame >= 0 and reference == "map":
        raise StarInputError(
            source,
            f"the joint map's reference_frame {frame} is past the clip's end "
            f"({motion.num_frames} frames)",
        )
    else:
        raise ValueError(f"reference must be 'map', 'zero' or a frame index, got {frame!r}")
    unyaw = quat_conjugate(yaw)
    ref_rotations = quat_mul(unyaw, ref_rotations)  # Ĝ (22, 4)
    ref_positions = quat_rotate(unyaw, ref_positions - ref_positions[0])  # p̂ (22, 3)

    t_pose_positions = torch.tensor((t_pose or REFERENCE_T_POSE).rest_positions_cm)
    swings = _swings(ref_positions, t_pose_positions)  # A (22, 4)
    corrections = quat_mul(quat_conjugate(ref_rotations), quat_conjugate(swings))  # M, Eq. 1
    world = quat_mul(rotations, corrections)  # G' (T, 22, 4)

    parents = list(CANONICAL_PARENTS[1:])
    offsets = torch.zeros_like(ref_positions)
    offsets[1:] = quat_rotate(swings[parents], ref_positions[1:] - ref_positions[parents])  # Eq. 2
    rest = rest_positions(offsets, CANONICAL_PARENTS)
    offsets[0, 1] = -rest[:, 1].min()

    local = world.clone()
    local[:, 1:] = quat_mul(quat_conjugate(world[:, parents]), world[:, 1:])
    return Motion(
        Skeleton.canonical(offsets.numpy()),
        local.numpy(),
        positions[:, 0].numpy(),
        motion.fps,
        motion.name,
    )


def alignment_position_error_cm(motion: Motion, aligned: Motion, joint_map: JointMap) -> np.ndarray:
    """How far each aligned canonical joint lies from its source joint, every frame.

    Args:
        motion: the source clip given to ``align_to_canonical``.
        aligned: its result (without the source's rest frame, if it was dropped).
        joint_map: the map used.
    Returns:
        (T, 22) float64 distances, cm: zero (to rounding) for joints hanging rigidly from
        their driving joints, the drift of a rotating dropped joint elsewhere.
    Raises:
        ValueError: if the frame counts do not match.
    """
    dropped = motion.num_frames - aligned.num_frames  # the rest frame, when dropped
    if dropped not in (0, 1):
        raise ValueError(f"{aligned.num_frames} aligned frames for {motion.num_frames} source")
    _, expected = _source_frames(motion.slice(dropped, motion.num_frames), joint_map)
    _, actual = motion_fk(aligned)
    return torch.linalg.vector_norm(actual - expected, dim=-1).numpy()


def _rotating_folds(motion: Motion, mapping: RigMapping) -> bool:
    """Whether a source joint above a canonical one, and driving none, ever rotates."""
    skeleton = motion.skeleton
    used = {skeleton.index(n) for n in mapping.joint_map.joints.values()}
    above = {a for j in used for a in _ancestors_of(skeleton.parents, j)} - used
    if not above:
        return False
    angles = quat_angle(torch.tensor(motion.rotations[:, sorted(above)]))
    return float(angles.max()) >= MAX_INTERMEDIATE_ANGLE_RAD


def _ancestors_of(parents: tuple[int, ...], joint: int) -> list[int]:
    out = []
    while parents[joint] >= 0:
        joint = parents[joint]
        out.append(joint)
    return out


def canonicalize_motion(
    motion: Motion,
    source: str | os.PathLike = "<motion>",
    *,
    joint_map: NameMap | None = None,
    t_pose: Skeleton | None = None,
    up: str | None = None,
    forward: str | None = None,
) -> Motion:
    """Any humanoid rig's motion on the canonical 22 joints.

    The rig is mapped by ``rig_mapping.map_rig`` (a packaged naming convention, the given
    ``joint_map``, or the automatic mapper). Mixamo rigs fold by Decision 1
    (``to_canonical``, rotating intermediates composed); other rigs are aligned onto the
    T-pose by ``align_to_canonical``. Where the folded joints rotate, the largest distance
    between a canonical joint and its source joint is logged (INFO).

    Args:
        motion: a clip of the file's full rig.
        source: the file it came from, for error messages.
        joint_map: use this naming convention only (``io.read_name_map``).
        t_pose: see ``align_to_canonical``; unused for Mixamo rigs.
        up, forward: the rig's axes ("z", "-y", ...), or None to find them from the
            skeleton (``up_axis.to_our_axes``: a Z-up rig is turned Y up first).
    Raises:
        StarInputError: for a rig that cannot be mapped (the message says what is missing),
            or as ``to_canonical``.
    """
    if motion.skeleton.is_canonical and joint_map is None:
        return motion
    mapping = map_rig(motion.skeleton, source, name_map=joint_map)
    full = mapping.apply(motion)
    try:
        full = to_our_axes(full, mapping.joint_map, up, forward)  # a Z-up rig turned Y up
    except ValueError as err:
        raise StarInputError(source, str(err)) from err
    if mapping.joint_map.aligns_rest_pose:
        canonical = align_to_canonical(full, mapping.joint_map, source, t_pose=t_pose)
    else:
        inverse = {s: c for c, s in mapping.joint_map.joints.items()}
        canonical = to_canonical(full, source, joint_map=inverse)
        if not _rotating_folds(full, mapping):
            return canonical
    error = alignment_position_error_cm(full, canonical, mapping.joint_map)  # (T, 22)
    frame, joint = np.unravel_index(int(np.argmax(error)), error.shape)
    if error[frame, joint] > _STATED_ERROR_CM:
        log.info(
            "%s: rig %s folded onto the canonical joints; joint positions within %.2f cm of"
            " the source's (worst: %s, frame %d)",
            source,
            mapping.how,
            float(error[frame, joint]),
            CANONICAL_JOINTS[joint],
            frame,
        )
    return canonical
