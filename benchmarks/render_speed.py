"""Rendering speed of ``star render`` on this CPU (Mesa llvmpipe through EGL), in one run.

1. Per panel: one 640 x 360 panel of a ~10k-vertex character (XBot, 10,514 vertices, Copy
   of a real clip, 120 frames), ms per frame of each stage: posing (skinning, then marking
   the penetrating vertices with the Pen metric's exact test, Decision 5), drawing (GL with
   4x MSAA, resolve and read-back; labels), and H.264 encoding (what ``render_file`` adds
   over drawing alone; ffmpeg runs beside it). Then frames per second per panel: drawn
   (posed frames to labelled images) and with the posing.
2. A 10 s clip (600 frames at 60 fps) with two panels, the source on Sporty_Granny and Copy
   on XBot (``--method M`` adds a panel per method), to MP4: the steps ``star render OUT.mp4
   --motion CLIP --source A --target B`` runs (cli/render_cmd.py), each timed: reading the
   files, the methods (``retarget``: method time) and the rendering (posing each panel,
   drawing + encoding: render time).

Wall times depend on the machine's load (printed first); CPU times (this process and
ffmpeg) much less.

    python benchmarks/render_speed.py [--seconds 10] [--method optimize] [--threads N]
"""

from __future__ import annotations

import argparse
import os
import resource
import tempfile
import time
from pathlib import Path

import torch

from star_retarget.data import PenetrationScorer
from star_retarget.io import load_character, load_motion
from star_retarget.render import Camera, PanelRenderer, pose_panel, render_file
from star_retarget.render.scene import SOURCE_LABEL
from star_retarget.retarget import retarget
from star_retarget.rig import to_canonical

DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "mixamo"
MOTION = DATA / "motions/r2et_demo/Sporty_Granny/House Dancing.bvh.gz"
SOURCE, TARGET = DATA / "characters/Sporty_Granny.npz", DATA / "characters/XBot.npz"
SIZE = (640, 360)
PANEL_FRAMES = 120


class Stopwatch:
    """Wall and CPU seconds (this process and its finished children, ffmpeg included)."""

    def __init__(self) -> None:
        self.wall_s, self.cpu_s = time.perf_counter(), self._cpu_s()

    @staticmethod
    def _cpu_s() -> float:
        own, children = (
            resource.getrusage(w) for w in (resource.RUSAGE_SELF, resource.RUSAGE_CHILDREN)
        )
        return own.ru_utime + own.ru_stime + children.ru_utime + children.ru_stime

    def lap(self) -> tuple[float, float]:
        """(wall s, CPU s) since the last lap, or since the start."""
        wall_s, cpu_s = time.perf_counter(), self._cpu_s()
        lap = (wall_s - self.wall_s, cpu_s - self.cpu_s)
        self.wall_s, self.cpu_s = wall_s, cpu_s
        return lap


