"""star demo: Copy against the STaR network on the packaged sample characters, no data needed.

A tall slim humanoid walks, turns and claps; the clip is retargeted onto a short, round
humanoid with long arms by copy and by star, the paper's network (the model shipped in the
package); --method star_optimize adds the network refined against penetration. Writes to
OUTDIR (default ./star-demo): the inputs (Slim.glb, Stout.glb and a CMU walk, to try your
own commands on), BVH and GLB files of the source and of each result, and compare.png, a
still of the results at the frame where copy penetrates most. Prints the metrics with what
they mean, and the progress as it goes (a bar on a terminal, a line per stage otherwise).
Every method runs before any file is written.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from ..model.file import DEFAULT_MODEL
from ..retarget import METHODS
from ..retarget.demo import DEMO_METHODS, demo_stages, run_demo
from .method_guide import METHOD_GUIDE
from .stages import StageProgress

__all__ = ["EPILOG", "add_arguments", "run"]

EPILOG = METHOD_GUIDE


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
        "--checkpoint",
        type=Path,
        help="model file for star / star_optimize (default: the model shipped in the"
        f" package, {DEFAULT_MODEL})",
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


def _still(result, path: Path) -> Path:
    """compare.png: every method's result at the frame where copy penetrates most."""
    from ..render.scene import pose_panel  # matplotlib and the renderer load here
    from ..render.still import draw_still

    frame = int(result.scores["copy"].pen_per_frame.argmax())
    panels = [
        pose_panel(name, result.target, motion, frames=[frame])
        for name, motion in result.results.items()
    ]
    return draw_still(panels, path)


def run(args: argparse.Namespace) -> int:
    methods = tuple(args.methods or DEMO_METHODS)
    progress = StageProgress("star demo", len(demo_stages(methods)) + 1, enabled=not args.quiet)
    result = run_demo(
        args.output, methods, fps=args.fps, checkpoint=args.checkpoint, on_stage=progress
    )
    progress("drawing compare.png")
    still = _still(result, args.output / "compare.png")
    progress.close()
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
    for path in (*result.files, still):
        print(f"wrote {path}")
    folder = args.output
    print(f"try: star retarget {folder / 'walk.bvh.gz'} --target"
          f" {folder / 'Stout.glb'} -o walk.glb --method star --metrics")  # fmt: skip
    return 0
