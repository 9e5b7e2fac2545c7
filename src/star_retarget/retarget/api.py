"""``retarget``: one clip from a source onto a target character, as a savable ``Motion``.

The pipeline (Decisions 2 and 12): the source clip is encoded as (Q_A, D_A) on its own
skeleton gamma_A, a method (``methods.METHODS``) turns Q_A into the target's local rotations
Q_B on gamma_B, the root's global motion D_A becomes D_B under a root policy (``root.py``:
scaled by the characters' leg lengths by default, by their heights as in Decision 2 with
``root="height"``), and (Q_B, D_B) are decoded back to the world starting where and how the
source clip starts (first root x/z, facing and floor), so the result overlays the source.
``feet="lock"`` then plants the feet the source plants (``footlock.py``). Any number of frames
goes through in one call: global motion is integrated over the whole clip, and the copy
method is per frame.

Target skeleton gamma_B: the target's canonical bind skeleton (``Character.skeleton``, the
npz ``skeleton`` of a Mixamo character) with its root at (0, y0_B, 0). y0_B follows [C]'s
``floor_diff`` (Decision 5): the target is lifted so that the lowest joint of the
source's first frame, copied onto gamma_B, sits as high above the floor as the source's.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from pathlib import Path

import torch

from .. import io, rig
from ..core import CANONICAL_PARENTS, Character, Motion
from ..data.scoring import PenetrationScorers
from ..errors import StarError, StarInputError
from ..geometry import forward_kinematics
from ..geometry.representation import MotionTensors, decode_motion, encode_motion
from .feet import FootGeometry, motion_contacts
from .footlock import check_feet_mode, foot_lock
from .methods import RetargetMethod, RetargetRequest, build_method
from .root import DEFAULT_ROOT, check_root_policy, root_displacement

__all__ = ["OUTPUT_FORMATS", "output_format", "retarget", "save_result", "target_offsets"]

OUTPUT_FORMATS: tuple[str, ...] = tuple(s[1:] for s in io.supported_suffixes()["output"])
"""What ``save_result`` writes, by file suffix (without the dot): ``io.save``'s registry."""


def _check_character(character: Character, role: str) -> None:
    if not character.skeleton.is_canonical:
        missing = rig.canonical_mapping(character.skeleton, character.name).missing
        detail = f"; canonical joints missing: {', '.join(missing)}" if missing else ""
        raise StarError(
            f"{role} character {character.name!r} is not on the canonical 22-joint skeleton{detail}"
        )


def target_offsets(source: MotionTensors, target: Character) -> torch.Tensor:
    """gamma_B: the target's rest offsets with the root at (0, y0_B, 0), cm.

    y0_B = min_j y of the source's frame-0 local positions − min_j y of the target's frame-0
    pose with Q_A and the root at height 0 ([C]'s floor_diff, Decision 5), so the target's
    lowest joint starts as high above the floor as the source's.

    Args:
        source: the source clip's representation (``encode_motion``).
        target: a canonical character.
    Returns:
        (22, 3) float64 offsets, cm.
    """
    offsets = torch.tensor(target.skeleton.offsets_cm, dtype=torch.float64)
    offsets[0] = 0.0
    _, posed = forward_kinematics(source.rotations[0], offsets, CANONICAL_PARENTS)  # (22, 3)
    offsets[0, 1] = source.local_positions[0, :, 1].min() - posed[:, 1].min()
    return offsets