def per_panel() -> None:
    """Part 1: where one panel's frame goes, and its frames per second."""
    motion = load_motion(MOTION).slice(0, PANEL_FRAMES)
    source, target = load_character(SOURCE), load_character(TARGET)
    result = retarget(motion, source, target, "copy")
    pose_panel("copy", target, result.slice(0, 2))  # first-call costs out of the timing
    scorer, clip = PenetrationScorer(target), result.to_tensors()
    threads = torch.get_num_threads()
    watch = Stopwatch()
    panel = pose_panel("copy", target, result)
    laps = {"pose": watch.lap()}
    torch.set_num_threads(1)  # as pose_panel skins
    scorer.skin(clip.rotations, clip.offsets_cm)
    laps["skinning"] = watch.lap()
    torch.set_num_threads(threads)
    renderer = PanelRenderer([panel], Camera.framing([panel], "front", SIZE[0] / SIZE[1]), SIZE)
    renderer.draw(0)  # compile shaders, first upload
    watch.lap()
    images = [renderer.draw(frame) for frame in range(PANEL_FRAMES)]
    laps["draw"] = watch.lap()
    for frame, image in enumerate(images):
        renderer._label(image, frame)  # what draw() spends on the labels
    laps["labels"] = watch.lap()
    renderer.close()
    with tempfile.TemporaryDirectory() as folder:
        watch.lap()
        render_file([panel], Path(folder) / "panel.mp4", panel_size=SIZE)
        laps["mp4"] = watch.lap()

    def ms(*names: str, minus: tuple[str, ...] = ()) -> tuple[float, float]:
        return tuple(
            1000 * (sum(laps[n][i] for n in names) - sum(laps[n][i] for n in minus)) / PANEL_FRAMES
            for i in (0, 1)
        )

    stages = {
        "pose (skinning + Pen marking)": ms("pose"),
        "  skinning": ms("skinning"),
        "  Pen marking (phi > 0)": ms("pose", minus=("skinning",)),
        "draw (GL + read-back + labels)": ms("draw"),
        "  GL (4x MSAA) + read-back": ms("draw", minus=("labels",)),
        "  labels": ms("labels"),
        "encode (MP4 minus draw)": ms("mp4", minus=("draw",)),
    }
    print(f"1. one {SIZE[0]}x{SIZE[1]} panel of {target.name} ({target.num_vertices} vertices,")
    print(f"   {len(target.faces)} faces), Copy, {PANEL_FRAMES} frames; ms per frame, wall (CPU):")
    for name, (wall_ms, cpu_ms) in stages.items():
        print(f"   {name:32s} {wall_ms:6.1f} ({cpu_ms:.1f})")
    draw_ms = stages["draw (GL + read-back + labels)"][0]
    posed_ms = draw_ms + stages["pose (skinning + Pen marking)"][0]
    print(f"   fps per panel: {1000 / draw_ms:.1f} drawn; {1000 / posed_ms:.1f} posing included")


def ten_second_clip(seconds: float, methods: list[str]) -> None:
    """Part 2: a clip through ``star render``'s steps, method time apart from render time."""
    watch = Stopwatch()
    motion = load_motion(MOTION)
    source, target = load_character(SOURCE), load_character(TARGET)
    num_frames = round(seconds * motion.fps)
    clip = to_canonical(motion.slice(0, num_frames), motion.name)
    laps = {"read": watch.lap()}
    results = {}
    for method in ["copy", *methods]:
        results[method] = retarget(clip, source, target, method)
        laps[method] = watch.lap()
    panels = [pose_panel(SOURCE_LABEL, source, clip)]
    laps["pose Source"] = watch.lap()
    for method, result in results.items():
        panels.append(pose_panel(method, target, result))
        laps[f"pose {method}"] = watch.lap()
    with tempfile.TemporaryDirectory() as folder:
        out = Path(folder) / "clip.mp4"
        render_file(panels, out, panel_size=SIZE)
        laps["draw + encode"] = watch.lap()
        size_mb = out.stat().st_size / 1e6

    def total(names: list[str]) -> str:
        wall_s, cpu_s = (sum(laps[n][i] for n in names) for i in (0, 1))
        parts = ", ".join(f"{n} {laps[n][0]:.1f}" for n in names)
        return f"{wall_s:.1f} s (CPU {cpu_s:.1f} s; {parts})"

    pose = [n for n in laps if n.startswith("pose")]
    names = " | ".join(f"{m} on {target.name}" for m in results)
    print(f"2. {seconds:g} s clip ({num_frames} frames, {motion.fps:g} fps), {len(panels)} panels")
    print(f"   ({SOURCE_LABEL} on {source.name} | {names}) to a {size_mb:.1f} MB MP4, wall:")
    print(f"   total  {total(list(laps))}")
    print(f"   read   {total(['read'])}")
    print(f"   method {total(list(results))}")
    print(f"   render {total([*pose, 'draw + encode'])}")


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
