"""star inspect PATH: what a motion or character file holds, and how it will be read.

Lists the rig's joints, the naming convention used to map it and the source joint behind
each of the 22 canonical joints (with the joints added where its chains are short, and the
source joints that drive none), every clip with its frames and fps, a dropped synthetic
T-pose frame, and two heights: the standing mesh height (floor to top of the bind-pose mesh)
and h, the bone-length sum of Decision 2 that retargeting scales root motion by.
A folder gets one line per file.

A missing canonical joint is reported (exit status 0) unless --strict is given; loading the
file for retargeting fails instead. A file that cannot be read at all is an error (exit 1).
A format holding both (FBX, glTF) is reported as a character when it has a skinned mesh,
else as a motion. --contacts adds a motion's foot contacts (retarget.feet): per foot, the
share of frames in contact, the contacts as [start, stop) frame ranges and, in JSON, one
label a frame ("1" in contact).
"""

from __future__ import annotations

import argparse
import json
import textwrap
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from .. import io
from ..core import CANONICAL_JOINTS, CANONICAL_PARENTS, Skeleton
from ..errors import StarInputError
from ..io.rest_pose import canonicalize_motion
from ..io.rig_mapping import closest_name_map
from ..retarget.feet import motion_contacts
from .motion_options import add_motion_options, clip_choice

__all__ = ["inspect_file", "register", "run"]


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "inspect",
        help="describe a motion or character file (or each file of a folder)",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument(
        "path", type=Path, help="a file (.bvh, .bvh.gz, .npz, .glb, .fbx) or folder"
    )
    parser.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    parser.add_argument(
        "--strict", action="store_true", help="exit 1 if a canonical joint cannot be mapped"
    )
    parser.add_argument(
        "--contacts", action="store_true", help="a motion's foot contacts, frame by frame"
    )
    add_motion_options(parser, frames=False)
    parser.set_defaults(run=run)


def _bone_sum_height_cm(mapping: io.RigMapping) -> float | None:
    """Decision 2's h of the mapped rig's rest skeleton, cm (None with inserted joints)."""
    joint_map = mapping.joint_map
    if joint_map.inserted:
        return None
    idx = [mapping.skeleton.index(joint_map.joints[n]) for n in CANONICAL_JOINTS]
    rest = mapping.skeleton.rest_positions_cm[idx] * joint_map.cm_per_unit
    offsets = rest.copy()
    offsets[1:] -= rest[list(CANONICAL_PARENTS[1:])]
    return Skeleton.canonical(offsets).height_cm


def _rig_report(skeleton: Skeleton, path: Path, joint_map: io.NameMap | None) -> dict[str, Any]:
    report: dict[str, Any] = {
        "source_joints": skeleton.num_joints,
        "joint_names": [io.strip_namespace(n) for n in skeleton.joint_names],
    }
    try:
        mapping = io.map_rig(skeleton, path, name_map=joint_map)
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
            added=mapping.added,
            unmapped=list(mapping.unmapped),
            missing_canonical=[],
            mapping_error=None,
            bone_sum_height_cm=_bone_sum_height_cm(mapping),
        )
    report["canonical_joints_mapped"] = len(CANONICAL_JOINTS) - len(report["missing_canonical"])
    report.setdefault("bone_sum_height_cm", None)
    return report


def _clips(path: Path) -> list[dict[str, Any]]:
    clips = []
    for k, name in enumerate(io.clip_names(path)):
        try:
            raw = io.load_motion(path, canonical=False, clip=k)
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
    path: Path, *, clip: int | str | None = None, joint_map: io.NameMap | None = None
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


def _motion_part(path: Path, args: argparse.Namespace, report: dict[str, Any]) -> None:
    """Clips, the chosen clip's frames as loaded, a dropped frame; h from the canonical clip."""
    report["clips"] = _clips(path)
    clip = clip_choice(path, args.clip)
    raw = io.load_motion(path, canonical=False, clip=clip)
    report.update(clip=raw.name, frames=raw.num_frames, fps=raw.fps, dropped_frames=[])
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
    _motion_part(path, args, report)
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


