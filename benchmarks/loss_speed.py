"""Forward + backward time per iteration of L_lp vs R2ET's L_sdf (Decision 10, issue 4).

Paper sizes: batch 16 x 60 frames, N_l = 400 limb queries per limb for every loss, L_lp with
N_l^r = 500 / 1000 / 2000 / 4000 references per limb. L_sdf and L_sdf w/ limb do not depend
on N_l^r (they build hulls of the whole body), so they are timed once per device and every
row's ratio divides by the same L_sdf time. Runs on CPU, and on CUDA when a GPU is present.

The target is a real character and real rotations from ../shared/data when present (Kaya
and windows of its SAN "Baseball Pitching" clip), else a synthetic box character with
random rotations. The table is printed last.

    python benchmarks/loss_speed.py                      # paper sizes, every device
    python benchmarks/loss_speed.py --threads 1 --repeats 3
"""

from __future__ import annotations

import argparse
import statistics
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import torch

from star_retarget.core import CANONICAL_PARENTS, LIMBS
from star_retarget.geometry import euler_to_quat
from star_retarget.losses import limb_penetration_loss, sample_limb_vertices, sdf_loss
from star_retarget.losses.sdf import SDF_LIMBS

DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "mixamo"


def _real_target(batch: int, frames: int):
    """(character arrays, (B, T, 22, 4) rotations) from the shared data, or None."""
    from star_retarget.io import load_character, load_motion

    character_path = DATA / "characters" / "Kaya.npz"
    clip_path = DATA / "motions" / "san" / "Kaya" / "Baseball Pitching.bvh.gz"
    if not (character_path.is_file() and clip_path.is_file()):
        return None
    character = load_character(character_path)
    rotations = torch.tensor(load_motion(clip_path).rotations)  # (T_clip, 22, 4)
    # Windows with evenly spread starts: real poses, distinct per batch item.
    starts = np.linspace(0, rotations.shape[0] - frames, batch).astype(int)
    windows = torch.stack([rotations[s : s + frames] for s in starts])
    arrays = (
        character.rest_vertices_cm,
        character.rest_vertex_normals,
        character.skinning_weights,
        character.vertex_part,
        character.skeleton.offsets_cm,
    )
    return "Kaya (real, Baseball Pitching)", arrays, windows


def _synthetic_target(batch: int, frames: int):
    """A box per canonical joint along the rest skeleton, random small rotations."""
    gen = torch.Generator().manual_seed(0)
    offsets = np.zeros((22, 3))
    offsets[0] = (0, 95, 0)
    offsets[1:6] = (0, 10, 0)
    for j, sign in ((6, 1), (10, -1)):
        offsets[j : j + 4] = [(sign * 9, -5, 0), (0, -42, 0), (0, -40, 0), (0, -6, 12)]
    for j, sign in ((14, 1), (18, -1)):
        offsets[j : j + 4] = [
            (sign * 4, 8, 0),
            (sign * 12, 0, 0),
            (sign * 27, 0, 0),
            (sign * 25, 0, 0),
        ]
    positions = np.zeros((22, 3))
    for j, p in enumerate(CANONICAL_PARENTS):
        positions[j] = offsets[j] + (positions[p] if p >= 0 else 0)
    per_joint = 400
    vertices = np.concatenate(
        [positions[j] + 4.0 * torch.randn(per_joint, 3, generator=gen).numpy() for j in range(22)]
    )
    normals = vertices - np.repeat(positions, per_joint, axis=0)
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    part = np.repeat(np.arange(22), per_joint)
    weights = np.eye(22)[part]
    angles = 0.3 * torch.randn(batch, frames, 22, 3, generator=gen, dtype=torch.float64)
    rotations = euler_to_quat(angles, "XYZ")
    return "synthetic boxes", (vertices, normals, weights, part, offsets), rotations


def _time(
    step: Callable[[], torch.Tensor], repeats: int, device: torch.device, warmup: int = 1
) -> float:
    """Median seconds of ``repeats`` forward + backward passes after ``warmup`` passes."""
    times = []
    for k in range(repeats + warmup):
        if device.type == "cuda":
            torch.cuda.synchronize(device)
        start = time.perf_counter()
        step().backward()
        if device.type == "cuda":
            torch.cuda.synchronize(device)
        if k >= warmup:
            times.append(time.perf_counter() - start)
    return statistics.median(times)


