"""``retarget.Stream``: frames per second, latency, and the difference to offline ``star``.

For each (window, latency) setting, every clip of --clips clips of Kaya's SAN folder (onto
Sporty_Granny, 60 fps) is pushed frame by frame through a ``Stream``; offline is
``--method star --option guard=false`` on the whole clip (one pass up to 240 frames, else
windows of 240 cross-faded; a stream applies a model's correction scale, not its guard).
Columns:

- frames/s: frames pushed over the seconds spent in ``push`` and ``flush``;
- per frame: the median and the 99th percentile of one ``push``;
- latency: latency_frames / fps plus the median compute time of a frame;
- difference to offline after the window fills (frames s >= window - latency - 1, the
  flushed ones included): the limb joints' rotation angle between the streamed and the
  offline Q_B, mean and max in degrees, and the largest |component| difference of Q_B.

    python benchmarks/stream_speed.py [--checkpoint FILE] [--clips 20] [--threads 1]
"""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

import torch

from star_retarget.core import LIMB_JOINTS
from star_retarget.geometry.representation import encode_motion
from star_retarget.io import load_character, load_motion
from star_retarget.retarget import RetargetRequest, Stream, build_method
from star_retarget.retarget.api import target_offsets
from star_retarget.retarget.stream import DEFAULT_LATENCY_FRAMES, DEFAULT_WINDOW_FRAMES

DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "mixamo"
SETTINGS = [
    (DEFAULT_WINDOW_FRAMES, DEFAULT_LATENCY_FRAMES),
    (DEFAULT_WINDOW_FRAMES, 0),
    (DEFAULT_WINDOW_FRAMES, 30),
    (120, DEFAULT_LATENCY_FRAMES),
]


def limb_angles_deg(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """(T, 22, 4) x2 -> (T, 10) rotation angle between a and b on the limb joints, degrees."""
    limbs = list(LIMB_JOINTS)
    dot = (a[:, limbs] * b[:, limbs]).sum(-1).abs().clamp(max=1.0)
    return torch.rad2deg(2.0 * torch.acos(dot))


def stream_clip(stream: Stream, q_a: torch.Tensor) -> tuple[torch.Tensor, list[float]]:
    """Q_B of a clip pushed frame by frame (then flushed), and each push's seconds."""
    out, seconds = [], []
    for frame in q_a:
        started = time.perf_counter()
        q_b = stream.push(frame)
        seconds.append(time.perf_counter() - started)
        if q_b is not None:
            out.append(q_b)
    started = time.perf_counter()
    tail = stream.flush()
    seconds[-1] += time.perf_counter() - started
    return torch.cat([torch.stack(out), tail]) if out else tail, seconds


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--checkpoint", type=Path)
    parser.add_argument("--clips", type=int, default=20)
    parser.add_argument("--threads", type=int, default=1)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    source = load_character(DATA / "characters" / "Kaya.npz")
    target = load_character(DATA / "characters" / "Sporty_Granny.npz")
    paths = sorted((DATA / "motions" / "san" / "Kaya").glob("*.bvh.gz"))[: args.clips]
    offline = build_method("star", args.checkpoint, {"guard": "false"})  # a stream has no guard
    clips = []
    for path in paths:
        motion = load_motion(path)
        encoded = encode_motion(motion)
        q_b = offline(RetargetRequest(encoded, source, target, target_offsets(encoded, target)))
        clips.append((encoded.rotations.float(), q_b.float(), motion.fps))
    frames = sum(q_a.shape[0] for q_a, _, _ in clips)
    fps = statistics.median(f for _, _, f in clips)
    print(f"CPU, {args.threads} threads; {len(clips)} clips, {frames} frames at {fps:.0f} fps")
    print(f"{'window':>6} {'latency':>7} {'frames/s':>9} {'median ms':>9} {'p99 ms':>7} "
          f"{'latency s':>9} {'mean deg':>8} {'max deg':>8} {'max |dQ|':>9}")  # fmt: skip
    for window, latency in SETTINGS:
        stream = Stream(source, target, args.checkpoint, window, latency)
        seconds, angles, components = [], [], []
        for q_a, q_b, _ in clips:
            streamed, per_push = stream_clip(stream, q_a)
            seconds += per_push
            full = slice(max(window - latency - 1, 0), None)
            if streamed[full].numel():
                angles.append(limb_angles_deg(streamed[full], q_b[full]).flatten())
                components.append((streamed[full] - q_b[full]).abs().max())
        per_frame = sorted(seconds)
        median_s = statistics.median(per_frame)
        p99_s = per_frame[int(0.99 * (len(per_frame) - 1))]
        angle = torch.cat(angles) if angles else torch.zeros(1)
        largest = max(components).item() if components else float("nan")
        print(f"{window:>6} {latency:>7} {len(seconds) / sum(seconds):>9.0f} "
              f"{median_s * 1e3:>9.2f} {p99_s * 1e3:>7.2f} {latency / fps + median_s:>9.3f} "
              f"{angle.mean():>8.3f} {angle.max():>8.3f} {largest:>9.2e}")  # fmt: skip


if __name__ == "__main__":
    main()
