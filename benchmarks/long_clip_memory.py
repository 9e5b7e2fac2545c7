"""Peak memory and speed of ``star retarget`` and ``star view`` on long clips (issues 16, 35).

A clip of N frames is made in a temporary folder from a real shared clip (its frames repeated
in order; never committed), then each command runs in a fresh process per size:

- ``copy``: ``star retarget CLIP --target NPZ -o OUT.bvh --method copy``;
- ``metrics``: the same with ``--metrics`` (Pen and Curv of Copy and the result);
- ``view``: ``star view --motion CLIP --source Ortiz.npz --target NPZ -o DIR --no-serve``,
  which refuses in one line a clip whose panels would pass 512 MiB each.

Printed per command and size: its exit status, frames/s over the whole command (start-up
included), its peak RSS (``wait4``'s ``ru_maxrss``), the size of the clip's arrays as read (the
file's full rig: rotations (T, J, 4) and root positions (T, 3), float64), the ratio of the
two, and the last stderr line of a refusal. Issue 16 asks for a ratio <= 4 at 100k frames for
copy; issue 35 for ``star view`` within 2 GB or refused in one line.

    nice -n 19 python benchmarks/long_clip_memory.py [--frames 1000 10000 100000]
        [--commands copy metrics view]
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
SOURCE = DATA / "mixamo/characters/Ortiz.npz"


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


def _argv(command: str, clip: Path, out: Path) -> list[str]:
    star = [sys.executable, "-m", "star_retarget", "-q"]
    if command == "view":
        return [*star, "view", "--motion", str(clip), "--source", str(SOURCE), "--target",
                str(TARGET), "-o", str(out), "--no-serve"]  # fmt: skip
    argv = [*star, "retarget", str(clip), "--target", str(TARGET), "-o", str(out)]
    return [*argv, "--method", "copy", *(["--metrics"] if command == "metrics" else [])]


def run(command: str, clip: Path, num_frames: int, num_joints: int) -> dict[str, object]:
    folder = clip.parent
    out = folder / (f"view_{num_frames}" if command == "view" else f"out_{num_frames}.bvh")
    env = dict(os.environ, PYTHONPATH=str(ROOT / "src"))
    start = time.perf_counter()
    process = subprocess.Popen(_argv(command, clip, out), env=env, stderr=subprocess.PIPE)
    _, status, usage = os.wait4(process.pid, 0)
    wall_s = time.perf_counter() - start
    err = process.stderr.read().decode().strip().splitlines() if process.stderr else []
    arrays = num_frames * (num_joints * 4 + 3) * 8  # full-rig rotations + root, float64
    peak = usage.ru_maxrss * 1024  # kB on Linux
    if out.is_file():
        out.unlink()
    return {
        "command": command,
        "frames": num_frames,
        "exit": os.waitstatus_to_exitcode(status),
        "frames_per_s": num_frames / wall_s,
        "peak_rss_mb": peak / 1e6,
        "arrays_mb": arrays / 1e6,
        "ratio": peak / arrays,
        "message": err[-1] if err else "",
        "stderr_lines": len(err),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, nargs="+", default=[1000, 10000, 100000])
    parser.add_argument("--commands", nargs="+", default=["copy", "metrics", "view"],
                        choices=["copy", "metrics", "view"])  # fmt: skip
    args = parser.parse_args()
    print(f"clip {CLIP.name} (frames repeated), target {TARGET.name}, view source {SOURCE.name}")
    print("command  frames  exit  frames/s  peak RSS MB  arrays MB  RSS / arrays  stderr")
    with tempfile.TemporaryDirectory(prefix="star-long-clip-") as folder:
        for num_frames in args.frames:
            clip = Path(folder) / f"long_{num_frames}.bvh"
            num_joints, _ = long_clip(num_frames, clip)
            for command in args.commands:
                r = run(command, clip, num_frames, num_joints)
                print(
                    f"{r['command']:<7}  {r['frames']:>6}  {r['exit']:>4}"
                    f"  {r['frames_per_s']:>8.0f}  {r['peak_rss_mb']:>11.0f}"
                    f"  {r['arrays_mb']:>9.1f}  {r['ratio']:>12.2f}"
                    f"  ({r['stderr_lines']} lines) {r['message']}",
                    flush=True,
                )


if __name__ == "__main__":
    main()
