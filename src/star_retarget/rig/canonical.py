"""Mapping any Mixamo-like rig onto the 22 canonical joints, and back (Decision 1).

A source rig's joints are matched to ``core.CANONICAL_JOINTS`` by name after namespace
stripping (``mixamorig:Hips`` -> ``Hips``), or through an explicit ``joint_map`` (for rigs
with other names, e.g. CMU or Bandai). Joints that are not canonical are dropped:

- a dropped joint *between* two canonical joints (SAN's ``*_split``, Aj's ``Pelvis``) is an
  intermediate. Decision 1: the kept child's offset becomes rest position(child) - rest
  position(nearest kept ancestor), and its local rotation the product of the intermediates'
  local rotations ⊗ its own. Every kept joint keeps its world rotation; positions are exact
  when the intermediates do not rotate. A rotating intermediate (a fourth spine joint, a
  second neck joint) moves the kept joints below it from the source's positions, by
  about its angle times the bones below it (``rest_pose.alignment_position_error_cm``).
- a dropped joint below the canonical tree (fingers, ``HeadTop_End``, eyes) is simply dropped.

The inverse, ``from_canonical``, puts a canonical motion onto a full rig: non-canonical
joints at rest (identity), canonical joints with their canonical local rotations, which
keeps every canonical world rotation exact because the intermediates are identity.
"""

from __future__ import annotations

import logging
import os
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from ..core import CANONICAL_JOINTS, CANONICAL_PARENTS, Motion, Skeleton
from ..errors import StarInputError
from ..geometry import quat_angle, quat_mul

__all__ = [
    "MAX_INTERMEDIATE_ANGLE_RAD",
    "CanonicalMapping",
    "canonical_mapping",
    "fold_skeleton",
    "from_canonical",
    "strip_namespace",
    "to_canonical",
]

log = logging.getLogger(__name__)

# Decision 1: folded intermediates are exact when identity. The shared rigs' Pelvis and *_split
# joints are identity to |q_xyz| <= 4.4e-8 (spec §1); rotating ones (other rigs' extra spine
# joints) are composed into their kept child and the positions below drift (issue 15).
MAX_INTERMEDIATE_ANGLE_RAD = 1e-3


def strip_namespace(name: str) -> str:
    """The joint name without exporter namespaces: everything up to the last ':' goes."""
    return name.rsplit(":", 1)[-1]


@dataclass(frozen=True)
class CanonicalMapping:
    """Where each canonical joint sits in a source skeleton.

    Attributes:
        source_idx: canonical name -> index of its joint in the source skeleton, for the
            canonical joints found (in canonical order).
        missing: canonical names with no source joint, in canonical order.
        intermediates: for each found non-root canonical joint, the source indices of the
            dropped joints between it and its canonical parent, top-down (often empty).
    """

    source_idx: dict[str, int]
    missing: tuple[str, ...]
    intermediates: dict[str, tuple[int, ...]]

    @property
    def is_complete(self) -> bool:
        return not self.missing


def _canonical_names(
    skeleton: Skeleton, joint_map: Mapping[str, str] | None, source: Path
) -> dict[str, int]:
    """Canonical name -> source index; a canonical name claimed twice is an error."""
    found: dict[str, int] = {}
    canonical = set(CANONICAL_JOINTS)
    for j, raw_name in enumerate(skeleton.joint_names):
        name = strip_namespace(raw_name)
        target = name if joint_map is None else joint_map.get(name)
        if target is None or target not in canonical:
            continue
        if target in found:
            other = skeleton.joint_names[found[target]]
            raise StarInputError(
                source, f"joints {other!r} and {raw_name!r} both map to canonical {target}"
            )
        found[target] = j
    return found


