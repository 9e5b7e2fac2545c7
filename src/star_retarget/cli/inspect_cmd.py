"""``star inspect PATH [--json] [--strict]``: what a motion or character file holds.

A diagnostic: missing canonical joints are reported (``missing_canonical``), not an error,
unless ``--strict`` is given; a file that cannot be read at all is an error (exit 1).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from .. import io
from ..errors import StarInputError

__all__ = ["register", "run"]


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "inspect", help="describe a motion or character file", description=__doc__
    )
    parser.add_argument("path", type=Path, help="a .bvh, .bvh.gz or .npz file")
    parser.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    parser.add_argument(
        "--strict", action="store_true", help="fail (exit 1) if a canonical joint is missing"
    )
    parser.set_defaults(run=run)


def inspect_file(path: Path) -> dict[str, Any]:
    """The report of one file: the keys of ``star inspect --json``.

    Raises:
        StarInputError: if the file cannot be read.
    """
    if io.file_kind(path) == "character":
        character = io.load_character(path)
        mapping = io.canonical_mapping(character.skeleton, path)
        return {
            "kind": "character",
            "source_joints": character.skeleton.num_joints,
            "canonical_joints_mapped": len(mapping.source_idx),
            "missing_canonical": list(mapping.missing),
            "frames": None,
            "fps": None,
            "height_cm": character.height_cm if mapping.is_complete else None,
            "vertices": character.num_vertices,
        }
    motion = io.load_motion(path, canonical=False)
    mapping = io.canonical_mapping(motion.skeleton, path)
    # Decision 2 height is defined on the folded skeleton; folding also checks the rotations.
    height_cm = io.to_canonical(motion, path).skeleton.height_cm if mapping.is_complete else None
    return {
        "kind": "motion",
        "source_joints": motion.skeleton.num_joints,
        "canonical_joints_mapped": len(mapping.source_idx),
        "missing_canonical": list(mapping.missing),
        "frames": motion.num_frames,
        "fps": motion.fps,
        "height_cm": height_cm,
        "vertices": None,
    }


def run(args: argparse.Namespace) -> int:
    report = inspect_file(args.path)
    if args.strict and report["missing_canonical"]:
        raise StarInputError(
            args.path, f"canonical joints missing: {', '.join(report['missing_canonical'])}"
        )
    if args.json:
        print(json.dumps(report))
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
    width = max(len(label) for label, _ in rows)
    for label, value in rows:
        print(f"{label:<{width}}  {value}")
    return 0
