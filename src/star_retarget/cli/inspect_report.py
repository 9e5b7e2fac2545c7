"""The reports of ``star inspect``: what a motion or character file holds (see inspect_cmd).

Kept apart from the command's parser: the readers import torch, which ``star inspect
--help`` does not need (``inspect_cmd`` imports this module when it runs).
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from .. import io, rig
from ..core import CANONICAL_JOINTS, CANONICAL_PARENTS, Motion, Skeleton
from ..data.self_contacts import motion_self_contacts
from ..errors import StarInputError
from ..metrics.self_contacts import CONTACT_FRACTION, CONTACT_PAIRS
from ..retarget.feet import motion_contacts
from ..retarget.selection import clip_choice
from ..rig.rest_pose import canonicalize_motion
from ..rig.rig_mapping import closest_name_map

__all__ = ["contacts_report", "folder_reports", "inspect_file", "self_contacts_report"]


def _bone_sum_height_cm(mapping: rig.RigMapping) -> float | None:
    """Decision 2's h of the mapped rig's rest skeleton, cm (None with inserted joints)."""
    joint_map = mapping.joint_map
    if joint_map.inserted:
        return None
    idx = [mapping.skeleton.index(joint_map.joints[n]) for n in CANONICAL_JOINTS]
    rest = mapping.skeleton.rest_positions_cm[idx] * joint_map.cm_per_unit
    offsets = rest.copy()
    offsets[1:] -= rest[list(CANONICAL_PARENTS[1:])]
    return Skeleton.canonical(offsets).height_cm


def _added_joints(mapping: rig.RigMapping) -> dict[str, str]:
    """Every canonical joint the rig lacks and the mapping adds, and how: the mapper's own
    (``RigMapping.added``) and those its naming convention inserts (Bandai's Spine)."""
    added = dict(mapping.added)
    for name, fraction in mapping.joint_map.inserted.items():
        parent = CANONICAL_JOINTS[CANONICAL_PARENTS[CANONICAL_JOINTS.index(name)]]
        added[name] = (
            f"inserted at {fraction:g} of the bone from {parent}, by the {mapping.how} convention"
        )
    return added


def _rig_report(skeleton: Skeleton, path: Path, joint_map: rig.NameMap | None) -> dict[str, Any]:
    report: dict[str, Any] = {
        "source_joints": skeleton.num_joints,
        "joint_names": [rig.strip_namespace(n) for n in skeleton.joint_names],
    }
    try:
        mapping = rig.map_rig(skeleton, path, name_map=joint_map)
    except StarInputError as err:
        _, missing = closest_name_map(skeleton)
        report.update(
            joint_map=None,
            mapping={},
            added={},
            unmapped=[],
            missing_canonical=[m for m in missing if m in CANONICAL_JOINTS] or ["?"],
            mapping_error=err.cause,
        )
    else:
        report.update(
            joint_map=mapping.how,
            mapping=mapping.source_joints,
            added=_added_joints(mapping),
            unmapped=list(mapping.unmapped),
            missing_canonical=[],
            mapping_error=None,
            bone_sum_height_cm=_bone_sum_height_cm(mapping),
        )
    report["canonical_joints_mapped"] = len(CANONICAL_JOINTS) - len(report["missing_canonical"])
    report.setdefault("bone_sum_height_cm", None)
    return report


def _clips(path: Path, chosen: Motion) -> list[dict[str, Any]]:
    """Every clip's frames and rate; ``chosen`` (already read) is a one-clip file's clip."""
    names = io.clip_names(path)
    clips = []
    for k, name in enumerate(names):
        try:
            raw = chosen if len(names) == 1 else io.load_motion(path, canonical=False, clip=k)
        except StarInputError as err:
            clips.append({"index": k, "name": name, "error": err.cause})
            continue
        clips.append(
            {"index": k, "name": name, "frames": raw.num_frames, "fps": raw.fps,
             "duration_s": raw.duration_s}
        )  # fmt: skip
    return clips


def _segments(labels: Sequence[bool]) -> list[list[int]]:
    """[start, stop) frame ranges of the runs of True."""
    segments: list[list[int]] = []
    for t, label in enumerate(labels):
        if label and (t == 0 or not labels[t - 1]):
            segments.append([t, t + 1])
        elif label:
            segments[-1][1] = t + 1
    return segments


def contacts_report(
    path: Path, *, clip: int | str | None = None, joint_map: rig.NameMap | None = None
) -> dict[str, Any]:
    """``star inspect --contacts``'s ``contacts`` key: per foot (left, right), ``fraction``,
    ``segments`` ([start, stop) frames) and ``labels`` (one "0"/"1" a frame), of ``clip``
    (``--clip``) read with ``joint_map`` (``--joint-map``).

    Raises:
        StarInputError: if the file is not a motion on a rig that folds onto the canonical joints.
    """
    motion = io.load_motion(path, clip=clip, joint_map=joint_map)
    feet = motion_contacts(motion).foot
    report = {}
    for side, name in enumerate(("left", "right")):
        labels = [bool(x) for x in feet[:, side]]
        report[name] = {
            "fraction": sum(labels) / len(labels),
            "segments": _segments(labels),
            "labels": "".join("1" if x else "0" for x in labels),
        }
    return report


def self_contacts_report(
    path: Path, *, clip: int | str | None = None, joint_map: rig.NameMap | None = None
) -> dict[str, Any]:
    """``star inspect --contacts``'s ``self_contacts`` key: the body measured (a motion file has
    no mesh: the procedural proxy fitted to its skeleton), ``threshold_cm``, and per part pair
    in contact at least once (``metrics.CONTACT_PAIRS``) its ``fraction`` and ``segments``.

    Raises:
        StarInputError: if the file is not a motion on a rig that folds onto the canonical joints.
    """
    motion = io.load_motion(path, clip=clip, joint_map=joint_map)
    threshold_cm = CONTACT_FRACTION * motion.skeleton.height_cm
    touching = motion_self_contacts(motion) <= threshold_cm  # (T, P)
    pairs = {}
    for p, pair in enumerate(CONTACT_PAIRS):
        labels = [bool(x) for x in touching[:, p]]
        if any(labels):
            pairs[pair.name] = {
                "fraction": sum(labels) / len(labels),
                "segments": _segments(labels),
            }
    return {"body": "proxy", "threshold_cm": threshold_cm, "pairs": pairs}


def _motion_part(
    path: Path, args: argparse.Namespace, report: dict[str, Any], raw: Motion | None = None
) -> None:
    """Clips, the chosen clip's frames as loaded, a dropped frame; h from the canonical clip.

    ``raw``: the chosen clip on the file's own rig, when the caller has read it already.
    """
    if raw is None:
        raw = io.load_motion(path, canonical=False, clip=clip_choice(path, args.clip))
    report["clips"] = _clips(path, raw)
    chosen = clip_choice(path, args.clip)
    if chosen is None:
        chosen = io.default_clip(path)  # FBX: the longest take, not the first
    elif isinstance(chosen, int):
        chosen = report["clips"][chosen]["name"]
    report.update(clip=chosen, frames=raw.num_frames, fps=raw.fps, dropped_frames=[])
    if report["mapping_error"] is not None:
        return
    joint_map = None if args.joint_map is None else io.read_name_map(args.joint_map)
    canonical = canonicalize_motion(raw, path, joint_map=joint_map)
    if canonical.num_frames < raw.num_frames:
        report["dropped_frames"] = [
            {"frame": 0, "why": "a synthetic T-pose (exactly identity root rotation)"}
        ]
    report["frames"] = canonical.num_frames
    report["bone_sum_height_cm"] = canonical.skeleton.height_cm


def _report(path: Path, kind: str, args: argparse.Namespace) -> dict[str, Any]:
    joint_map = None if args.joint_map is None else io.read_name_map(args.joint_map)
    report: dict[str, Any] = {"file": str(path), "kind": kind}
    if kind == "character":
        character = io.load_character(path, canonical=False)
        report.update(_rig_report(character.skeleton, path, joint_map))
        heights = character.rest_vertices_cm[:, 1]
        report.update(
            vertices=character.num_vertices,
            mesh_height_cm=float(heights.max() - heights.min()),
            clips=[], clip=None, frames=None, fps=None, dropped_frames=[],
        )  # fmt: skip
        if "motion" in io.file_kinds(path) and io.clip_names(path):
            _motion_part(path, args, report)
        return report
    motion = io.load_motion(path, canonical=False, clip=clip_choice(path, args.clip))
    report.update(_rig_report(motion.skeleton, path, joint_map))
    report.update(vertices=None, mesh_height_cm=None)
    _motion_part(path, args, report, motion)
    return report


def inspect_file(path: Path, args: argparse.Namespace | None = None) -> dict[str, Any]:
    """The report of one file: the keys of ``star inspect --json``.

    Raises:
        StarInputError: if the file cannot be read as any kind its suffix allows (the
            first kind's error).
    """
    args = args or argparse.Namespace(clip=None, joint_map=None)
    errors: list[StarInputError] = []
    for kind in io.file_kinds(path):
        try:
            return _report(path, kind, args)
        except StarInputError as err:
            # An FBX or glTF file may hold a clip and no mesh: try its next kind.
            errors.append(err)
    raise errors[0]


def folder_reports(folder: Path, args: argparse.Namespace) -> list[dict[str, Any]]:
    """``inspect_file``'s report of each motion or character file of ``folder`` (sorted by
    name), or ``{"file", "error"}`` for a file that cannot be read.

    Raises:
        StarInputError: if the folder holds no such file.
    """
    suffixes = tuple({s for kinds in io.supported_suffixes().values() for s in kinds})
    files = sorted(p for p in folder.iterdir() if p.is_file() and p.name.lower().endswith(suffixes))
    if not files:
        raise StarInputError(folder, "no motion or character files in this folder")
    reports = []
    for path in files:
        try:
            reports.append(inspect_file(path, args))
        except StarInputError as err:
            reports.append({"file": str(path), "error": err.cause})
    return reports