def canonical_mapping(
    skeleton: Skeleton,
    source: str | os.PathLike = "<skeleton>",
    *,
    joint_map: Mapping[str, str] | None = None,
) -> CanonicalMapping:
    """Match a source skeleton's joints to the canonical 22 and check the tree.

    Missing joints are reported in ``missing``, not raised, so diagnostics (``star inspect``)
    can list them; a tree that contradicts the canonical one is always an error.

    Args:
        skeleton: the source rig, any number of joints.
        source: the file it came from, for error messages.
        joint_map: source joint name (namespace stripped) -> canonical name; joints not in
            it are not canonical. Default: every joint whose stripped name is canonical maps
            to itself (Decision 1, exact name equality).
    Returns:
        The mapping.
    Raises:
        StarInputError: if two joints claim one canonical name, the root is not the joint
            mapped to Hips, or a canonical joint's nearest canonical ancestor is not its
            canonical parent.
    """
    source = Path(source)
    found = _canonical_names(skeleton, joint_map, source)
    missing = tuple(name for name in CANONICAL_JOINTS if name not in found)
    if "Hips" in found and found["Hips"] != 0:
        raise StarInputError(
            source,
            f"root joint is {skeleton.joint_names[0]!r}; the joint mapped to Hips must be the root",
        )
    by_index = {j: name for name, j in found.items()}
    intermediates: dict[str, tuple[int, ...]] = {}
    for c, name in enumerate(CANONICAL_JOINTS):
        if c == 0 or name not in found:
            continue
        dropped: list[int] = []
        ancestor = skeleton.parents[found[name]]
        while ancestor >= 0 and ancestor not in by_index:
            dropped.append(ancestor)
            ancestor = skeleton.parents[ancestor]
        expected = CANONICAL_JOINTS[CANONICAL_PARENTS[c]]
        actual = by_index.get(ancestor)
        # A missing canonical parent is reported through `missing`, not as a tree error.
        if actual != expected and expected in found:
            raise StarInputError(
                source,
                f"joint {skeleton.joint_names[found[name]]!r}: nearest canonical ancestor is "
                f"{actual}, expected {expected}",
            )
        intermediates[name] = tuple(reversed(dropped))
    ordered = {name: found[name] for name in CANONICAL_JOINTS if name in found}
    return CanonicalMapping(ordered, missing, intermediates)


def _complete_mapping(
    skeleton: Skeleton, source: Path, joint_map: Mapping[str, str] | None
) -> CanonicalMapping:
    mapping = canonical_mapping(skeleton, source, joint_map=joint_map)
    if mapping.missing:
        raise StarInputError(source, f"canonical joints missing: {', '.join(mapping.missing)}")
    return mapping


def fold_skeleton(
    skeleton: Skeleton,
    source: str | os.PathLike = "<skeleton>",
    *,
    joint_map: Mapping[str, str] | None = None,
) -> Skeleton:
    """The canonical 22-joint rest skeleton of a source rig (Decision 1 offsets).

    Each canonical joint's offset is its rest position minus its canonical parent's rest
    position, so every canonical joint keeps its rest world position; row 0 is the root's.

    Raises:
        StarInputError: as ``canonical_mapping``, and if a canonical joint is missing.
    """
    source = Path(source)
    mapping = _complete_mapping(skeleton, source, joint_map)
    return _folded_skeleton(skeleton, mapping)


def _folded_skeleton(skeleton: Skeleton, mapping: CanonicalMapping) -> Skeleton:
    idx = list(mapping.source_idx.values())  # canonical order
    rest = skeleton.rest_positions_cm[idx]  # (22, 3) world
    offsets = rest.copy()
    offsets[1:] -= rest[list(CANONICAL_PARENTS[1:])]
    return Skeleton.canonical(offsets)


