"""``star render``: a video or still of the source and each method side by side.

Retarget and render:  star render OUT.mp4 --motion CLIP --source A --target B [--method M ...]
A file written:       star render RESULT.glb [MORE.glb ...] [OUT.mp4]

Panels, left to right: the source clip on its own character, then Copy and each --method on
the target; or one panel per GLB (default output: RESULT.mp4 beside the first). Same camera
in every panel, a floor grid, flat lighting, a label with the method and the frame's Pen %;
vertices that penetrate (phi > 0, the Pen metric's test, Decision 5) are red. OUT is .mp4,
.gif or .png (one frame, or a contact sheet of several with --frames). Rendering is
headless (OpenGL on EGL, Mesa's software renderer on a CPU); it needs the extra
``pip install 'star-retarget[render]'``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from .. import io
from ..errors import StarError
from ..render.raster import CAMERAS
from ..render.scene import glb_panel, retarget_panels
from ..render.video import (
    IMAGE_FORMATS,
    check_fps,
    check_panel_size,
    default_fps,
    image_format,
    parse_frames,
    render_file,
    video_frames,
)
from ..retarget import METHODS
from .input_roles import load_scene
from .method_options import add_method_options, method_options
from .text import count

__all__ = ["add_arguments", "run"]

_GLB_SUFFIXES = (".glb", ".gltf")


def _size(text: str) -> tuple[int, int]:
    width, sep, height = text.lower().partition("x")
    try:
        if not sep:
            raise ValueError(text)
        return int(width), int(height)
    except ValueError as err:
        raise argparse.ArgumentTypeError(
            f"expected WIDTHxHEIGHT, e.g. 640x360, got {text!r}"
        ) from err


def add_scene_arguments(parser: argparse.ArgumentParser) -> None:
    """--motion/--source/--target/--method/--option/--checkpoint, shared with ``star view``."""
    parser.add_argument("--motion", type=Path, help="the source clip to retarget")
    parser.add_argument("--source", type=Path, help="the source character (its own panel)")
    parser.add_argument("--target", type=Path, help="the target character")
    parser.add_argument(
        "--method",
        dest="methods",
        action="append",
        choices=sorted(METHODS),
        default=[],
        help="a method panel besides Copy (repeat for several)",
    )
    add_method_options(parser, "a method setting, e.g. --option lambda_lp=30 for --method optimize")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "paths",
        type=Path,
        nargs="+",
        metavar="PATH",
        help=f"the output ({', '.join('.' + f for f in IMAGE_FORMATS)}) and/or GLB inputs",
    )
    add_scene_arguments(parser)
    parser.add_argument(
        "--frames",
        help="frames to draw: N, N,M,... or START:STOP[:STEP] (PNG default: 0; video: all)",
    )
    parser.add_argument("--fps", type=float, help="video frame rate (default: clip's; GIF: 20)")
    parser.add_argument(
        "--size", type=_size, default=(640, 360), help="pixels per panel, WxH (default 640x360)"
    )
    parser.add_argument("--camera", choices=CAMERAS, default="front", help="camera (front)")


def split_paths(paths: list[Path]) -> tuple[list[Path], list[Path]]:
    """(GLB inputs, other paths) of the positional arguments."""
    glbs = [p for p in paths if p.suffix.lower() in _GLB_SUFFIXES]
    return glbs, [p for p in paths if p.suffix.lower() not in _GLB_SUFFIXES]


def scene_methods(args: argparse.Namespace) -> list[str]:
    """Copy, then each --method once, in the order given."""
    return list(dict.fromkeys(["copy", *args.methods]))


def check_scene_arguments(args: argparse.Namespace, glbs: list[Path]) -> None:
    """GLB inputs or --motion/--source/--target, not both and not half of either."""
    named = [f"--{n}" for n in ("motion", "source", "target") if getattr(args, n) is not None]
    if glbs and named:
        raise StarError(f"give GLB files or {'/'.join(named)}, not both")
    if not glbs and len(named) != 3:
        raise StarError("give GLB files, or all of --motion, --source and --target")
    if glbs and (args.methods or args.options or args.checkpoint):
        raise StarError("--method/--option/--checkpoint retarget a clip; GLB files are played")


def run(args: argparse.Namespace) -> int:
    glbs, outputs = split_paths(args.paths)
    check_scene_arguments(args, glbs)
    if len(outputs) > 1 or (not outputs and not glbs):
        raise StarError("give exactly one output file (.mp4, .gif or .png)")
    output = outputs[0] if outputs else glbs[0].with_suffix(".mp4")
    fmt = image_format(output)
    check_panel_size(fmt, args.size)
    if args.fps is not None:
        check_fps(args.fps)
    io.check_outputs([output], [*glbs, args.motion, args.source, args.target, args.checkpoint])
    if glbs:
        clip = io.load_motion(glbs[0])
    else:
        options = method_options(args)
        clip, source, target = load_scene(args.motion, args.source, args.target)
    if args.frames is not None:
        frames = parse_frames(args.frames, clip.num_frames)
    else:
        frames = [0] if fmt == "png" else list(range(clip.num_frames))
    fps = args.fps if args.fps is not None else default_fps(fmt, clip.fps)
    if fmt != "png":
        frames = video_frames(frames, clip.fps, fps)  # real time at the video's rate
    if glbs:
        panels = [glb_panel(path, frames, not args.quiet) for path in glbs]
        if len({p.motion.num_frames for p in panels}) != 1:
            raise StarError("the GLB clips differ in length; render them one by one")
    else:
        panels = retarget_panels(
            clip, source, target, scene_methods(args), args.checkpoint, options, frames,
            not args.quiet,
        )  # fmt: skip
    render_file(
        panels, output, fps=fps, panel_size=args.size, camera=args.camera,
        progress=not args.quiet,
    )  # fmt: skip
    if not args.quiet:
        pens = ", ".join(f"{p.label} {100 * p.pen.mean():.1f} %" for p in panels)
        print(f"wrote {output} ({count(len(frames), 'frame')}; mean Pen: {pens})")
    return 0
