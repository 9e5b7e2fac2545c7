"""Rendering speed of ``star render`` on this CPU (Mesa llvmpipe through EGL), in one run.

1. Per panel: one 640 x 360 panel of a ~10k-vertex character (XBot, 10,514 vertices, Copy
   of a real clip, 120 frames), ms per frame of each stage: posing (skinning, then marking
   the penetrating vertices with the Pen metric's exact test, Decision 5), drawing (GL with
   4x MSAA, resolve and read-back), labels, and H.264 encoding (the wall time ``render_file``
   adds over drawing alone: ffmpeg runs beside it). Then frames per second per panel: drawn
   (posed frames to images) and end to end (posing included).
2. A 10 s clip (600 frames at 60 fps) with two panels, the source on Sporty_Granny and Copy
   on XBot (``--method M`` adds a panel per method), to MP4: the steps ``star render OUT.mp4
   --motion CLIP --source A --target B`` runs, each timed: reading the files, the methods
   (``retarget``, method time) and the rendering (posing each panel, drawing + encoding).

    python benchmarks/render_speed.py [--seconds 10] [--method optimize] [--threads N]
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

import torch

from star_retarget.data import PenetrationScorer
from star_retarget.io import load_character, load_motion, to_canonical
from star_retarget.render import Camera, PanelRenderer, pose_panel, render_file
from star_retarget.render.scene import SOURCE_LABEL
from star_retarget.retarget import retarget

DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "mixamo"
MOTION = DATA / "motions/r2et_demo/Sporty_Granny/House Dancing.bvh.gz"
SOURCE, TARGET = DATA / "characters/Sporty_Granny.npz", DATA / "characters/XBot.npz"
SIZE = (640, 360)
PANEL_FRAMES = 120


def per_panel() -> None:
    """Part 1: where one panel's frame goes, and its frames per second."""
    motion = load_motion(MOTION).slice(0, PANEL_FRAMES)
    source, target = load_character(SOURCE), load_character(TARGET)
    result = retarget(motion, source, target, "copy")
    pose_panel("copy", target, result.slice(0, 2))  # first-call costs out of the timing
    start = time.perf_counter()
    panel = pose_panel("copy", target, result)
    pose_ms = 1000 * (time.perf_counter() - start) / PANEL_FRAMES
    scorer, clip = PenetrationScorer(target), result.to_tensors()
    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # as pose_panel skins
    start = time.perf_counter()
    scorer.skin(clip.rotations, clip.offsets_cm)
    skin_ms = 1000 * (time.perf_counter() - start) / PANEL_FRAMES
    torch.set_num_threads(threads)

    renderer = PanelRenderer([panel], Camera.framing([panel], "front", SIZE[0] / SIZE[1]), SIZE)
    renderer.draw(0)  # compile shaders, first upload
    start = time.perf_counter()
    images = [renderer.draw(frame) for frame in range(PANEL_FRAMES)]
    draw_ms = 1000 * (time.perf_counter() - start) / PANEL_FRAMES
    start = time.perf_counter()
    for frame, image in enumerate(images):
        renderer._label(image, frame)  # what draw() spends on the labels
    label_ms = 1000 * (time.perf_counter() - start) / PANEL_FRAMES
    renderer.close()
    with tempfile.TemporaryDirectory() as folder:
        start = time.perf_counter()
        render_file([panel], Path(folder) / "panel.mp4", panel_size=SIZE)
        video_ms = 1000 * (time.perf_counter() - start) / PANEL_FRAMES
    print(f"1. one {SIZE[0]}x{SIZE[1]} panel of {target.name} ({target.num_vertices} vertices,")
    print(f"   {len(target.faces)} faces), Copy of {PANEL_FRAMES} frames; ms per frame:")
    print(f"   pose {pose_ms:.1f} (skinning {skin_ms:.1f}, Pen marking {pose_ms - skin_ms:.1f})")
    print(f"   draw {draw_ms:.1f} (GL + read-back {draw_ms - label_ms:.1f}, labels {label_ms:.1f})")
    print(f"   encode {video_ms - draw_ms:.1f} (MP4 minus draw)")
    print(f"   => {1000 / draw_ms:.1f} fps per panel drawn, {1000 / (pose_ms + draw_ms):.1f} fps")
    print("      posing included")


def ten_second_clip(seconds: float, methods: list[str]) -> None:
    """Part 2: a clip through ``star render``'s steps, method time apart from render time."""
    start = time.perf_counter()
    motion = load_motion(MOTION)
    source, target = load_character(SOURCE), load_character(TARGET)
    num_frames = round(seconds * motion.fps)
    clip = to_canonical(motion.slice(0, num_frames), motion.name)
    read_s = time.perf_counter() - start
    method_s: dict[str, float] = {}
    results = {}
    for method in ["copy", *methods]:
        start = time.perf_counter()
        results[method] = retarget(clip, source, target, method)
        method_s[method] = time.perf_counter() - start
    start = time.perf_counter()
    panels = [pose_panel(SOURCE_LABEL, source, clip)]
    panels += [pose_panel(method, target, result) for method, result in results.items()]
    pose_s = time.perf_counter() - start
    with tempfile.TemporaryDirectory() as folder:
        out = Path(folder) / "clip.mp4"
        start = time.perf_counter()
        render_file(panels, out, panel_size=SIZE)
        video_s = time.perf_counter() - start
        size_mb = out.stat().st_size / 1e6
    method_total_s = sum(method_s.values())
    render_s = pose_s + video_s
    names = " | ".join(f"{m} on {target.name}" for m in results)
    print(f"2. {seconds:g} s clip ({num_frames} frames, {motion.fps:g} fps), {len(panels)} panels")
    print(f"   ({SOURCE_LABEL} on {source.name} | {names}) to a {size_mb:.1f} MB MP4:")
    print(f"   wall {read_s + method_total_s + render_s:.1f} s = read {read_s:.1f}")
    methods_text = ", ".join(f"{m} {s:.1f}" for m, s in method_s.items())
    print(f"   + method {method_total_s:.1f} ({methods_text})")
    print(f"   + render {render_s:.1f} (pose {pose_s:.1f}, draw + encode {video_s:.1f})")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=10.0, help="clip length of part 2")
    parser.add_argument(
        "--method", dest="methods", action="append", default=[], help="a panel besides Copy"
    )
    parser.add_argument("--threads", type=int, help="torch threads (default: torch's)")
    args = parser.parse_args()
    if args.threads:
        torch.set_num_threads(args.threads)
    load = ", ".join(f"{x:.1f}" for x in os.getloadavg())
    print(f"{os.cpu_count()} CPUs, load average {load}; torch threads {torch.get_num_threads()}")
    per_panel()
    ten_second_clip(args.seconds, args.methods)


if __name__ == "__main__":
    main()