def retarget(
    motion: Motion,
    source: Character | None,
    target: Character,
    method: str | RetargetMethod = "copy",
    checkpoint: str | os.PathLike | None = None,
    options: Mapping[str, object] | None = None,
    root: str = DEFAULT_ROOT,
    feet: str | None = None,
    scorers: PenetrationScorers | None = None,
) -> Motion:
    """Retarget a clip onto a target character.

    Args:
        motion: the source clip, T >= 1 frames of any length; a full rig is folded onto the
            canonical 22 joints first (Decision 1). Rotations (T, J, 4) local (w, x, y, z),
            root positions (T, 3) world cm.
        source: the source's skinned character (its mesh feeds shape-aware methods), or None
            for a mesh-less rig (Decision 6: zero source shape encoding).
        target: the target character, on the canonical skeleton.
        method: a name in ``METHODS`` ("copy": Q_B = Q_A, "optimize", "star",
            "star_optimize", ...), built here with ``checkpoint`` and ``options``; or a method
            already built by ``build_method`` (to retarget many clips with one build).
        checkpoint: a trained model file for the methods that use one.
        options: method settings, e.g. ``{"lambda_lp": 30, "steps": 60}`` for "optimize"
            (``OptimizeConfig``'s fields); strings are converted to the field's type.
        root: the root-motion policy (``root.ROOT_POLICIES``): "legs" (default: the root
            path scaled by the leg-length ratio), "height" (Decision 2, the paper's rule),
            "in_place" (no horizontal root motion) or "source" (unscaled).
        feet: None, or "lock": pin the feet the source plants and keep them on or above the
            floor, after the method (``footlock.foot_lock``).
        scorers: Pen scorers for the method's guard to use (``RetargetRequest.scorers``),
            e.g. memo scorers that the caller then scores the result with.
    Returns:
        The retargeted clip on ``target.skeleton``: rotations (T, 22, 4) local, joint 0's
        in world; root positions (T, 3) world cm; the source's fps and name. Save it with
        ``save_result`` (or ``io.save_motion`` for BVH).
    Raises:
        StarInputError: if the motion's rig lacks a canonical joint (the message lists them)
            or an intermediate joint rotates.
        StarError: for an unknown method, root policy or feet mode, a non-canonical
            character, or a method that cannot run (e.g. "star" without a checkpoint).
    """
    check_root_policy(root)
    check_feet_mode(feet)
    motion = rig.to_canonical(motion, motion.name or "<motion>")
    _check_character(target, "target")
    if source is not None:
        _check_character(source, "source")
    run = build_method(method, checkpoint, options) if isinstance(method, str) else method
    clip = encode_motion(motion)
    offsets = target_offsets(clip, target)
    rotations = run(RetargetRequest(clip, source, target, offsets, scorers))
    displacement = root_displacement(clip.displacement, root, clip.offsets, offsets)
    result = decode_motion(
        clip,
        target.skeleton,
        motion.fps,
        motion.name,
        rotations=rotations,
        displacement=displacement,
        root_height_cm=float(offsets[0, 1]),
    )
    if feet is None:
        return result
    locked, root_positions = foot_lock(
        torch.tensor(result.rotations),
        torch.tensor(result.root_positions_cm),
        torch.tensor(target.skeleton.offsets_cm),
        FootGeometry.of(target),
        motion_contacts(motion),
        motion.fps,
    )
    return Motion(target.skeleton, locked.numpy(), root_positions.numpy(), motion.fps, motion.name)


def output_format(path: str | os.PathLike) -> str:
    """The entry of ``OUTPUT_FORMATS`` that ``path`` ends with (".bvh.gz" before ".bvh").

    Raises:
        StarInputError: if the suffix is none of them.
    """
    name = Path(path).name.lower()
    for fmt in sorted(OUTPUT_FORMATS, key=len, reverse=True):
        if name.endswith(f".{fmt}"):
            return fmt
    expected = ", ".join(f".{fmt}" for fmt in OUTPUT_FORMATS)
    raise StarInputError(
        path,
        f"unsupported output type; name a file ending in {expected}"
        " (a folder is the output of a folder of motions)",
    )


def save_result(
    motion: Motion,
    target: Character,
    path: str | os.PathLike,
    *,
    source_rig_motion: Motion | None = None,
) -> Path:
    """Write a retargeted clip atomically; the format follows the suffix.

    ``.bvh`` / ``.bvh.gz``: the skeleton and motion; ``.glb``: the target's skinned mesh
    animated by the motion (``io.save``'s writer registry). A target read from a GLB file is
    written onto its own full rig, its non-canonical joints at rest or from
    ``source_rig_motion`` (``io.save``).

    Args:
        motion: a clip on ``target.skeleton`` (what ``retarget`` returns).
        target: the character the clip was retargeted to.
        path: the output file; its folder is created.
        source_rig_motion: the source clip on its full rig (same frames), for the rig's
            fingers and other non-canonical joints; only meaningful for a source whose
            identity rest is its bind T-pose (a Mixamo rig).
    Returns:
        ``path`` as a ``Path``.
    Raises:
        StarInputError: for a suffix not in ``OUTPUT_FORMATS``.
    """
    return io.save(motion, path, target, source_rig_motion=source_rig_motion)
