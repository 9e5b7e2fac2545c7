"""Time the networks on this CPU: StarNet (Decision 3) and the PCT shape encoder (Decision 9).

Prints one table (median of repeats), no threshold:
- StarNet forward + backward in training mode at the training batch (16 x 60 frames), and
  forward alone; inference on one 120-frame clip (eval, no grad).
- PCT: one character's 1024 points drawn and encoded (the packaged weights when present).
- The floor of a training step on this CPU: the floating-point operations of the network's
  matrix products in one forward + backward (counted by ``torch.profiler``), the seconds the
  step spends in them, and the least they could take at this CPU's rate on one large product
  of the network's own width (the rate MKL reaches when a product is not small).
- With ``--float16``: the largest feature difference between the packaged float16 weights
  and the float32 copy ``FILE`` of the same run, over the characters in ../shared/data.

    python benchmarks/model_speed.py [--repeats 5] [--threads N] [--float16 FILE]
"""

from __future__ import annotations

import argparse
import statistics
import time
from collections.abc import Callable
from pathlib import Path

import torch
from torch.profiler import ProfilerActivity, profile

from star_retarget.io import load_character
from star_retarget.model import ModelConfig, StarNet
from star_retarget.model.file import load_pct
from star_retarget.model.pct import encode_shape, random_pct, shape_points

SHARED = Path(__file__).resolve().parents[1].parent / "shared" / "data"
CHARACTERS = SHARED / "mixamo" / "characters"


def _median_s(fn: Callable[[], object], repeats: int) -> float:
    fn()  # warm-up
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def _vertices(name: str) -> tuple[str, torch.Tensor]:
    path = CHARACTERS / f"{name}.npz"
    if path.is_file():
        return path.name, torch.tensor(load_character(path).rest_vertices_cm, dtype=torch.float32)
    return "synthetic 6,000 vertices", torch.rand(6000, 3) * 180.0


def _product_floor(step: Callable[[], None], repeats: int) -> str:
    """GFLOP of the matrix products in one ``step``, the seconds spent in them, and the
    seconds they would take at the rate of one large product (21,120 x 128 by 128 x 384:
    the training batch's tokens through the fused width's qkv layer)."""
    products = ("aten::mm", "aten::addmm", "aten::bmm")
    with profile(activities=[ProfilerActivity.CPU], with_flops=True) as prof:
        for _ in range(repeats):
            step()
    events = [e for e in prof.key_averages() if e.key in products]
    flops = sum(e.flops for e in events) / repeats
    spent = sum(e.self_cpu_time_total for e in events) / repeats / 1e6
    a, w = torch.randn(21120, 128), torch.randn(384, 128)
    seconds = _median_s(lambda: torch.nn.functional.linear(a, w), 3 * repeats)
    rate = 2 * a.shape[0] * a.shape[1] * w.shape[0] / seconds
    return (
        f"matrix products of one forward + backward, 16 x 60: {flops / 1e9:.1f} GFLOP, "
        f"{spent:.3f} s in them ({flops / spent / 1e9:.0f} GFLOP/s, profiled); "
        f"at one large product's {rate / 1e9:.0f} GFLOP/s they would take {flops / rate:.3f} s"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--threads", type=int, default=None, help="torch threads")
    parser.add_argument("--float16", type=Path, help="float32 weights of the packaged run")
    args = parser.parse_args()
    if args.threads:
        torch.set_num_threads(args.threads)
    torch.manual_seed(0)
    rows = []

    net = StarNet(ModelConfig())
    q = torch.nn.functional.normalize(torch.randn(16, 60, 22, 4), dim=-1)
    shape = torch.randn(16, 1024)
    net.train()
    rows.append(
        (
            "StarNet forward, train mode, 16 x 60",
            _median_s(lambda: net(q, shape, shape), args.repeats),
        )
    )

    def step() -> None:
        net.zero_grad(set_to_none=True)
        net(q, shape, shape).square().sum().backward()

    rows.append(("StarNet forward + backward, 16 x 60", _median_s(step, args.repeats)))
    floor = _product_floor(step, args.repeats)
    net.eval()
    q1, s1 = q[:1].repeat(1, 2, 1, 1), shape[:1]
    with torch.no_grad():
        rows.append(
            ("StarNet inference, 1 x 120", _median_s(lambda: net(q1, s1, s1), args.repeats))
        )

    try:
        pct, metadata = load_pct()
        weights = f"packaged, val acc {metadata.get('val_acc')}"
    except ValueError:
        pct, weights = random_pct(0), "random init"
    name, vertices = _vertices("Ortiz")
    g = torch.Generator().manual_seed(0)
    rows.append(
        (
            f"PCT encode one character ({name}, {weights})",
            _median_s(lambda: encode_shape(pct, shape_points(vertices, g)), args.repeats),
        )
    )
    print(f"torch {torch.__version__}, {torch.get_num_threads()} threads")
    for label, seconds in rows:
        print(f"{label:<60} {seconds * 1000:9.1f} ms")
    print(floor)

    if args.float16 is not None:
        pct32, _ = load_pct(args.float16)
        worst = (0.0, 0.0, "")
        for path in sorted(CHARACTERS.glob("*.npz")):
            points = shape_points(
                torch.tensor(load_character(path).rest_vertices_cm, dtype=torch.float32),
                torch.Generator().manual_seed(0),
            )
            f16, f32 = encode_shape(pct, points), encode_shape(pct32, points)
            diff = (f16 - f32).abs().max().item()
            if diff > worst[0]:
                worst = (diff, f32.abs().max().item(), path.stem)
        print(
            f"float16 vs float32 weights: max |feature difference| {worst[0]:.2e} "
            f"({worst[2]}, whose largest |feature| is {worst[1]:.3f})"
        )


if __name__ == "__main__":
    main()
