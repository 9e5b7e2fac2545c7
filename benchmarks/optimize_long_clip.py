"""``star retarget --method optimize`` on a long clip: seconds per 120 frames, peak RSS, progress.

Issue 15: optimize fits a long clip in overlapping 120-frame windows (``retarget/optimize.py``),
so its cost should grow linearly with the frames. This runs the real command, with stderr a
pipe (not a terminal, as under a batch system), on the first FRAMES of a long shared clip
(default Ortiz "Angry", 1,151 frames, onto Mousey) for each length given, and prints per
length: wall seconds of the whole command (start-up included), the optimisation's own seconds
(the command's summary line), seconds per 120 frames, peak RSS (``wait4``) and the progress
lines that logging wrote to the pipe (one per window, with the elapsed time and an ETA).

    nice -n 19 python benchmarks/optimize_long_clip.py [--frames 240 1151] [--clip PATH]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT.parent / "shared" / "data"
CLIP = DATA / "mixamo/motions/r2et_demo/Ortiz/Angry.bvh.gz"
TARGET = DATA / "mixamo/characters/Mousey.npz"


def run(clip: Path, num_frames: int, folder: Path) -> dict[str, object]:
    out = folder / f"optimize_{num_frames}.bvh"
    argv = [sys.executable, "-m", "star_retarget", "retarget", str(clip), "--target"]
    argv += [str(TARGET), "-o", str(out), "--method", "optimize", "--json"]
    argv += ["--frames", f"0:{num_frames}"]
    env = dict(os.environ, PYTHONPATH=str(ROOT / "src"))
    start = time.perf_counter()
    process = subprocess.Popen(
        argv, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )
    streams: dict[str, str] = {}
    readers = [
        threading.Thread(target=lambda k=k, f=f: streams.__setitem__(k, f.read()))
        for k, f in (("out", process.stdout), ("err", process.stderr))
    ]
    for reader in readers:
        reader.start()
    _, status, usage = os.wait4(process.pid, 0)  # wait4: this child's own peak RSS
    for reader in readers:
        reader.join()
    wall_s = time.perf_counter() - start
    stdout, stderr = streams["out"], streams["err"]
    if os.waitstatus_to_exitcode(status) != 0:
        raise SystemExit(f"star retarget failed on {num_frames} frames:\n{stderr}")
    summary = json.loads(stdout.splitlines()[-1])
    progress = [line for line in stderr.splitlines() if "ETA" in line]
    return {
        "frames": summary["frames"],
        "wall_s": wall_s,
        "optimize_s": summary["seconds"],
        "per_120_s": summary["seconds"] / (summary["frames"] / 120),
        "peak_rss_mb": usage.ru_maxrss / 1e3,  # kB on Linux
        "progress": progress,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, nargs="+", default=[240, 1151])
    parser.add_argument("--clip", type=Path, default=CLIP, help=f"default {CLIP.name}")
    args = parser.parse_args()
    print(f"clip {args.clip.name} onto {TARGET.name}, --method optimize, stderr a pipe")
    with tempfile.TemporaryDirectory(prefix="star-optimize-long-") as folder:
        for num_frames in args.frames:
            r = run(args.clip, num_frames, Path(folder))
            print(
                f"{r['frames']:>5} frames: {r['optimize_s']:.1f} s optimising"
                f" ({r['per_120_s']:.1f} s per 120 frames), {r['wall_s']:.1f} s wall,"
                f" peak RSS {r['peak_rss_mb']:.0f} MB, {len(r['progress'])} progress lines",
                flush=True,
            )
            for line in r["progress"]:
                print(f"    {line}")


if __name__ == "__main__":
    main()
