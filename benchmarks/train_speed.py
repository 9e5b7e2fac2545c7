"""Seconds of one full training step, split by part (issue 14's training-speed table).

The step of ``star train`` with the `code` preset (Decision 7), a batch of 16 x 60 frames and
Decision 4's sample counts (300 queries, 4000 references per limb), on the real training set:
data (the batch draw), network forward, and inside L_all: FK, skinning, the nearest-reference
search, each loss term; then backward and the optimiser. Times are inclusive: L_lp contains
its own FK, skinning and search, which are also listed on their own lines.

It also measures the one approximation of the training step, L_lp on ``lp_frames`` sampled
frames per item instead of all 60: the same poses scored exactly on all frames and by many
frame draws (an unbiased estimate: the mean of the draws should match).

    python benchmarks/train_speed.py [--steps 5] [--lp-frames 8] [--threads 2]
"""

from __future__ import annotations

import argparse
import statistics
import time
from collections import defaultdict
from collections.abc import Callable
from pathlib import Path

import torch

import star_retarget.losses.penetration as penetration
import star_retarget.losses.total as total
from star_retarget.data.clips import training_set
from star_retarget.data.protocol import load_benchmark
from star_retarget.data.training import TrainingData
from star_retarget.losses import loss_preset, retarget_loss
from star_retarget.model.config import ModelConfig
from star_retarget.model.pct import random_pct
from star_retarget.model.star import StarNet

DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data"
SECONDS: dict[str, list[float]] = defaultdict(list)


def _timed(name: str, function: Callable) -> Callable:
    def wrapper(*args, **kwargs):
        started = time.perf_counter()
        result = function(*args, **kwargs)
        SECONDS[name].append(time.perf_counter() - started)
        return result

    return wrapper