def to_canonical(
    motion: Motion,
    source: str | os.PathLike = "<motion>",
    *,
    joint_map: Mapping[str, str] | None = None,
) -> Motion:
    """Fold a motion of any Mixamo-like rig onto the canonical 22 joints (Decision 1).

    Every canonical joint keeps its world rotation in every frame; its world position is
    exact where the folded intermediates do not rotate. A motion already canonical comes
    back as is.

    Args:
        motion: a clip of the source rig; rotations (T, J, 4) local.
        source: the file it came from, for error messages.
        joint_map: see ``canonical_mapping``.
    Returns:
        The (T, 22, 4) motion of ``fold_skeleton(motion.skeleton)``, same root trajectory,
        fps and name.
    Raises:
        StarInputError: if a canonical joint is missing ("canonical joints missing: ...")
            or the tree contradicts the canonical one.
    """
    if motion.skeleton.is_canonical and joint_map is None:
        return motion
    source = Path(source)
    skeleton = motion.skeleton
    mapping = _complete_mapping(skeleton, source, joint_map)
    rotations = motion.rotations  # (T, J, 4) float64; only the joints used are copied
    folded = []
    for name, j in mapping.source_idx.items():
        q = torch.from_numpy(rotations[:, j].copy())
        dropped = mapping.intermediates.get(name, ())
        if dropped:
            chain = torch.from_numpy(rotations[:, list(dropped)])  # (T, D, 4), a copy
            worst = float(quat_angle(chain).max())
            if worst >= MAX_INTERMEDIATE_ANGLE_RAD:
                names = ", ".join(skeleton.joint_names[d] for d in dropped)
                log.debug(
                    "%s: %s rotate (up to %.3g rad); composed into %s", source, names, worst, name
                )
            product = chain[:, 0]
            for k in range(1, len(dropped)):
                product = quat_mul(product, chain[:, k])
            q = quat_mul(product, q)
        folded.append(q)
    return Motion(
        _folded_skeleton(skeleton, mapping),
        torch.stack(folded, dim=1).numpy(),
        motion.root_positions_cm,
        motion.fps,
        motion.name,
    )


def from_canonical(
    motion: Motion,
    rig: Skeleton,
    source: str | os.PathLike = "<rig>",
    *,
    joint_map: Mapping[str, str] | None = None,
    others: Motion | None = None,
) -> Motion:
    """Put a canonical motion onto a full rig, the rig's other joints at rest or from ``others``.

    Each canonical joint of the rig gets the motion's local rotation; every other joint
    gets identity, or the local rotation of the joint of the same (namespace-stripped) name
    in ``others`` (fingers from a source rig that has them). Where the intermediates are
    identity, each canonical joint's world rotation equals the motion's exactly; world
    positions equal the motion's when the motion's skeleton is ``fold_skeleton(rig)`` (the
    rig's own offsets are used).

    Args:
        motion: a canonical 22-joint motion.
        rig: the target rig, which must contain all 22 canonical joints.
        source: where the rig came from, for error messages.
        joint_map: see ``canonical_mapping``.
        others: a clip of the same frames on another full rig whose identity rest is its
            bind T-pose (a Mixamo-like source), e.g. the source clip before folding.
    Returns:
        A (T, rig.num_joints, 4) motion of ``rig`` with the same root trajectory.
    Raises:
        ValueError: if ``motion`` is not canonical, or ``others`` has another frame count.
        StarInputError: if the rig lacks a canonical joint or contradicts the canonical tree.
    """
    if not motion.skeleton.is_canonical:
        raise ValueError("from_canonical needs a canonical 22-joint motion")
    mapping = _complete_mapping(rig, Path(source), joint_map)
    rotations = np.zeros((motion.num_frames, rig.num_joints, 4))
    rotations[..., 0] = 1.0
    if others is not None:
        if others.num_frames != motion.num_frames:
            raise ValueError(f"others has {others.num_frames} frames, motion {motion.num_frames}")
        index = {strip_namespace(n): j for j, n in enumerate(others.skeleton.joint_names)}
        for j, name in enumerate(rig.joint_names):
            if (k := index.get(strip_namespace(name))) is not None:
                rotations[:, j] = others.rotations[:, k]
    rotations[:, list(mapping.source_idx.values())] = motion.rotations
    return Motion(rig, rotations, motion.root_positions_cm, motion.fps, motion.name)
