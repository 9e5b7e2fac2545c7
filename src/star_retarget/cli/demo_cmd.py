"""``star demo``: the whole job on generated data, no files needed.

A tall slim humanoid walks, turns and claps; the clip is retargeted onto a short, round
humanoid with long arms, by copy and by the penetration-aware test-time optimisation. Both
characters and the motion are made by our own code. Writes BVH and GLB files of the source
and of each result to OUTDIR (default ./star-demo) and prints the metrics: Pen (% of limb
vertices inside another body part), Curv (m/s², 12 limb joints) and MSE_lc against the copy
result for the other methods.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from ..retarget import METHODS
from ..retarget.demo import DEMO_METHODS, run_demo

__all__ = ["register", "run"]


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "demo",
        help="retarget a generated clip between two generated characters",
        description=__doc__,
    )
    parser.add_argument(
        "-o", "--output", type=Path, default=Path("star-demo"), help="output folder"
    )
    parser.add_argument(
        "--method",
        dest="methods",
        action="append",
        choices=sorted(METHODS),
        help=f"method to run, repeatable; copy always runs (default: {' '.join(DEMO_METHODS)})",
    )
    parser.add_argument("--fps", type=float, default=60.0, help="frame rate of the clip")
    parser.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    result = run_demo(args.output, tuple(args.methods or DEMO_METHODS), fps=args.fps)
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
    for path in result.files:
        print(f"wrote {path}")
    return 0
