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
else as a motion. --contacts adds a motion's foot contacts (retarget.feet) and its self-contacts
(data.self_contacts, on a proxy body: docs/contacts.md): per foot or part pair, the
share of frames in contact, the contacts as [start, stop) frame ranges and, for feet in JSON, one
label a frame ("1" in contact).
"""

from __future__ import annotations

import argparse
import json
import textwrap
from pathlib import Path
from typing import Any

from ..errors import StarInputError
from .motion_options import add_motion_options
from .text import count

__all__ = ["add_arguments", "run"]


def add_arguments(parser: argparse.ArgumentParser) -> None:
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
    add_motion_options(parser, frames=False, axes=False)


def _strict_json(report: dict[str, Any], path: Path) -> str:
    """``report`` as strict JSON: NaN and Infinity are not JSON, whatever a reader let through.

    Raises:
        StarInputError: naming ``path`` if the report holds a non-finite number.
    """
    try:
        return json.dumps(report, allow_nan=False)
    except ValueError as err:
        raise StarInputError(path, f"cannot report it as JSON: {err}") from err


def _folder(args: argparse.Namespace) -> int:
    from .inspect_report import folder_reports  # the readers (and torch) load here

    reports = folder_reports(args.path, args)
    if args.json:
        for k, report in enumerate(reports):
            try:
                _strict_json(report, Path(report["file"]))
            except StarInputError as err:
                reports[k] = {"file": report["file"], "error": err.cause}
        print(_strict_json({"folder": str(args.path), "files": reports}, args.path))
        return 0
    for r in reports:
        if "error" in r:
            print(f"{Path(r['file']).name}: error: {r['error']}")
            continue
        frames = (
            "" if r["frames"] is None else f", {count(r['frames'], 'frame')} at {r['fps']:g} fps"
        )
        clips = f", {len(r['clips'])} clips" if len(r["clips"]) > 1 else ""
        mapped = r["joint_map"] or f"missing {', '.join(r['missing_canonical'])}"
        print(f"{Path(r['file']).name}: {r['kind']}, {r['source_joints']} joints ({mapped})"
              f"{frames}{clips}, {_heights(r)}")  # fmt: skip
    return 0


# Why h is not the mesh height beside it (core.HEIGHT_JOINTS: Decision 2).
H_MEANING = (
    "Decision 2's bone-length sum (hips up the spine to the Head joint, then thigh, shin and"
    " foot), by which root motion is scaled; not a standing height: it leaves out the head"
    " above its joint and the hips' drop to the thighs, and counts the foot's length"
)


def _heights(report: dict[str, Any]) -> str:
    parts = []
    if report["mesh_height_cm"] is not None:
        parts.append(f"mesh {report['mesh_height_cm']:.1f} cm tall")
    if report["bone_sum_height_cm"] is not None:
        parts.append(f"h {report['bone_sum_height_cm']:.2f} cm (bone-length sum)")
    return ", ".join(parts) or "no height"


def _wrap(label: str, text: str, width: int) -> str:
    lines = textwrap.wrap(text, 100 - width - 2) or ["-"]
    return "\n".join(f"{label if k == 0 else '':<{width}}  {line}" for k, line in enumerate(lines))


def run(args: argparse.Namespace) -> int:
    if args.path.is_dir():
        return _folder(args)
    from .. import io  # the readers (and torch) load here, not at star inspect --help
    from ..retarget.selection import clip_choice
    from .inspect_report import contacts_report, inspect_file, self_contacts_report

    report = inspect_file(args.path, args)
    if args.strict and report["missing_canonical"]:
        raise StarInputError(
            args.path, f"canonical joints missing: {', '.join(report['missing_canonical'])}"
        )
    if args.contacts:
        if report["kind"] != "motion":
            raise StarInputError(args.path, "a character file has no foot contacts (--contacts)")
        chosen = {
            "clip": clip_choice(args.path, args.clip),
            "joint_map": None if args.joint_map is None else io.read_name_map(args.joint_map),
        }
        report["contacts"] = contacts_report(args.path, **chosen)
        report["self_contacts"] = self_contacts_report(args.path, **chosen)
    if args.json:
        print(_strict_json(report, args.path))
        return 0
    mapping = ", ".join(f"{c}={s}" for c, s in report["mapping"].items())
    clips = "; ".join(
        f"{c['index']} {c['name']!r}: " + (
            f"error {c['error']}" if "error" in c
            else f"{count(c['frames'], 'frame')} at {c['fps']:g} fps ({c['duration_s']:.2f} s)"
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
            "-"
            if mesh is None
            else f"{mesh:.1f} cm: the standing height, floor to the top of the bind-pose mesh",
        ),
        ("h", "-" if h is None else f"{h:.2f} cm: {H_MEANING}"),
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
    if "self_contacts" in report:
        touching = report["self_contacts"]["pairs"]
        rows.append(
            (
                "self contacts",
                f"{len(touching)} part pairs within"
                f" {report['self_contacts']['threshold_cm']:.1f} cm on a proxy body",
            )
        )
        for name, pair in touching.items():
            ranges = ", ".join(f"{a}-{b}" for a, b in pair["segments"])
            rows.append((name, f"{100 * pair['fraction']:.1f} % of frames [start-stop): {ranges}"))
    width = max(len(label) for label, _ in rows)
    for label, value in rows:
        print(_wrap(label, value, width))
    return 0
