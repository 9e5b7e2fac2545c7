"""Time forward kinematics + linear blend skinning: 120 frames x ~6k vertices on this CPU.

Uses Mousey (6,109 vertices) from ../shared/data when present, else a synthetic 6,000-vertex
mesh on the same skeleton size; prints one table (median of repeats), no threshold.

    python benchmarks/kinematics.py [--frames 120] [--repeats 10] [--threads N]
"""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

import numpy as np
import torch

from star_retarget.core import CANONICAL_PARENTS
from star_retarget.geometry import forward_kinematics, quat_normalize, skin

SHARED = Path(__file__).resolve().parents[1].parent / "shared" / "data"


def _mesh() -> tuple[str, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    path = SHARED / "mixamo" / "characters" / "Mousey.npz"
    if path.is_file():
        with np.load(path) as data:
            offsets = data["skeleton"].astype(np.float64)
            vertices = data["rest_vertices"] + offsets[0]
            weights = data["skinning_weights"]
        normals = np.random.default_rng(0).normal(size=vertices.shape)
        return "Mousey.npz", offsets, vertices, weights, normals
    rng = np.random.default_rng(0)
    offsets = rng.normal(size=(22, 3)) * 10
    weights = rng.random((6000, 22)) ** 8
    return (
        "synthetic",
        offsets,
        rng.normal(size=(6000, 3)) * 30,
        weights,
        rng.normal(size=(6000, 3)),
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=120)
    parser.add_argument("--repeats", type=int, default=10)
    parser.add_argument("--threads", type=int, default=torch.get_num_threads())
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    name, offsets, vertices, weights, normals = _mesh()
    g = torch.Generator().manual_seed(0)
    rows = []
    for dtype in (torch.float32, torch.float64):
        o, v, w = (torch.tensor(a, dtype=dtype) for a in (offsets, vertices, weights))
        n = torch.nn.functional.normalize(torch.tensor(normals, dtype=dtype), dim=-1)
        q = quat_normalize(torch.randn(args.frames, 22, 4, generator=g, dtype=dtype))
        _, bind = forward_kinematics(
            torch.zeros(22, 4, dtype=dtype) + q.new_tensor([1, 0, 0, 0]), o, CANONICAL_PARENTS
        )
        for with_normals in (False, True):
            times = {"fk": [], "lbs": []}
            for _ in range(args.repeats + 1):  # the first run warms up and is dropped
                t0 = time.perf_counter()
                rotations, positions = forward_kinematics(q, o, CANONICAL_PARENTS)
                t1 = time.perf_counter()
                skin(v, w, bind, rotations, positions, n if with_normals else None)
                t2 = time.perf_counter()
                times["fk"].append(t1 - t0)
                times["lbs"].append(t2 - t1)
            fk, lbs = (statistics.median(times[k][1:]) * 1e3 for k in ("fk", "lbs"))
            rows.append(
                (
                    str(dtype).removeprefix("torch."),
                    "yes" if with_normals else "no",
                    fk,
                    lbs,
                    fk + lbs,
                )
            )
    print(f"FK + LBS, {args.frames} frames x {len(vertices)} vertices ({name}), "
          f"{torch.get_num_threads()} threads, median of {args.repeats}")  # fmt: skip
    print(f"{'dtype':<8} {'normals':<8} {'FK ms':>8} {'LBS ms':>8} {'total ms':>9}")
    for dtype, nrm, fk, lbs, total in rows:
        print(f"{dtype:<8} {nrm:<8} {fk:>8.2f} {lbs:>8.2f} {total:>9.2f}")


if __name__ == "__main__":
    main()
