"""Self-contacts on real Mixamo clips: does Mixamo's own retargeting (GT) keep them, and how
well does the proxy body agree with the real mesh?

For each clip (SAN's, 60 fps) and each source/GT rig pair: the source's contacts on its mesh,
scored against (1) the same motion exported onto the GT rig, on the GT's mesh (the benchmark's
GT row) and (2) the source clip on the proxy humanoid fitted to its skeleton instead of its
mesh (the body a mesh-less CMU or Bandai source gets). Prints a table and pooled ratios.

    PYTHONPATH=src python benchmarks/self_contacts.py [--clips N] [--data ../shared/data]
"""

from __future__ import annotations

import argparse
from pathlib import Path

from star_retarget.data.self_contacts import motion_self_contacts
from star_retarget.io import load_character, load_motion
from star_retarget.metrics.self_contacts import SelfContactScore, score_self_contacts

CLIPS = (
    "Praying", "Sitting Drinking", "Taking A Pill", "Great Sword Idle", "Rifle Turn",
    "Standing Torch Idle 02", "Defeat Idle", "Female Standing Pose", "Injured Stumble Idle",
    "Stroke Nodding", "Drunk Idle", "Disappointed",
)  # fmt: skip
RIGS = {"Kaya": "Kaya", "Aj": "AJ", "BigVegas": "Big_Vegas"}  # SAN rig -> character file
PAIRS = (("Kaya", "Aj"), ("Aj", "BigVegas"), ("BigVegas", "Kaya"))


def _fmt(x: float | None) -> str:
    return "-" if x is None else f"{x:.3f}"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", type=Path, default=Path("../shared/data"))
    parser.add_argument("--clips", type=int, default=len(CLIPS))
    args = parser.parse_args()
    mixamo = args.data / "mixamo"
    characters = {rig: load_character(mixamo / f"characters/{c}.npz") for rig, c in RIGS.items()}
    gt_total, proxy_total = SelfContactScore(), SelfContactScore()
    print("| clip | source -> GT | source contacts | GT recall | GT precision | GT gap cm |"
          " proxy recall | proxy precision |")  # fmt: skip
    print("|---|---|---|---|---|---|---|---|")
    mesh_cache: dict[tuple[str, str], object] = {}
    for clip in CLIPS[: args.clips]:
        for source_rig, gt_rig in PAIRS:
            paths = [mixamo / f"motions/san/{r}/{clip}.bvh.gz" for r in (source_rig, gt_rig)]
            if not all(p.is_file() for p in paths):
                continue
            source, gt = (load_motion(p) for p in paths)
            frames = min(source.num_frames, gt.num_frames)
            source, gt = source.slice(0, frames), gt.slice(0, frames)
            key = (clip, source_rig)
            if key not in mesh_cache:
                mesh_cache[key] = motion_self_contacts(source, characters[source_rig])
            on_mesh = mesh_cache[key]
            on_gt = motion_self_contacts(gt, characters[gt_rig])
            h_source, h_gt = source.skeleton.height_cm, gt.skeleton.height_cm
            kept = score_self_contacts(on_mesh, on_gt, h_source, h_gt)
            proxy = score_self_contacts(on_mesh, motion_self_contacts(source), h_source, h_source)
            gt_total, proxy_total = gt_total + kept, proxy_total + proxy
            print(f"| {clip} | {source_rig} -> {gt_rig} | {kept.source} | {_fmt(kept.recall)} "
                  f"| {_fmt(kept.precision)} | {_fmt(kept.gap_cm)} | {_fmt(proxy.recall)} "
                  f"| {_fmt(proxy.precision)} |", flush=True)  # fmt: skip
    print(f"\npooled: {gt_total.source} source (frame, pair) contacts; GT recall "
          f"{_fmt(gt_total.recall)}, precision {_fmt(gt_total.precision)}, gap on missed "
          f"{_fmt(gt_total.gap_cm)} cm; proxy vs mesh recall {_fmt(proxy_total.recall)}, "
          f"precision {_fmt(proxy_total.precision)}")  # fmt: skip


if __name__ == "__main__":
    main()
