"""star demo: the whole job on generated characters and motion, no files needed.

A tall slim humanoid walks, turns and claps; the clip is retargeted onto a short, round
humanoid with long arms, by copy and by the penetration-aware test-time optimisation. Both
characters and the motion are made by our own code. Writes BVH and GLB files of the source
and of each result to OUTDIR (default ./star-demo) and prints the metrics with what they
mean. Every method runs before any file is written.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from ..retarget import METHODS
from ..retarget.demo import DEMO_METHODS, run_demo

__all__ = ["add_arguments", "run"]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "-o",
        "--output",
        type=Path,
        default=Path("star-demo"),
        help="output folder (default ./star-demo)",
    )
    parser.add_argument(
        "--method",
        dest="methods",
        action="append",
        choices=sorted(METHODS),
        help=f"method to run, repeatable; copy always runs (default: {' '.join(DEMO_METHODS)})",
    )
    parser.add_argument(
        "--fps", type=float, default=60.0, help="frame rate of the clip (default 60)"
    )
    parser.add_argument(
        "--checkpoint", type=Path, help="trained model, for --method star (default: none)"
    )


# What the printed numbers are, and which way is better.
_LEGEND = (
    "Pen %   share of limb vertices inside another body part, averaged over frames;"
    " lower is better (0 = no limb in the body)",
    "Curv    mean acceleration of the 12 limb joints, m/s²; lower is smoother (the source's"
    " own is the reference)",
    "MSE_lc  mean distance of the local joint positions from Copy's, as a fraction of the"
    " target's height h; 0 = Copy's pose, larger = further from it",
)


def run(args: argparse.Namespace) -> int:
    methods = tuple(args.methods or DEMO_METHODS)
    result = run_demo(args.output, methods, fps=args.fps, checkpoint=args.checkpoint)
    if args.quiet:
        return 0
    source, target = result.source, result.target
    print(
        f"{source.name} (h {source.height_cm:.1f} cm, {source.num_vertices} vertices) -> "
        f"{target.name} (h {target.height_cm:.1f} cm, {target.num_vertices} vertices): "
        f"{result.num_frames} frames at {result.fps:g} fps"
    )
    print(f"{'':8} {'Pen %':>7} {'Curv':>7} {'MSE_lc':>8}")
    for name, scores in result.scores.items():
        mse_lc = "-" if scores.mse_lc is None else f"{scores.mse_lc:.4f}"
        print(f"{name:8} {scores.pen_pct:7.2f} {scores.curv:7.2f} {mse_lc:>8}")
    for line in _LEGEND:
        print(line)
    for path in result.files:
        print(f"wrote {path}")
    return 0
