"""star retarget: put a clip, or every clip of a folder, onto a target character.

One clip:     star retarget MOTION --target TGT [--source SRC] -o OUT.bvh [-o OUT.glb]
A folder:     star retarget DIR --target TGT [--source SRC] -o OUTDIR [--format bvh --format glb]

MOTION is a motion file (.bvh, .bvh.gz, .glb, .fbx) of any humanoid rig (see star inspect
for how its joints are mapped); TGT and SRC are character files (.npz, .glb, .fbx). Without
--source the source is a mesh-less rig. Each output's format follows its suffix: .bvh /
.bvh.gz (skeleton and motion) or .glb (the target's skinned mesh, animated). A .glb target
is written onto its own full rig: every joint (fingers from a Mixamo source, else at rest)
and, in a .glb output, its materials, textures and node names. --clip picks a clip of a
glTF/FBX file, --frames a part of it, --joint-map names the rig's joints when no packaged
convention fits.
Given a folder, every motion file directly in it is retargeted to OUTDIR/<clip>.<format>
(default format bvh) with a progress bar; a file that cannot be used is reported and
skipped (exit status 1 at the end). Outputs are written atomically: an error or Ctrl-C
never leaves a partial file.

--root picks the root-motion policy (default legs: the root path scaled by the leg-length
ratio; height: Decision 2's height ratio, the paper's rule; in_place; source), --feet lock
plants the feet the source plants. One line per clip says what was done, with the result's
foot skate and floor penetration against the source's foot contacts (--metrics adds Pen and
Curv, --json prints it for machines).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from .. import io
from ..errors import StarError
from ..retarget import METHODS, retarget, retarget_folder, save_result
from ..retarget.api import OUTPUT_FORMATS, output_format
from ..retarget.footlock import FEET_MODES
from ..retarget.root import DEFAULT_ROOT, ROOT_POLICIES
from .clip_summary import add_summary_options, print_summary, summarise
from .method_options import add_method_options, method_options
from .motion_options import add_motion_options, load_chosen_motion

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
    parser.add_argument(
        "--source",
        type=Path,
        help="the source character file, for methods that use its mesh (default: none)",
    )
    parser.add_argument(
        "-o",
        "--output",
        type=Path,
        action="append",
        required=True,
        help="output file (.bvh, .bvh.gz, .glb; repeat for several), or folder for a batch",
    )
    parser.add_argument(
        "--method",
        choices=sorted(METHODS),
        default="copy",
        help="retargeting method (default copy: the source's joint rotations as they are)",
    )
    add_method_options(
        parser, "a method setting, e.g. --option lambda_lp=30 for optimize (repeatable)"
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
    add_motion_options(parser)
    add_summary_options(parser)
    parser.set_defaults(run=run)


def _say(args: argparse.Namespace, line: str) -> None:
    if not args.quiet:
        print(line)


def run(args: argparse.Namespace) -> int:
    options = method_options(args)
    target = io.load_character(args.target)
    source = None if args.source is None else io.load_character(args.source)
    if args.motion.is_dir():
        if len(args.output) != 1:
            raise StarError("a folder of motions needs exactly one -o OUTDIR")
        _check_folder_options(args)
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
    started = time.perf_counter()
    motion, source_rig_motion = load_chosen_motion(args, args.motion, t_pose=target.skeleton)
    result = retarget(
        motion, source, target, args.method, args.checkpoint, options, args.root, args.feet
    )
    seconds = time.perf_counter() - started
    for path in args.output:
        save_result(result, target, path, source_rig_motion=source_rig_motion)
    summary = summarise(
        motion,
        result,
        target,
        args.method,
        seconds,
        args.output,
        args.metrics,
        root=args.root,
        feet=args.feet,
    )
    print_summary(args, summary)
    return 0


def _check_folder_options(args: argparse.Namespace) -> None:
    """Refuse what a folder batch cannot do, before any work."""
    out = args.output[0]
    try:
        output_format(out)
    except StarError:
        pass
    else:
        raise StarError(f"{out}: looks like a file; a folder of motions needs -o OUTDIR (a folder)")
    given = [f"--{k.replace('_', '-')}" for k in ("clip", "frames", "joint_map", "metrics", "json")
             if getattr(args, k)]  # fmt: skip
    if given:
        raise StarError(f"{', '.join(given)}: for one motion file, not a folder")
