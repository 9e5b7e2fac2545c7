"""Exact nearest-reference search for Pen: scipy's cKDTree against pykdtree, on real limb sets.

Run: OMP_NUM_THREADS=1 python benchmarks/nearest_speed.py [--data D] [--characters Ortiz,AJ]
For each character, one 120-frame window of Mousey's Salsa Dancing is skinned (as the
benchmark runner does) and every limb's queries are searched in a fresh tree per frame and
limb, and by the pure-torch brute force on the first --brute-frames frames. Prints
single-thread CPU ms per frame (all four limbs, fastest of --repeats), the ratio to
cKDTree, and the share of neighbour indices equal to cKDTree's (float32 brute force may
break near ties otherwise).
"""

from __future__ import annotations

import argparse
import os
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import torch
from pykdtree.kdtree import KDTree
from scipy.spatial import cKDTree

from star_retarget.bench.runner import Runner
from star_retarget.geometry.nearest import nearest_neighbor

Search = Callable[[np.ndarray, np.ndarray], np.ndarray]


def _brute(refs: np.ndarray, queries: np.ndarray) -> np.ndarray:
    """The pure-torch search the loss uses on CUDA, here in float32 on the CPU."""
    as_float = [torch.from_numpy(x).to(torch.float32)[None] for x in (queries, refs)]
    return nearest_neighbor(*as_float, search="brute")[0][0].numpy()


def _searches() -> dict[str, Search]:
    searches: dict[str, Search] = {
        "scipy cKDTree": lambda refs, queries: cKDTree(
            refs, balanced_tree=False, compact_nodes=False
        ).query(queries, k=1)[1],
    }
    for leaf in (8, 16, 32):
        searches[f"pykdtree leaf {leaf}"] = lambda refs, queries, leaf=leaf: KDTree(
            refs, leafsize=leaf
        ).query(queries, k=1)[1]
    searches["torch brute force"] = _brute
    return searches


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", type=Path, default=Path("../shared/data"))
    parser.add_argument("--characters", default="Ortiz,Man,AJ")
    parser.add_argument("--brute-frames", type=int, default=10, help="frames for brute force")
    parser.add_argument("--repeats", type=int, default=3, help="the fastest repeat is printed")
    args = parser.parse_args()
    torch.set_num_threads(1)
    threads = os.environ.get("OMP_NUM_THREADS", "all cores")
    print(f"pykdtree OpenMP threads: {threads} (OMP_NUM_THREADS=1 compares one thread)")
    mixamo = args.data / "mixamo"
    clip = mixamo / "motions/r2et_demo/Mousey/Salsa Dancing.bvh.gz"
    runner = Runner(["copy"])
    rotations = runner._clip(clip).tensors.rotations[:120]
    print(f"{'character':14s} {'search':18s} {'ms/frame':>9s} {'ratio':>6s} {'same idx':>9s}")
    for name in args.characters.split(","):
        target = runner._target(mixamo / f"characters/{name}.npz")
        lbs = torch.tensor(target.character.skeleton.offsets_cm)
        lbs[0] = 0.0
        vertices, _ = runner._skin(target, rotations, lbs)
        frames = vertices.to(torch.float64).numpy()
        groups = [(q.numpy(), r.numpy()) for q, r in target.limb_groups]
        expected: list[list[np.ndarray]] = []
        base_ms = 0.0
        for label, search in _searches().items():
            used = frames[: args.brute_frames] if search is _brute else frames
            times = []
            for _ in range(args.repeats):
                start = time.process_time()
                found = [
                    [search(frame[ref], frame[query]) for query, ref in groups] for frame in used
                ]
                times.append(time.process_time() - start)
            ms = min(times) / len(used) * 1e3
            if not expected:
                expected, base_ms = found, ms
            same = np.mean(
                [
                    np.mean(a == b)
                    for frame_found, frame_expected in zip(found, expected, strict=False)
                    for a, b in zip(frame_found, frame_expected, strict=True)
                ]
            )
            print(f"{name:14s} {label:18s} {ms:9.2f} {ms / base_ms:6.2f} {100 * same:8.3f}%")


if __name__ == "__main__":
    main()
