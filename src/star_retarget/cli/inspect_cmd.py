"""``star inspect PATH [--json] [--strict] [--contacts]``: what a motion or character file holds.

A diagnostic: missing canonical joints are reported (``missing_canonical``), with exit
status 0, in both output modes, unless ``--strict`` is given; every loader that needs the
full mapping (``io.load_motion``, retargeting) fails instead. A file that cannot be read
at all is an error (exit 1). The rig is matched against every known joint map
(``io.joint_maps``: Mixamo, CMU, Bandai); the missing joints are those of the closest map.
A format holding both (FBX, glTF) is reported as a character when it has a skinned mesh,
else as a motion. ``--contacts`` adds a motion's foot contacts (``retarget.feet``): per foot,
the share of frames in contact, the contacts as [start, stop) frame ranges and, in JSON, one
label a frame ("1" in contact).
"""

from __future__ import annotations

import argparse
import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from .. import io
from ..errors import StarInputError
from ..io.joint_maps import JOINT_MAPS, unmapped_joints
from ..io.rest_pose import canonicalize_motion
from ..retarget.feet import motion_contacts

__all__ = ["inspect_file", "register", "run"]


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "inspect", help="describe a motion or character file", description=__doc__
    )
    parser.add_argument("path", type=Path, help="a motion or character file (.bvh, .npz, ...)")
    parser.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    parser.add_argument(
        "--strict", action="store_true", help="fail (exit 1) if a canonical joint is missing"
    )
    parser.add_argument(
        "--contacts", action="store_true", help="a motion's foot contacts, frame by frame"
    )
    parser.set_defaults(run=run)


def _missing_canonical(joint_names: Sequence[str]) -> tuple[str, ...]:
    """The canonical joints the closest known joint map cannot find (empty: it fits)."""
    names = [io.strip_namespace(name) for name in joint_names]
    return min((unmapped_joints(names, joint_map) for joint_map in JOINT_MAPS), key=len)


def _character_report(path: Path) -> dict[str, Any]:
    character = io.load_character(path)
    missing = _missing_canonical(character.skeleton.joint_names)
    return {
        "kind": "character",
        "source_joints": character.skeleton.num_joints,
        "canonical_joints_mapped": 22 - len(missing),
        "missing_canonical": list(missing),
        "frames": None,
        "fps": None,
        "height_cm": character.height_cm if character.skeleton.is_canonical else None,
        "vertices": character.num_vertices,
    }


def _motion_report(path: Path) -> dict[str, Any]:
    motion = io.load_motion(path, canonical=False)
    missing = _missing_canonical(motion.skeleton.joint_names)
    # Decision 2 height is defined on the canonical skeleton; building it also checks the
    # folding (an intermediate joint that rotates is an error, as for any loader).
    canonical = None if missing else canonicalize_motion(motion, path)
    return {
        "kind": "motion",
        "source_joints": motion.skeleton.num_joints,
        "canonical_joints_mapped": 22 - len(missing),
        "missing_canonical": list(missing),
        "frames": motion.num_frames,
        "fps": motion.fps,
        "height_cm": None if canonical is None else canonical.skeleton.height_cm,
        "vertices": None,
    }


def _segments(labels: Sequence[bool]) -> list[list[int]]:
    """[start, stop) frame ranges of the runs of True."""
    segments: list[list[int]] = []
    for t, label in enumerate(labels):
        if label and (t == 0 or not labels[t - 1]):
            segments.append([t, t + 1])
        elif label:
            segments[-1][1] = t + 1
    return segments


def contacts_report(path: Path) -> dict[str, Any]:
    """``star inspect --contacts``'s ``contacts`` key: per foot (left, right), ``fraction``,
    ``segments`` ([start, stop) frames) and ``labels`` (one "0"/"1" a frame).

    Raises:
        StarInputError: if the file is not a motion on a rig that folds onto the canonical joints.
    """
    motion = io.load_motion(path)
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


def inspect_file(path: Path) -> dict[str, Any]:
    """The report of one file: the keys of ``star inspect --json``.

    Raises:
        StarInputError: if the file cannot be read as any kind its suffix allows (the
            first kind's error).
    """
    errors: list[StarInputError] = []
    for kind in io.file_kinds(path):
        try:
            return _character_report(path) if kind == "character" else _motion_report(path)
        except StarInputError as err:
            # An FBX or glTF file may hold a clip and no mesh: try its next kind.
            errors.append(err)
    raise errors[0]


def run(args: argparse.Namespace) -> int:
    report = inspect_file(args.path)
    if args.strict and report["missing_canonical"]:
        raise StarInputError(
            args.path, f"canonical joints missing: {', '.join(report['missing_canonical'])}"
        )
    if args.contacts:
        if report["kind"] != "motion":
            raise StarInputError(args.path, "a character file has no foot contacts (--contacts)")
        report["contacts"] = contacts_report(args.path)
    if args.json:
        try:  # strict JSON: NaN and Infinity are not JSON, whatever a reader let through
            text = json.dumps(report, allow_nan=False)
        except ValueError as err:
            raise StarInputError(args.path, f"cannot report it as JSON: {err}") from err
        print(text)
        return 0
    rows = [
        ("file", str(args.path)),
        ("kind", report["kind"]),
        ("source joints", str(report["source_joints"])),
        ("canonical mapped", f"{report['canonical_joints_mapped']} / 22"),
        ("missing", ", ".join(report["missing_canonical"]) or "-"),
        ("frames", "-" if report["frames"] is None else str(report["frames"])),
        ("fps", "-" if report["fps"] is None else f"{report['fps']:.4f}"),
        ("height (cm)", "-" if report["height_cm"] is None else f"{report['height_cm']:.2f}"),
        ("vertices", "-" if report["vertices"] is None else str(report["vertices"])),
    ]
    for name, foot in report.get("contacts", {}).items():
        ranges = ", ".join(f"{a}-{b}" for a, b in foot["segments"]) or "none"
        rows.append(
            (
                f"{name} foot contact",
                f"{100 * foot['fraction']:.1f} % of frames, {len(foot['segments'])} contacts"
                f" [start-stop): {ranges}",
            )
        )
    width = max(len(label) for label, _ in rows)
    for label, value in rows:
        print(f"{label:<{width}}  {value}")
    return 0