def _folder(args: argparse.Namespace) -> int:
    suffixes = tuple({s for kinds in io.supported_suffixes().values() for s in kinds})
    files = sorted(
        p for p in args.path.iterdir() if p.is_file() and p.name.lower().endswith(suffixes)
    )
    if not files:
        raise StarInputError(args.path, "no motion or character files in this folder")
    reports = []
    for path in files:
        try:
            reports.append(inspect_file(path, args))
        except StarInputError as err:
            reports.append({"file": str(path), "error": err.cause})
    if args.json:
        print(json.dumps({"folder": str(args.path), "files": reports}))
        return 0
    for r in reports:
        if "error" in r:
            print(f"{Path(r['file']).name}: error: {r['error']}")
            continue
        frames = "" if r["frames"] is None else f", {r['frames']} frames at {r['fps']:g} fps"
        clips = f", {len(r['clips'])} clips" if len(r["clips"]) > 1 else ""
        mapped = r["joint_map"] or f"missing {', '.join(r['missing_canonical'])}"
        print(f"{Path(r['file']).name}: {r['kind']}, {r['source_joints']} joints ({mapped})"
              f"{frames}{clips}, {_heights(r)}")  # fmt: skip
    return 0


def _heights(report: dict[str, Any]) -> str:
    parts = []
    if report["mesh_height_cm"] is not None:
        parts.append(f"mesh {report['mesh_height_cm']:.1f} cm tall")
    if report["bone_sum_height_cm"] is not None:
        parts.append(f"h {report['bone_sum_height_cm']:.2f} cm")
    return ", ".join(parts) or "no height"


def _wrap(label: str, text: str, width: int) -> str:
    lines = textwrap.wrap(text, 100 - width - 2) or ["-"]
    return "\n".join(f"{label if k == 0 else '':<{width}}  {line}" for k, line in enumerate(lines))


def run(args: argparse.Namespace) -> int:
    if args.path.is_dir():
        return _folder(args)
    report = inspect_file(args.path, args)
    if args.strict and report["missing_canonical"]:
        raise StarInputError(
            args.path, f"canonical joints missing: {', '.join(report['missing_canonical'])}"
        )
    if args.contacts:
        if report["kind"] != "motion":
            raise StarInputError(args.path, "a character file has no foot contacts (--contacts)")
        report["contacts"] = contacts_report(
            args.path,
            clip=clip_choice(args.path, args.clip),
            joint_map=None if args.joint_map is None else io.read_name_map(args.joint_map),
        )
    if args.json:
        try:  # strict JSON: NaN and Infinity are not JSON, whatever a reader let through
            text = json.dumps(report, allow_nan=False)
        except ValueError as err:
            raise StarInputError(args.path, f"cannot report it as JSON: {err}") from err
        print(text)
        return 0
    mapping = ", ".join(f"{c}={s}" for c, s in report["mapping"].items())
    clips = "; ".join(
        f"{c['index']} {c['name']!r}: " + (
            f"error {c['error']}" if "error" in c
            else f"{c['frames']} frames at {c['fps']:g} fps ({c['duration_s']:.2f} s)"
        )
        for c in report["clips"]
    )  # fmt: skip
    frames = "-" if report["frames"] is None else str(report["frames"])
    if report["dropped_frames"]:
        frames += f" (frame 0 of the file, {report['dropped_frames'][0]['why']}, is dropped)"
    mesh = report["mesh_height_cm"]
    h = report["bone_sum_height_cm"]
    rows = [
        ("file", str(args.path)),
        ("kind", report["kind"]),
        ("source joints", f"{report['source_joints']}: {', '.join(report['joint_names'])}"),
        ("joint map", report["joint_map"] or f"none fits ({report['mapping_error']})"),
        ("canonical mapped", f"{report['canonical_joints_mapped']} / 22"),
        ("mapping", mapping or "-"),
        ("added joints", ", ".join(f"{n} ({w})" for n, w in report["added"].items()) or "-"),
        ("not mapped", ", ".join(report["unmapped"]) or "-"),
        ("missing", ", ".join(report["missing_canonical"]) or "-"),
        ("clips", clips or "-"),
        ("clip used", report["clip"] or "-"),
        ("frames", frames),
        ("fps", "-" if report["fps"] is None else f"{report['fps']:.4f}"),
        (
            "mesh height",
            "-" if mesh is None else f"{mesh:.1f} cm (floor to top of the bind-pose mesh)",
        ),
        ("h", "-" if h is None else f"{h:.2f} cm (Decision 2 bone-length sum, scales root motion)"),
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
        print(_wrap(label, value, width))
    return 0