def _instrument() -> None:
    for module, names in (
        (total, ("constraint_loss", "temporal_consistency_loss", "joint_vector_loss",
                 "twist_loss", "limb_penetration_loss", "forward_kinematics")),
        (penetration, ("skin", "nearest_neighbor", "forward_kinematics")),
    ):  # fmt: skip
        for name in names:
            label = {"forward_kinematics": "FK", "skin": "skinning (L_lp)",
                     "nearest_neighbor": "nearest references"}.get(name, name)  # fmt: skip
            setattr(module, name, _timed(label, getattr(module, name)))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=5, help="timed steps (after 2 warm-up)")
    parser.add_argument("--lp-frames", type=int, default=8, help="0: L_lp on all 60 frames")
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument(
        "--matmul",
        choices=("float32", "bfloat16"),
        default="float32",
        help="precision of the network's linear layers (model.star.Linear)",
    )
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    losses = loss_preset("code")
    started = time.perf_counter()
    data = TrainingData(training_set(load_benchmark(), DATA), random_pct(0), losses, 8)
    print(f"data set: {len(data.train_clips)} clips, {time.perf_counter() - started:.0f} s to load")
    data.resample_limbs(torch.Generator().manual_seed(0))
    net = StarNet(ModelConfig())
    net.set_quat_stats(*data.stats)
    net.set_matmul_dtype(None if args.matmul == "float32" else torch.bfloat16)
    optimizer = torch.optim.Adam(net.parameters(), lr=1e-3, betas=(0.5, 0.999))
    generator = torch.Generator().manual_seed(0)
    items = torch.arange(16)
    lp_frames = args.lp_frames or None
    _instrument()
    for step in range(args.steps + 2):
        if step == 2:
            SECONDS.clear()
        t0 = time.perf_counter()
        batch = data.batch(generator, 16, 60, 0.5, lp_frames)
        t1 = time.perf_counter()
        q_a = batch.source.rotations
        q_b = net(q_a, batch.shape_a, batch.shape_b, batch.source.mask, items)
        t2 = time.perf_counter()
        loss, _ = retarget_loss(
            losses, q_b, q_a, batch.target_offsets, batch.source.offsets,
            batch.source.local_positions, data.penetration_groups(batch, items, "cpu"),
            batch.source.mask, batch.is_self,
        )  # fmt: skip
        t3 = time.perf_counter()
        optimizer.zero_grad()
        loss.backward()
        t4 = time.perf_counter()
        torch.nn.utils.clip_grad_norm_(net.parameters(), 25.0)
        optimizer.step()
        t5 = time.perf_counter()
        for name, seconds in (("data", t1 - t0), ("network forward", t2 - t1),
                              ("L_all (all terms)", t3 - t2), ("backward", t4 - t3),
                              ("optimiser", t5 - t4), ("step", t5 - t0)):  # fmt: skip
            SECONDS[name].append(seconds)
    print(f"\none training step, batch 16 x 60, code preset, lp_frames {lp_frames or 'all 60'},"
          f" {args.threads} threads, {args.matmul} matmuls, mean of {args.steps} steps"
          " (s per step):")  # fmt: skip
    order = ["data", "network forward", "L_all (all terms)", "FK", "skinning (L_lp)",
             "nearest references", "limb_penetration_loss", "constraint_loss",
             "temporal_consistency_loss", "joint_vector_loss", "twist_loss", "backward",
             "optimiser", "step"]  # fmt: skip
    for name in order:
        values = SECONDS.get(name, [])
        print(f"  {name:<28} {sum(values) / args.steps:7.3f}")

    # The bfloat16 products: the same weights and batch, L_all in full and in low precision.
    batch = data.batch(torch.Generator().manual_seed(1), 16, 60, 0.5, lp_frames)
    groups = data.penetration_groups(batch, items, "cpu")
    values = {}
    net.eval()  # no dropout: the two passes differ by the products' precision only
    for dtype in (None, torch.bfloat16):
        net.set_matmul_dtype(dtype)
        with torch.no_grad():
            q_b = net(batch.source.rotations, batch.shape_a, batch.shape_b, batch.source.mask)
        values[dtype], _ = retarget_loss(
            losses, q_b, batch.source.rotations, batch.target_offsets, batch.source.offsets,
            batch.source.local_positions, groups, batch.source.mask, batch.is_self,
        )  # fmt: skip
    net.set_matmul_dtype(None)
    net.train()
    full, low = values[None].item(), values[torch.bfloat16].item()
    print(f"\nL_all on one batch, same weights: float32 matmuls {full:.5f}, bfloat16 {low:.5f}"
          f" ({100 * (low - full) / full:+.3f} %)")  # fmt: skip

    # The frame-sampling approximation: exact L_lp on all frames vs sampled-frame estimates.
    batch = data.batch(torch.Generator().manual_seed(1), 16, 60, 0.0, None)
    with torch.no_grad():
        q_b = net(batch.source.rotations, batch.shape_a, batch.shape_b, batch.source.mask)
    only_lp = type(losses)(lambda_con=0, lambda_tc=0, lambda_j=0, lambda_twist=0)
    groups = data.penetration_groups(batch, items, "cpu")
    exact, _ = retarget_loss(only_lp, q_b, q_b, batch.target_offsets, batch.source.offsets,
                             batch.source.local_positions, groups, batch.source.mask)  # fmt: skip
    draws = []
    draw_generator = torch.Generator().manual_seed(2)
    for _ in range(40):
        frames = torch.stack([torch.randperm(60, generator=draw_generator)[: args.lp_frames or 60]
                              for _ in range(16)])  # fmt: skip
        sampled = [type(g)(g.items, g.mesh_offsets, g.samples, frames=frames[g.items])
                   for g in groups]  # fmt: skip
        value, _ = retarget_loss(
            only_lp, q_b, q_b, batch.target_offsets, batch.source.offsets,
            batch.source.local_positions, sampled, batch.source.mask,
        )  # fmt: skip
        draws.append(value.item())
    print(
        f"\nL_lp on the same 16 x 60 poses: all frames {exact.item():.4f} cm; "
        f"{args.lp_frames} sampled frames per item, 40 draws: mean {statistics.mean(draws):.4f}"
        f", sd {statistics.stdev(draws):.4f} cm"
    )


if __name__ == "__main__":
    main()
