"""Rendering speed of ``star render`` on this CPU (Mesa llvmpipe through EGL).

1. Drawing: frames per second of one 640 x 360 panel of a ~10k-vertex character (XBot,
   10,514 vertices, Copy of a real clip), labels and read-back included, 4x MSAA.
2. Posing: ms per frame to skin a panel and mark its penetrating vertices (the Pen
   metric's exact nearest-reference test, which dominates).
3. End to end: wall time of ``star render OUT.mp4`` for a 10 s clip (600 frames at 60 fps)
   with two panels (the source on Sporty_Granny, Copy on XBot), retarget, posing, drawing and
   H.264 encoding included.

    python benchmarks/render_speed.py [--seconds 10] [--threads N]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import torch

from star_retarget.cli import main
from star_retarget.io import load_character, load_motion, save_motion
from star_retarget.render.raster import Camera, PanelRenderer
from star_retarget.render.scene import pose_panel
from star_retarget.retarget import retarget

DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "mixamo"
MOTION = DATA / "motions/r2et_demo/Sporty_Granny/House Dancing.bvh.gz"
SOURCE, TARGET = DATA / "characters/Sporty_Granny.npz", DATA / "characters/XBot.npz"
SIZE = (640, 360)


def main_benchmark() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=10.0, help="clip length for part 3")
    parser.add_argument("--threads", type=int, help="torch threads (default: torch's)")
    args = parser.parse_args()
    if args.threads:
        torch.set_num_threads(args.threads)
    motion = load_motion(MOTION)
    source, target = load_character(SOURCE), load_character(TARGET)

    clip = motion.slice(0, 120)
    result = retarget(clip, source, target, "copy")
    start = time.perf_counter()
    panel = pose_panel("copy", target, result)
    pose_s = time.perf_counter() - start
    renderer = PanelRenderer([panel], Camera.framing([panel], "front", SIZE[0] / SIZE[1]), SIZE)
    renderer.draw(0)  # compile shaders, first upload
    start = time.perf_counter()
    for frame in range(panel.num_frames):
        renderer.draw(frame)
    draw_s = time.perf_counter() - start
    renderer.close()
    print(f"1. draw: {panel.num_frames / draw_s:.1f} fps, one {SIZE[0]}x{SIZE[1]} panel of")
    print(f"   {target.name} ({target.num_vertices} vertices), {panel.num_frames} frames")
    print(f"2. pose + penetration: {1000 * pose_s / panel.num_frames:.1f} ms/frame ({target.name})")

    num_frames = round(args.seconds * motion.fps)
    with tempfile.TemporaryDirectory() as folder:
        bvh = Path(folder) / "clip.bvh"
        save_motion(motion.slice(0, num_frames), bvh)
        out = Path(folder) / "clip.mp4"
        argv = ["-q", "render", str(out), "--motion", str(bvh), "--source", str(SOURCE)]
        argv += ["--target", str(TARGET)]
        start = time.perf_counter()
        if main(argv) != 0:
            raise SystemExit("star render failed")
        wall_s = time.perf_counter() - start
        size_mb = out.stat().st_size / 1e6
    print(f"3. star render OUT.mp4: {num_frames} frames ({args.seconds:g} s), two panels")
    print(f"   ({source.name} {source.num_vertices} v | copy on {target.name}): {wall_s:.1f} s")
    print(f"   wall, {size_mb:.1f} MB")


if __name__ == "__main__":
    main_benchmark()
