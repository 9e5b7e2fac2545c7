"""CPU cost of one benchmark window per target: skinning, nearest-neighbour search, phi.

Run: python benchmarks/evaluate_speed.py [--data ../shared/data] [--threads 2]
Prints wall and process CPU seconds per 120-frame window (CPU time is what a loaded machine
cannot inflate; wall ≈ CPU / threads on an idle one).
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import torch

from star_retarget.bench.definition import Pair
from star_retarget.bench.runner import Runner

TARGETS = ("AJ", "Big_Vegas", "Kaya", "Castle_Guard", "Sporty_Granny", "Mousey", "Man", "Ortiz")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", type=Path, default=Path("../shared/data"))
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--search", choices=("kdtree", "brute"), default="kdtree")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    mixamo = args.data / "mixamo"
    clip = mixamo / "motions/r2et_demo/Mousey/Salsa Dancing.bvh.gz"  # 270 frames: 3 windows
    runner = Runner(["copy"], fps=60.0)
    runner._clip(clip)
    for name in TARGETS:
        pair = Pair("speed", clip, None, mixamo / f"characters/{name}.npz")
        runner._target(pair.target_character)
        wall, cpu = time.perf_counter(), time.process_time()
        result = runner.run(pair)
        windows = len(result.methods["copy"])
        wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
        print(
            f"{name:14s} V={runner._target(pair.target_character).rest_vertices.shape[0]:6d} "
            f"wall {wall / windows:6.2f} s/window  cpu {cpu / windows:6.2f} s/window"
        )


if __name__ == "__main__":
    main()
