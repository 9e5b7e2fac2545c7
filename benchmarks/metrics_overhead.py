"""``star retarget --metrics``: what the metrics add to the command's own time.

Issue 34's line: on the 1,151-frame Ortiz "Angry" clip onto Mousey, the command with
``--metrics`` takes at most 1.5 x its time without (it printed 16 s without, 93 s with).
This runs the real command (a fresh process each time, stderr a pipe, the shape-code cache
warmed once first so that neither side pays PCT), alternating without / with ``--metrics``
for each method, and prints per run the wall seconds of the whole command, the retarget's
own seconds from its summary line, and per method the medians and the ratio with / without.

    nice -n -15 python benchmarks/metrics_overhead.py [--methods star copy] [--repeats 3]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT.parent / "shared" / "data"
CLIP = DATA / "mixamo/motions/r2et_demo/Ortiz/Angry.bvh.gz"
SOURCE = DATA / "mixamo/characters/Ortiz.npz"
TARGET = DATA / "mixamo/characters/Mousey.npz"
LINE = 1.5  # issue 34: with --metrics at most 1.5 x the time without


def run(method: str, metrics: bool, folder: Path, env: dict[str, str]) -> dict[str, float]:
    """One ``star retarget`` of the clip: wall seconds, and its summary's own seconds."""
    argv = [sys.executable, "-m", "star_retarget", "retarget", str(CLIP), "--source", str(SOURCE)]
    argv += ["--target", str(TARGET), "-o", str(folder / "out.bvh"), "--method", method]
    argv += ["--json", *(["--metrics"] if metrics else [])]
    start = time.perf_counter()
    done = subprocess.run(argv, env=env, capture_output=True, text=True)
    wall_s = time.perf_counter() - start
    if done.returncode != 0:
        raise SystemExit(f"star retarget --method {method} failed:\n{done.stderr}")
    summary = json.loads(done.stdout.splitlines()[-1])
    if metrics and summary["pen_pct"] is None:
        raise SystemExit("--metrics printed no Pen")
    return {"wall_s": wall_s, "retarget_s": summary["seconds"], "frames": summary["frames"]}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--methods", nargs="+", default=["star", "copy"])
    parser.add_argument("--repeats", type=int, default=3, help="pairs of runs per method")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory(prefix="star-metrics-") as folder:
        env = dict(os.environ, PYTHONPATH=str(ROOT / "src"), STAR_CACHE_DIR=folder)
        run("star", False, Path(folder), env)  # warms the shape-code cache of both meshes
        print(f"{CLIP.name} onto {TARGET.name}, {args.repeats} pairs per method")
        print(f"{'method':<14} {'run':>3} {'without s':>10} {'with s':>8} {'ratio':>6}")
        rows = []
        for method in args.methods:
            pairs = []
            for k in range(args.repeats):
                without = run(method, False, Path(folder), env)
                with_metrics = run(method, True, Path(folder), env)
                pairs.append((without["wall_s"], with_metrics["wall_s"]))
                own = f"retarget {without['retarget_s']:.1f} s, {without['frames']} frames"
                print(f"{method:<14} {k:>3} {pairs[-1][0]:>10.1f} {pairs[-1][1]:>8.1f}"
                      f" {pairs[-1][1] / pairs[-1][0]:>6.2f}  ({own})")  # fmt: skip
            medians = [statistics.median(p[i] for p in pairs) for i in (0, 1)]
            rows.append((method, *medians, medians[1] / medians[0]))
        print(f"\n{'method':<14} {'median without s':>16} {'median with s':>14} {'ratio':>6}"
              f"  line {LINE} x")  # fmt: skip
        for method, without_s, with_s, ratio in rows:
            verdict = "holds" if ratio <= LINE else "misses"
            print(f"{method:<14} {without_s:>16.1f} {with_s:>14.1f} {ratio:>6.2f}  {verdict}")


if __name__ == "__main__":
    main()
