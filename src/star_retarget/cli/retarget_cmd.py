"""star retarget: put a clip, or every clip of a folder, onto a target character.

One clip:  star retarget MOTION --target TGT [--source SRC] -o OUT.bvh [-o OUT.glb]
A library: star retarget SRC_DIR --target TGT [--target TGT2 ...] -o OUT_DIR [--format glb]
           [--jobs N] [--force] [--pen] [--executor ray [--address ADDR]]

MOTION is a motion file (.bvh, .bvh.gz, .glb, .fbx) of any humanoid rig (see star inspect
for how its joints are mapped); TGT and SRC are character files (.npz, .glb, .fbx). Without
--source the source is a mesh-less rig. Each output's format follows its suffix: .bvh /
.bvh.gz (skeleton and motion) or .glb (the target's skinned mesh, animated). A .glb target
is written onto its own full rig: every joint (fingers from a Mixamo source, else at rest)
and, in a .glb output, its materials, textures and node names. --clip picks a clip of a
glTF/FBX file, --frames a part of it, --joint-map names the rig's joints when no packaged
convention fits.
Given a folder, every motion file under it is retargeted, the tree mirrored: to
OUT_DIR/<sub/folders>/<clip>.<format> (default format bvh), under OUT_DIR/<target name>/
with several --target; --clip, --frames and --joint-map apply to every file. --jobs worker
processes (default: the cores; Ray: the cluster's CPUs) with a progress bar (clips/s, ETA).
A file that cannot be used is recorded and skipped (exit status 1 at the end). OUT_DIR gets
manifest.jsonl (one line per clip and target done) and summary.csv: a rerun skips what is
done and unchanged (same input bytes, target, method, options, checkpoint, settings) and
redoes the rest, --force redoes all; a run killed at any moment and rerun writes the same
outputs as one that was not. --pen records Pen before (Copy) and after for each clip (a
skinning pass each). Outputs are written atomically: an error, Ctrl-C or kill never leaves
a partial file.

--root picks the root-motion policy (default legs: the root path scaled by the leg-length
ratio; height: Decision 2's height ratio, the paper's rule; in_place; source), --feet lock
plants the feet the source plants. One line per clip says what was done, with the result's
foot skate and floor penetration against the source's foot contacts (--metrics adds Pen and
Curv, --json prints it for machines).
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from .. import io
from ..batch import retarget_folder
from ..batch.executors import EXECUTORS, core_count
from ..data.scoring import PenetrationScorers
from ..errors import StarError
from ..retarget import METHODS, retarget
from ..retarget.api import OUTPUT_FORMATS, output_format
from ..retarget.footlock import FEET_MODES
from ..retarget.root import DEFAULT_ROOT, ROOT_POLICIES
from .batch_summary import print_batch_summary
from .clip_summary import add_summary_options, print_summary, summarise
from .input_roles import check_motion_path, load_role_character
from .method_guide import METHOD_GUIDE
from .method_options import add_method_options, method_options
from .motion_options import add_motion_options, load_chosen_motion, motion_selection

__all__ = ["EPILOG", "add_arguments", "run"]

EPILOG = METHOD_GUIDE


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("motion", type=Path, help="a motion file, or a folder of them")
    parser.add_argument(
        "--target",
        type=Path,
        action="append",
        required=True,
        help="the target character file (repeat for several, with a folder of motions)",
    )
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
        default="star",
        help="retargeting method (default star: the packaged network, its correction"
        " following the target's build; the table below says when to use which)",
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
    batch = parser.add_argument_group("a folder of motions")
    batch.add_argument(
        "--jobs", type=int, metavar="N", help="worker processes (default: the cores; Ray: its CPUs)"
    )
    batch.add_argument("--force", action="store_true", help="redo every clip, done or not")
    batch.add_argument(
        "--pen",
        action="store_true",
        help="record Pen (%% of limb vertices inside the body) of Copy and of the result per clip",
    )
    batch.add_argument(
        "--executor",
        choices=EXECUTORS,
        default="local",
        help="local worker processes (default) or Ray tasks (pip install 'star-retarget[ray]')",
    )
    batch.add_argument(
        "--address",
        metavar="ADDR",
        help="the Ray cluster (auto, ray://HEAD:10001; default: a local Ray for this batch)",
    )


def run(args: argparse.Namespace) -> int:
    options = method_options(args)
    if args.motion.is_dir():
        return _run_folder(args, options)
    check_motion_path(args.motion)
    if len(args.target) != 1:
        raise StarError("several --target need a folder of motions; give one for one file")
    given = [f"--{k}" for k in ("jobs", "address") if getattr(args, k) is not None]
    given += [f"--{k}" for k in ("force", "pen") if getattr(args, k)]
    if given or args.executor != "local":
        raise StarError(f"{', '.join(given) or '--executor'}: for a folder of motions")
    if args.formats:
        raise StarError("--format is for a folder of motions; name each output file with -o")
    for path in args.output:
        output_format(path)  # a bad suffix fails before any work
    target = load_role_character(args.target[0], "--target")
    source = None if args.source is None else load_role_character(args.source, "--source")
    io.check_outputs(args.output, _inputs(args))  # all, before any work
    started = time.perf_counter()
    motion, source_rig_motion = load_chosen_motion(args, args.motion, t_pose=target.skeleton)
    if io.full_rig_file(target) is None:
        source_rig_motion = None  # used only on a GLB target's own rig; a long clip's is large
    # With --metrics the method's guard and the metrics share one memo: a pose the guard
    # scored (Copy's, and a pass it kept) is not scored again.
    scorers = PenetrationScorers(memo=True) if args.metrics else None
    result = retarget(
        motion, source, target, args.method, args.checkpoint, options, args.root, args.feet,
        scorers,
    )  # fmt: skip
    seconds = time.perf_counter() - started
    io.save_all(result, args.output, target, source_rig_motion=source_rig_motion)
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
        source=source,
        self_contacts=args.self_contacts,
        scorers=scorers,
    )
    print_summary(args, summary)
    return 0


def _inputs(args: argparse.Namespace) -> list[Path | None]:
    """Every file the command reads, of any kind: no output may be one of them."""
    return [args.motion, *args.target, args.source, args.joint_map, args.checkpoint]


def _run_folder(args: argparse.Namespace, options: dict[str, object]) -> int:
    """A library: every clip under args.motion onto every --target (``retarget_folder``)."""
    if len(args.output) != 1:
        raise StarError("a folder of motions needs exactly one -o OUTDIR")
    _check_folder_options(args)
    if args.jobs is not None and args.jobs < 1:
        raise StarError(f"--jobs must be >= 1, got {args.jobs}")
    targets = [load_role_character(path, "--target") for path in args.target]
    source = None if args.source is None else load_role_character(args.source, "--source")
    started = time.perf_counter()
    items = retarget_folder(
        args.motion,
        targets,
        args.output[0],
        source=source,
        method=args.method,
        checkpoint=args.checkpoint,
        options=options,
        root=args.root,
        feet=args.feet,
        formats=tuple(args.formats or ("bvh",)),
        selection=motion_selection(args),
        pen=args.pen,
        force=args.force,
        jobs=args.jobs,
        executor=args.executor,
        address=args.address,
        progress=not args.quiet,
        inputs=[p for p in (args.joint_map, args.checkpoint) if p is not None],
    )
    jobs = args.jobs or ("the cluster's CPUs" if args.executor == "ray" else core_count())
    workers = f"{args.executor}, {jobs} jobs" if isinstance(jobs, int) else f"ray, {jobs}"
    print_batch_summary(args, items, args.motion, [t.name for t in targets], args.output[0],
                        time.perf_counter() - started, workers)  # fmt: skip
    return 1 if any(item.status == "failed" for item in items) else 0


def _check_folder_options(args: argparse.Namespace) -> None:
    """Refuse what a folder batch cannot do, before any work."""
    out = args.output[0]
    try:
        output_format(out)
    except StarError:
        pass
    else:
        raise StarError(f"{out}: looks like a file; a folder of motions needs -o OUTDIR (a folder)")
    if given := [f"--{k}" for k in ("metrics", "json") if getattr(args, k)]:
        raise StarError(f"{', '.join(given)}: for one motion file; a folder records --pen")
