"""Inference speed of ``--method star``: one 120-frame clip (shape cache cold and warm) and
frames per second over a folder of clips, on the CPU (and on CUDA when present).

Cold: the first clip of a built method, which encodes both characters' shapes with the frozen
PCT. Warm: later clips onto the same characters, which reuse the cached shape codes. The
model is the packaged one unless --checkpoint names another.

    python benchmarks/infer_speed.py [--checkpoint FILE] [--clips 20] [--threads 2]
"""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

import torch

from star_retarget.io import load_character, load_motion
from star_retarget.retarget import build_method, retarget

DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "mixamo"


def _time(run, motion, source, target) -> float:
    started = time.perf_counter()
    retarget(motion, source, target, run)
    return time.perf_counter() - started


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--checkpoint", type=Path)
    parser.add_argument("--clips", type=int, default=20, help="clips of the folder run")
    parser.add_argument("--threads", type=int, default=2)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    source = load_character(DATA / "characters" / "Kaya.npz")
    target = load_character(DATA / "characters" / "Sporty_Granny.npz")
    folder = sorted((DATA / "motions" / "san" / "Kaya").glob("*.bvh.gz"))[: args.clips]
    motions = [load_motion(p) for p in folder]
    clip = next(m for m in motions if m.num_frames >= 120).slice(0, 120)
    devices = ["cpu"] + (["cuda"] if torch.cuda.is_available() else [])
    for device in devices:
        name = torch.cuda.get_device_name() if device == "cuda" else f"CPU, {args.threads} threads"
        run = build_method("star", args.checkpoint, device=device)
        cold = _time(run, clip, source, target)
        warm = [_time(run, clip, source, target) for _ in range(10)]
        frames = sum(m.num_frames for m in motions)
        started = time.perf_counter()
        for motion in motions:
            retarget(motion, source, target, run)
        seconds = time.perf_counter() - started
        copy = build_method("copy")
        copy_warm = [_time(copy, clip, source, target) for _ in range(10)]
        print(f"{name}:")
        print(f"  120-frame clip, shape cache cold: {cold:.3f} s")
        print(f"  120-frame clip, warm: median {statistics.median(warm):.4f} s "
              f"(copy: {statistics.median(copy_warm):.4f} s: encode, decode, FK)")  # fmt: skip
        print(f"  folder of {len(motions)} clips, {frames} frames: {seconds:.2f} s, "
              f"{frames / seconds:.0f} frames/s")  # fmt: skip


if __name__ == "__main__":
    main()
