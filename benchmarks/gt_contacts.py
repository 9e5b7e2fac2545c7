"""Does Mixamo's own retargeting (the benchmark's GT) keep the source's self-contacts?

Issue 36 takes "the GT row keeps most of its contacts" as the metric's sanity check. This
measures it where Mixamo gives the same clip on several characters: the SAN raw rigs Aj, Kaya
and BigVegas, on the clips of the shared data whose names promise hand contacts. For every
ordered (source, target) pair of them, each clip is posed on its own character's mesh
(``data.self_contacts.motion_self_contacts``), and the source's contact events (frame, pair)
of the chosen pairs are compared with the target's on Mixamo's clip, at the metric's threshold
(``metrics.self_contacts.CONTACT_FRACTION`` of each one's height): recall = events on both /
events of the source. Beside it, a skeleton-level fact that needs no mesh: the median distance
between the two hand joints over the clip, per rig. Last, why: on every clip the rigs share,
the share of frames whose arm joints (shoulders to hands) have the same local rotations on
both rigs, within 0.01 degrees. Where they do, Mixamo's clip is Copy for the arms, and its
hands meet only where the two bodies' proportions let them.

    python benchmarks/gt_contacts.py [--pairs left_hand-right_hand,left_hand-torso,...]
"""

from __future__ import annotations

import argparse
import statistics
from pathlib import Path

import torch

from star_retarget import rig as rigs
from star_retarget.core import CANONICAL_JOINTS, CANONICAL_PARENTS
from star_retarget.data.self_contacts import motion_self_contacts
from star_retarget.geometry import forward_kinematics
from star_retarget.geometry.quat import quat_angle, quat_conjugate, quat_mul
from star_retarget.io import load_character, load_motion
from star_retarget.metrics.self_contacts import CONTACT_FRACTION, CONTACT_PAIRS

DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "mixamo"
RIGS = {"Aj": "AJ", "Kaya": "Kaya", "BigVegas": "Big_Vegas"}
CLIPS = ("Praying", "Sitting Drinking", "Taking A Pill", "Great Sword Idle", "Rifle Block",
         "Rifle Turn")  # fmt: skip
HANDS = (CANONICAL_JOINTS.index("LeftHand"), CANONICAL_JOINTS.index("RightHand"))
ARMS = [CANONICAL_JOINTS.index(f"{side}{part}") for side in ("Left", "Right")
        for part in ("Shoulder", "Arm", "ForeArm", "Hand")]  # fmt: skip
SAME_DEG = 0.01


def same_arm_share(a: Path, b: Path) -> float | None:
    """Share of frames whose arm joints' local rotations agree within SAME_DEG on two rigs'
    versions of a clip; None when their lengths differ (no frame-to-frame match)."""
    qa, qb = (torch.tensor(rigs.to_canonical(load_motion(p), p.stem).rotations) for p in (a, b))
    if len(qa) != len(qb):
        return None
    angle = quat_angle(quat_mul(quat_conjugate(qa[:, ARMS]), qb[:, ARMS])).rad2deg()
    return float((angle.amax(dim=1) < SAME_DEG).double().mean())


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
    print(
        f"\n| rigs | clips of the same length | frames with the same arm rotations "
        f"(< {SAME_DEG} deg), median share | clips where every frame is |"
    )
    print("|---|---|---|---|")
    folder = DATA / "motions" / "san"
    names = list(RIGS)
    for k, first in enumerate(names):
        for second in names[k + 1 :]:
            clips = [c for c in sorted((folder / first).glob("*.bvh.gz"))
                     if (folder / second / c.name).exists()]  # fmt: skip
            found = [same_arm_share(c, folder / second / c.name) for c in clips]
            shares = [share for share in found if share is not None]
            print(
                f"| {first}, {second} | {len(shares)} | {statistics.median(shares):.3f} | "
                f"{sum(s == 1.0 for s in shares)} |"
            )


if __name__ == "__main__":
    main()
