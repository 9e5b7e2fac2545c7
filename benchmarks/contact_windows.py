"""The benchmark windows whose source has a hand contact, as a pairs CSV and a window list.

Issue 36 judges the contact term on "the benchmark windows whose source has a hand contact".
This finds them: every source clip of the Mixamo benchmark (``mixamo_v1.yaml``, all four
subsets) is posed on its own mesh, as ``star evaluate --self-contacts`` poses it, and a window
(Decision 12's 120-frame windows) has a hand contact when any of the hand pairs of
``metrics.self_contacts.CONTACT_PAIRS`` (hand-hand, hand-head, hand-torso, hand-thigh) touches
in one of its frames (``--pairs`` chooses others). It writes

- ``OUT/pairs.csv``: the pairs with such a window, for ``star evaluate --pairs``;
- ``OUT/windows.csv``: those windows (subset, source_motion, target_character, start, and the
  window's hand events: (frame, pair) counts), to pick them out of that run's windows.csv
  (``benchmarks/contact_report.py --windows``).

    python benchmarks/contact_windows.py --out runs/contact_windows [--pairs P,...] [--data DIR]
"""

from __future__ import annotations

import argparse
import csv
from pathlib import Path

import torch
from tqdm import tqdm

from star_retarget.bench.definition import benchmark_pairs, load_benchmark, write_pairs_csv
from star_retarget.data.self_contacts import ContactBodies, clip_self_contacts
from star_retarget.geometry.windows import window_starts
from star_retarget.io import load_character, load_motion
from star_retarget.io._atomic import atomic_write
from star_retarget.metrics.self_contacts import CONTACT_FRACTION, CONTACT_PAIRS

ROOT = Path(__file__).resolve().parents[1]
HAND_PAIRS = [pair.name for pair in CONTACT_PAIRS if "hand" in pair.name.split("-")[0]]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--data", type=Path, default=ROOT.parent / "shared" / "data")
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument(
        "--pairs", default=",".join(HAND_PAIRS), help="comma-separated pairs (default: the hands')"
    )
    args = parser.parse_args()
    names = [pair.name for pair in CONTACT_PAIRS]
    if unknown := sorted(set(args.pairs.split(",")) - set(names)):
        raise SystemExit(f"unknown pairs {unknown}; pairs: {', '.join(names)}")
    chosen_pairs = [names.index(name) for name in args.pairs.split(",")]
    benchmark = load_benchmark()
    pairs = [p for subset in benchmark_pairs(benchmark, args.data).values() for p in subset]
    bodies, characters, events = ContactBodies(), {}, {}
    sources = sorted({(p.source_motion, p.source_character) for p in pairs}, key=str)
    for motion_path, character_path in tqdm(sources, desc="source clips", unit="clip"):
        motion = load_motion(motion_path)
        if character_path is not None and character_path not in characters:
            characters[character_path] = load_character(character_path)
        character = None if character_path is None else characters[character_path]
        distances = clip_self_contacts(
            torch.tensor(motion.rotations), motion.skeleton, character, bodies, chosen_pairs
        )
        touching = distances[:, chosen_pairs] <= CONTACT_FRACTION * motion.skeleton.height_cm
        events[motion_path, character_path] = touching.sum(dim=1)  # (T,) hand events per frame
    chosen, rows = [], []
    for pair in pairs:
        per_frame = events[pair.source_motion, pair.source_character]
        found = False
        for start in window_starts(len(per_frame), benchmark.window_frames):
            count = int(per_frame[start : start + benchmark.window_frames].sum())
            if count:
                rows.append((pair.subset, pair.source_motion.resolve(),
                             pair.target_character.resolve(), start, count))  # fmt: skip
                found = True
        if found:
            chosen.append(pair)
    args.out.mkdir(parents=True, exist_ok=True)
    write_pairs_csv(chosen, args.out / "pairs.csv")
    with atomic_write(args.out / "windows.csv", "w") as stream:
        writer = csv.writer(stream, lineterminator="\n")
        writer.writerow(("subset", "source_motion", "target_character", "start", "hand_events"))
        writer.writerows(rows)
    print(f"{len(rows)} windows of {len(chosen)} pairs (of {len(pairs)}) have a hand contact:")
    for subset in sorted({p.subset for p in pairs}):
        print(f"  {subset}: {sum(r[0] == subset for r in rows)} windows")
    print(f"wrote {args.out / 'pairs.csv'} and {args.out / 'windows.csv'}")


if __name__ == "__main__":
    main()