def run_device(device: torch.device, args: argparse.Namespace) -> list[tuple]:
    """Rows (device, N_l^r, lp s, sdf full-grid s, sdf culled s, sdf w/ limb culled s)."""
    target = None if args.synthetic else _real_target(args.batch, args.frames)
    name, arrays, rotations = target or _synthetic_target(args.batch, args.frames)
    vertices, normals, weights, part, offsets_np = arrays
    dtype = torch.float32
    offsets = torch.tensor(offsets_np, dtype=dtype, device=device)
    rotations = rotations.to(device, dtype)
    vertex_part = np.asarray(part)
    all_parts = tuple(range(22))
    groups = {
        limb.name: (
            np.flatnonzero(np.isin(vertex_part, limb.query_parts)),
            np.flatnonzero(
                np.isin(vertex_part, [p for p in all_parts if p not in limb.excluded_parts])
            ),
        )
        for limb in LIMBS
    }
    gen = torch.Generator().manual_seed(0)
    print(
        f"[{device}] target: {name}, B={args.batch} T={args.frames} N_l={args.queries}", flush=True
    )

    def query(q: torch.Tensor) -> torch.Tensor:
        return q.clone().requires_grad_(True)

    sdf_args = (
        offsets,
        CANONICAL_PARENTS,
        torch.tensor(vertices, dtype=dtype, device=device),
        torch.tensor(weights, dtype=dtype, device=device),
        torch.tensor(vertex_part, device=device),
    )
    sdf_queries = []
    for parts in SDF_LIMBS:  # the same N_l limb queries as L_lp (Decision 10)
        idx = np.flatnonzero(np.isin(vertex_part, parts))
        pick = torch.randint(len(idx), (args.queries,), generator=gen).numpy()
        sdf_queries.append(torch.tensor(idx[pick], device=device))
    # (with_limb, cull_grid): the full-grid plain L_sdf is Decision 10 / [R] literally; the
    # culled variants give the same loss faster (exact bounding-box culling).
    variants = ((False, False), (False, True), (True, True))
    times_sdf = {}
    for with_limb, cull in variants:

        def step(w: bool = with_limb, c: bool = cull, q: torch.Tensor = rotations) -> torch.Tensor:
            return sdf_loss(query(q), *sdf_args, sdf_queries, with_limb=w, cull_grid=c)

        step(q=rotations[:1, :1]).backward()  # warm-up on one frame: a full pass takes long
        times_sdf[with_limb, cull] = _time(step, args.sdf_repeats, device, warmup=0)
        label = f"L_sdf{' w/ limb' if with_limb else ''}{' (culled)' if cull else ' (full grid)'}"
        print(f"[{device}] {label}: {times_sdf[with_limb, cull]:.3f} s", flush=True)
    rows = []
    for num_refs in args.references:
        samples = sample_limb_vertices(
            vertices, normals, weights, groups, gen, args.queries, num_refs, dtype, device
        )
        t_lp = _time(
            lambda s=samples: limb_penetration_loss(
                query(rotations), offsets, CANONICAL_PARENTS, s
            ),
            args.repeats,
            device,
        )
        print(f"[{device}] L_lp N_l^r={num_refs}: {t_lp:.3f} s", flush=True)
        rows.append((str(device), num_refs, t_lp) + tuple(times_sdf[v] for v in variants))
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--batch", type=int, default=16)
    parser.add_argument("--frames", type=int, default=60)
    parser.add_argument("--queries", type=int, default=400, help="N_l per limb, every loss")
    parser.add_argument("--references", type=int, nargs="+", default=[500, 1000, 2000, 4000])
    parser.add_argument("--repeats", type=int, default=3, help="timed L_lp passes (median)")
    parser.add_argument("--sdf-repeats", type=int, default=1, help="timed L_sdf passes (median)")
    parser.add_argument("--threads", type=int, default=None, help="torch CPU threads")
    parser.add_argument("--synthetic", action="store_true", help="ignore ../shared/data")
    parser.add_argument("--cpu-only", action="store_true")
    args = parser.parse_args()
    if args.threads is not None:
        torch.set_num_threads(args.threads)
    devices = [torch.device("cpu")]
    if torch.cuda.is_available() and not args.cpu_only:
        devices.append(torch.device("cuda"))
    rows = [row for device in devices for row in run_device(device, args)]
    print(
        f"\nforward + backward seconds per iteration, B={args.batch} x T={args.frames}, "
        f"N_l={args.queries} per limb, torch threads={torch.get_num_threads()}"
    )
    header = (
        f"{'device':6s} {'N_l^r':>5s} {'L_lp':>7s} {'L_sdf':>7s} {'L_sdf':>7s} {'w/ limb':>7s}"
        f" {'L_sdf/L_lp':>10s} {'L_sdf/L_lp':>10s} {'w/ limb/L_lp':>12s}"
    )
    print(header)
    print(
        f"{'':6s} {'':5s} {'':7s} {'full':>7s} {'culled':>7s} {'culled':>7s} {'full':>10s}"
        f" {'culled':>10s} {'culled':>12s}"
    )
    print("-" * len(header))
    for device, num_refs, t_lp, t_full, t_culled, t_limb in rows:
        print(
            f"{device:6s} {num_refs:5d} {t_lp:7.2f} {t_full:7.2f} {t_culled:7.2f} {t_limb:7.2f}"
            f" {t_full / t_lp:10.1f} {t_culled / t_lp:10.1f} {t_limb / t_lp:12.1f}"
        )


if __name__ == "__main__":
    main()
