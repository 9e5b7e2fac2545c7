"""Does Mixamo's own retargeting (the benchmark's GT) keep the source's self-contacts?

Issue 36 takes "the GT row keeps most of its contacts" as the metric's sanity check. This
measures it where Mixamo gives the same clip on several characters: the SAN raw rigs Aj, Kaya
and BigVegas, on the clips of the shared data whose names promise hand contacts. For every
ordered (source, target) pair of them, each clip is posed on its own character's mesh
(``data.self_contacts.motion_self_contacts``), and the source's contact events (frame, pair)
of the chosen pairs are compared with the target's on Mixamo's clip, at the metric's threshold
(``metrics.self_contacts.CONTACT_FRACTION`` of each one's height): recall = events on both /
events of the source. Beside it, a skeleton-level fact that needs no mesh: the median distance
between the two hand joints over the clip, per rig.

    python benchmarks/gt_contacts.py [--pairs left_hand-right_hand,left_hand-torso,...]
"""

from __future__ import annotations

import argparse
import statistics
from pathlib import Path

import torch

from star_retarget.core import CANONICAL_JOINTS, CANONICAL_PARENTS
from star_retarget.data.self_contacts import motion_self_contacts
from star_retarget.geometry import forward_kinematics
from star_retarget.io import load_character, load_motion
from star_retarget.metrics.self_contacts import CONTACT_FRACTION, CONTACT_PAIRS

DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "mixamo"
RIGS = {"Aj": "AJ", "Kaya": "Kaya", "BigVegas": "Big_Vegas"}
CLIPS = ("Praying", "Sitting Drinking", "Taking A Pill", "Great Sword Idle", "Rifle Block",
         "Rifle Turn")  # fmt: skip
HANDS = (CANONICAL_JOINTS.index("LeftHand"), CANONICAL_JOINTS.index("RightHand"))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    names = [p.name for p in CONTACT_PAIRS]
    parser.add_argument("--pairs", default="left_hand-right_hand", help="comma-separated pairs")
    args = parser.parse_args()
    wanted = [names.index(n) for n in args.pairs.split(",")]
    distances, hand_gap = {}, {}
    for rig, character in RIGS.items():
        mesh = load_character(DATA / "characters" / f"{character}.npz")
        for clip in CLIPS:
            motion = load_motion(DATA / "motions" / "san" / rig / f"{clip}.bvh.gz")
            height = motion.skeleton.height_cm
            distances[rig, clip] = motion_self_contacts(motion, mesh)[:, wanted] <= (
                CONTACT_FRACTION * height
            )
            _, joints = forward_kinematics(torch.tensor(motion.rotations),
                                           torch.tensor(motion.skeleton.offsets_cm),
                                           CANONICAL_PARENTS)  # fmt: skip
            hand_gap[rig, clip] = float((joints[:, HANDS[0]] - joints[:, HANDS[1]]).norm(dim=-1)
                                        .median())  # fmt: skip
    print(f"pairs: {args.pairs}; clips: {', '.join(CLIPS)}\n")
    print("| source -> GT target | source events | recall |")
    print("|---|---|---|")
    for source in RIGS:
        for target in RIGS:
            if source == target:
                continue
            both = events = 0
            for clip in CLIPS:
                ours, theirs = distances[source, clip], distances[target, clip]
                if len(ours) == len(theirs):  # GT has the source's frames (the protocol's rule)
                    both += int((ours & theirs).sum())
                    events += int(ours.sum())
            recall = f"{both / events:.2f}" if events else "–"
            print(f"| {source} -> {RIGS[target]} | {events} | {recall} |")
    print("\n| clip | " + " | ".join(f"{r} hand gap cm" for r in RIGS) + " |")
    print("|---|" + "---|" * len(RIGS))
    for clip in CLIPS:
        print(f"| {clip} | " + " | ".join(f"{hand_gap[r, clip]:.1f}" for r in RIGS) + " |")
    medians = {r: statistics.median(hand_gap[r, c] for c in CLIPS) for r in RIGS}
    print("\nmedian over clips: " + ", ".join(f"{r} {v:.1f} cm" for r, v in medians.items()))


if __name__ == "__main__":
    main()
