"""ONNX (onnxruntime) against PyTorch inference of the STaR network on a 120-frame clip.

Two rows, each the median of --repeats timed calls after --warmup untimed ones, on the CPU
with --threads threads for both runtimes:

- network: the retarget network alone, (q_a, shape_a, shape_b) -> q_b, on one 120-frame
  window of a real clip (Kaya's "Baseball Pitching" onto Sporty_Granny);
- method: ``--method star``'s whole call per clip (shape codes cached, window split, float64
  in and out), ``runtime=torch`` against ``runtime=onnxruntime``.

The ratio is PyTorch's median over onnxruntime's (above 1: onnxruntime is faster). It also
prints the largest |Q_B difference| between the two. The graph is exported once, first
(its seconds are printed, not counted). The model is the packaged one unless --checkpoint
names another.

    python benchmarks/onnx_speed.py [--checkpoint FILE] [--threads 2] [--repeats 50]
"""

from __future__ import annotations

import argparse
import statistics
import time
from collections.abc import Callable
from pathlib import Path

import torch

from star_retarget.geometry.representation import encode_motion
from star_retarget.io import load_character, load_motion
from star_retarget.model.onnx_export import retarget_onnx
from star_retarget.retarget import RetargetRequest, build_method
from star_retarget.retarget.api import target_offsets
from star_retarget.retarget.onnx_runtime import onnx_session
from star_retarget.retarget.star import _Network

DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "mixamo"
FRAMES = 120


def _median_s(call: Callable[[], object], warmup: int, repeats: int) -> float:
    for _ in range(warmup):
        call()
    times = []
    for _ in range(repeats):
        started = time.perf_counter()
        call()
        times.append(time.perf_counter() - started)
    return statistics.median(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--checkpoint", type=Path)
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--warmup", type=int, default=5)
    parser.add_argument("--repeats", type=int, default=50)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    source = load_character(DATA / "characters" / "Kaya.npz")
    target = load_character(DATA / "characters" / "Sporty_Granny.npz")
    motion = load_motion(DATA / "motions" / "san" / "Kaya" / "Baseball Pitching.bvh.gz")
    clip = encode_motion(motion.slice(0, FRAMES))
    request = RetargetRequest(clip, source, target, target_offsets(clip, target))

    network = _Network(args.checkpoint, torch.device("cpu"))
    net = network.model.net
    started = time.perf_counter()
    session = onnx_session(retarget_onnx(net), args.threads)
    export_s = time.perf_counter() - started
    q_a = clip.rotations.float()[None]
    shape_a = network.shape_code(source)[None]
    shape_b = network.shape_code(target)[None]
    feeds = {"q_a": q_a.numpy(), "shape_a": shape_a.numpy(), "shape_b": shape_b.numpy()}

    def torch_net() -> torch.Tensor:
        with torch.inference_mode():
            return net(q_a, shape_a, shape_b)

    def onnx_net() -> torch.Tensor:
        return torch.from_numpy(session.run(None, feeds)[0])

    methods = {
        runtime: build_method("star", args.checkpoint, {"runtime": runtime})
        for runtime in ("torch", "onnxruntime")
    }
    rows = [
        ("network", torch_net, onnx_net),
        ("method", lambda: methods["torch"](request), lambda: methods["onnxruntime"](request)),
    ]
    print(f"CPU, {args.threads} threads, {FRAMES} frames; ONNX export {export_s:.1f} s (not timed)")
    print(f"{'row':<8} {'torch ms':>9} {'onnxrt ms':>10} {'ratio':>6} {'max |dQ_B|':>11}")
    for name, with_torch, with_onnx in rows:
        torch_s = _median_s(with_torch, args.warmup, args.repeats)
        onnx_s = _median_s(with_onnx, args.warmup, args.repeats)
        difference = (with_torch().double() - with_onnx().double()).abs().max().item()
        print(f"{name:<8} {torch_s * 1e3:>9.2f} {onnx_s * 1e3:>10.2f} "
              f"{torch_s / onnx_s:>6.2f} {difference:>11.2e}")  # fmt: skip


if __name__ == "__main__":
    main()
