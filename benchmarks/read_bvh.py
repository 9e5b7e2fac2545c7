"""Time reading the shared Mixamo BVH clips: raw parse and canonical load, per file.

Run: python benchmarks/read_bvh.py [DATA_ROOT] [--threads N]  (default ../shared/data)

Torch's intra-op threads cost more than they give on these small tensors when the machine
is busy; ``--threads 1`` shows the difference.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
import torch

from star_retarget import io


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("data_root", nargs="?", type=Path, default=Path("../shared/data"))
    parser.add_argument("--threads", type=int, default=None, help="torch.set_num_threads")
    args = parser.parse_args()
    if args.threads is not None:
        torch.set_num_threads(args.threads)
    motions = args.data_root / "mixamo" / "motions"
    paths = sorted([*motions.glob("san/*/*.bvh.gz"), *motions.glob("r2et_demo/*/*.bvh.gz")])
    io.load_motion(paths[0])  # warm-up: first torch calls pay one-off initialisation
    for label, canonical in (("raw", False), ("canonical", True)):
        seconds = []
        for path in paths:
            start = time.perf_counter()
            io.load_motion(path, canonical=canonical)
            seconds.append(time.perf_counter() - start)
        s = np.array(seconds)
        print(
            f"{label:<9} {len(s)} files, torch threads {torch.get_num_threads()}: "
            f"mean {s.mean():.4f} s, median {np.median(s):.4f} s, max {s.max():.4f} s"
        )


if __name__ == "__main__":
    main()
