"""``star view``: the source and each method in the browser, scrubbable, offline.

Retarget and view:  star view --motion CLIP --source A --target B [--method M ...] -o DIR
Files written:      star view RESULT.glb [MORE.glb ...] -o DIR
A part of a clip:   ... --frames A:B (a panel holds every posed frame: at most 512 MiB each)

Writes a self-contained folder (DIR/index.html, three.js, the GLBs and per-frame
penetration masks) and serves it on http://127.0.0.1:PORT/ until Ctrl-C (--no-serve only
writes it). The page plays every panel in step: play / pause / scrub / speed, penetrating
vertices in red (phi > 0, the Pen metric's test, Decision 5), a skeleton toggle, an orbit
camera, and a per-frame Pen plot whose cursor follows playback.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from .. import io
from ..core import Motion
from ..errors import StarError
from ..render.scene import glb_panel, retarget_panels
from ..render.viewer import serve, viewer_folder, write_viewer
from ..retarget.selection import frame_range
from .input_roles import load_scene
from .method_options import method_options
from .render_cmd import add_scene_arguments, check_scene_arguments, scene_methods, split_paths
from .text import count

__all__ = ["add_arguments", "run"]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("glbs", type=Path, nargs="*", metavar="RESULT.glb", help="GLBs to view")
    add_scene_arguments(parser)
    parser.add_argument("-o", "--output", type=Path, required=True, help="the folder to write")
    parser.add_argument(
        "--frames",
        metavar="A:B",
        help="view frames A to B-1 of the clip (as star retarget's --frames; a viewer holds"
        " every posed frame, so a long clip is viewed in parts)",
    )
    parser.add_argument("--port", type=int, default=8000, help="port on 127.0.0.1 (8000)")
    parser.add_argument("--no-serve", action="store_true", help="only write the folder")


def _span(text: str, motion: Motion) -> tuple[int, int]:
    return frame_range(text, motion.num_frames, motion.fps)


def run(args: argparse.Namespace) -> int:
    glbs, others = split_paths(args.glbs)
    if others:
        raise StarError(f"{others[0]}: expected .glb or .gltf files (the folder is -o DIR)")
    check_scene_arguments(args, glbs)
    if not args.no_serve and not 0 <= args.port <= 65535:
        raise StarError(f"--port {args.port}: expected 0..65535")
    inputs = [*glbs, args.motion, args.source, args.target, args.checkpoint]
    viewer_folder(args.output)  # a folder that is not ours fails before any work
    # Bind first: a port in use fails before any work (the folder is served once written).
    server = None if args.no_serve else serve(args.output, args.port)
    try:
        if glbs:
            span = None if args.frames is None else _span(args.frames, io.load_motion(glbs[0]))
            panels = [glb_panel(path, progress=not args.quiet, span=span) for path in glbs]
        else:
            options = method_options(args)
            motion, source, target = load_scene(args.motion, args.source, args.target)
            if args.frames is not None:
                motion = motion.slice(*_span(args.frames, motion))
            panels = retarget_panels(
                motion, source, target, scene_methods(args), args.checkpoint, options,
                progress=not args.quiet,
            )  # fmt: skip
        index = write_viewer(panels, args.output, inputs)
        if not args.quiet:
            frames = count(panels[0].num_frames, "frame")
            print(f"wrote {index} ({count(len(panels), 'panel')}, {frames})")
        if server is None:
            return 0
        host, port = server.server_address[:2]
        print(f"serving http://{host}:{port}/ (Ctrl-C to stop)", flush=True)
        try:
            server.serve_forever()
        except KeyboardInterrupt:
            print("stopped")
        return 0
    finally:
        if server is not None:
            server.server_close()
