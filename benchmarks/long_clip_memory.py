"""Peak memory and speed of ``star retarget --method copy`` on long clips (issue 16).

A clip of N frames is made in a temporary folder from a real shared clip (its frames repeated
in order; never committed), then ``star retarget CLIP --target NPZ -o OUT.bvh --method copy``
runs in a fresh process per size. Printed per size: frames/s over the whole command (start-up
included), its peak RSS (``wait4``'s ``ru_maxrss``), the size of the clip's arrays as read (the
file's full rig: rotations (T, J, 4) and root positions (T, 3), float64) and the ratio of the
two. Issue 16 asks for a ratio <= 4 at 100k frames.

    nice -n 19 python benchmarks/long_clip_memory.py [--frames 1000 10000 100000]
"""

from __future__ import annotations

import argparse
import gzip
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT.parent / "shared" / "data"
CLIP = DATA / "mixamo/motions/r2et_demo/Ortiz/Angry.bvh.gz"
TARGET = DATA / "mixamo/characters/Mousey.npz"


def long_clip(num_frames: int, path: Path) -> tuple[int, int]:
    """Write a ``num_frames`` BVH made of the shared clip's frames, repeated in order.

    Returns:
        (number of joints, number of channels) of the clip's rig.
    """
    lines = gzip.decompress(CLIP.read_bytes()).decode().splitlines()
    at = next(i for i, line in enumerate(lines) if line.startswith("Frames:"))
    frames = lines[at + 2 :]
    num_joints = sum(line.split()[0] in ("ROOT", "JOINT") for line in lines[:at] if line.split())
    with path.open("w") as stream:
        stream.write("\n".join([*lines[:at], f"Frames: {num_frames}", lines[at + 1]]) + "\n")
        for t in range(num_frames):
            stream.write(frames[t % len(frames)] + "\n")
    return num_joints, len(frames[0].split())


def run(num_frames: int, folder: Path) -> dict[str, float]:
    clip = folder / f"long_{num_frames}.bvh"
    num_joints, _ = long_clip(num_frames, clip)
    out = folder / f"out_{num_frames}.bvh"
    argv = [sys.executable, "-m", "star_retarget", "-q", "retarget", str(clip)]
    argv += ["--target", str(TARGET), "-o", str(out), "--method", "copy"]
    env = dict(os.environ, PYTHONPATH=str(ROOT / "src"))
    start = time.perf_counter()
    process = subprocess.Popen(argv, env=env)
    _, status, usage = os.wait4(process.pid, 0)
    wall_s = time.perf_counter() - start
    if os.waitstatus_to_exitcode(status) != 0:
        raise SystemExit(f"star retarget failed on {num_frames} frames")
    arrays = num_frames * (num_joints * 4 + 3) * 8  # full-rig rotations + root, float64
    peak = usage.ru_maxrss * 1024  # kB on Linux
    result = {
        "frames": num_frames,
        "file_mb": clip.stat().st_size / 1e6,
        "frames_per_s": num_frames / wall_s,
        "peak_rss_mb": peak / 1e6,
        "arrays_mb": arrays / 1e6,
        "ratio": peak / arrays,
    }
    clip.unlink()
    out.unlink()
    return result


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, nargs="+", default=[1000, 10000, 100000])
    args = parser.parse_args()
    print(f"clip {CLIP.name} (frames repeated), target {TARGET.name}, --method copy")
    print("frames   file MB   frames/s   peak RSS MB   arrays MB   RSS / arrays")
    with tempfile.TemporaryDirectory(prefix="star-long-clip-") as folder:
        for num_frames in args.frames:
            r = run(num_frames, Path(folder))
            print(
                f"{r['frames']:>6}   {r['file_mb']:>7.1f}   {r['frames_per_s']:>8.0f}"
                f"   {r['peak_rss_mb']:>11.0f}   {r['arrays_mb']:>9.1f}   {r['ratio']:>12.2f}",
                flush=True,
            )


if __name__ == "__main__":
    main()
