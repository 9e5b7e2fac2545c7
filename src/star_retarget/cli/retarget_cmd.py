"""``star retarget``: put a clip, or every clip of a folder, onto a target character.

One clip:     star retarget MOTION --target TGT [--source SRC] -o OUT.bvh [-o OUT.glb]
A folder:     star retarget DIR --target TGT [--source SRC] -o OUTDIR [--format bvh --format glb]

MOTION is any motion file (.bvh, .bvh.gz, ...), folded onto the canonical 22 joints; TGT and
SRC are character files (.npz, ...). Without --source the source is a mesh-less rig. Each
output's format follows its suffix: .bvh / .bvh.gz (skeleton and motion) or .glb (the
target's skinned mesh, animated). Given a folder, every motion file directly in it is
retarget to OUTDIR/<clip>.<format> (default format bvh) with a progress bar; a file that
cannot be used is reported and skipped (exit status 1 at the end). Outputs are written
atomically: an error or Ctrl-C never leaves a partial file.

--root picks the root-motion policy (default legs: the root path scaled by the leg-length
ratio; height: Decision 2's height ratio, the paper's rule; in_place; source), --feet lock
plants the feet the source plants. The summary line of one clip gives the result's foot skate
and floor penetration against the source's foot contacts.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from .. import io
from ..config import parse_overrides
from ..errors import StarError
from ..retarget import METHODS, retarget, retarget_folder, save_result
from ..retarget.api import OUTPUT_FORMATS, output_format
from ..retarget.feet import motion_contacts, motion_foot_report
from ..retarget.footlock import FEET_MODES
from ..retarget.root import DEFAULT_ROOT, ROOT_POLICIES

__all__ = ["register", "run"]


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "retarget",
        help="retarget a motion file or a folder of them onto a character",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("motion", type=Path, help="a motion file, or a folder of them")
    parser.add_argument("--target", type=Path, required=True, help="the target character file")
    parser.add_argument("--source", type=Path, help="the source character file (optional)")
    parser.add_argument(
        "-o",
        "--output",
        type=Path,
        action="append",
        required=True,
        help="output file (.bvh, .bvh.gz, .glb; repeat for several), or folder for a batch",
    )
    parser.add_argument(
        "--method", choices=sorted(METHODS), default="copy", help="retargeting method"
    )
    parser.add_argument("--checkpoint", type=Path, help="trained model, for --method star")
    parser.add_argument(
        "--option",
        dest="options",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="a method setting, e.g. --option lambda_lp=30 for optimize (repeatable)",
    )
    parser.add_argument(
        "--root",
        choices=ROOT_POLICIES,
        default=DEFAULT_ROOT,
        help=f"root-motion policy (default {DEFAULT_ROOT}; height is the paper's rule)",
    )
    parser.add_argument("--feet", choices=FEET_MODES, help="lock: plant the feet the source plants")
    parser.add_argument(
        "--format",
        dest="formats",
        action="append",
        choices=OUTPUT_FORMATS,
        help="batch output format (repeat for several; default bvh)",
    )
    parser.set_defaults(run=run)


def _say(args: argparse.Namespace, line: str) -> None:
    if not args.quiet:
        print(line)


def run(args: argparse.Namespace) -> int:
    options = parse_overrides(args.options, "--option")
    target = io.load_character(args.target)
    source = None if args.source is None else io.load_character(args.source)
    if args.motion.is_dir():
        if len(args.output) != 1:
            raise StarError("a folder of motions needs exactly one -o OUTDIR")
        items = retarget_folder(
            args.motion,
            target,
            args.output[0],
            source=source,
            method=args.method,
            checkpoint=args.checkpoint,
            options=options,
            root=args.root,
            feet=args.feet,
            formats=tuple(args.formats or ("bvh",)),
            progress=not args.quiet,
        )
        failed = [item for item in items if item.error is not None]
        for item in failed:
            print(f"star: skipped {item.error}", file=sys.stderr)
        _say(
            args,
            f"retargeted {len(items) - len(failed)} of {len(items)} clips onto {target.name}"
            f" into {args.output[0]}",
        )
        return 1 if failed else 0
    if args.formats:
        raise StarError("--format is for a folder of motions; name each output file with -o")
    for path in args.output:
        output_format(path)  # a bad suffix fails before any work
    io.check_outputs(args.output, (args.motion, args.target, args.source))  # all, before any
    motion = io.load_motion(args.motion)
    result = retarget(
        motion, source, target, args.method, args.checkpoint, options, args.root, args.feet
    )
    feet = motion_foot_report(result, target, motion_contacts(motion))
    for path in args.output:
        save_result(result, target, path)
        _say(
            args,
            f"wrote {path} ({result.num_frames} frames, {target.name}, {args.method}, root"
            f" {args.root}{', feet locked' if args.feet else ''}; {feet.summary()})",
        )
    return 0
