"""A CMU or Bandai clip copied onto a Mixamo character: plausibility figures and a picture.

The clip is read on its own rig, mapped and re-posed on the canonical T-pose of the target's
bind skeleton (``rig.rest_pose.align_to_canonical``), then retargeted by Copy
(``retarget.retarget``: the target's offsets with the aligned rotations, root motion scaled
by the height ratio, Decision 2). Prints, as one table:

- fold drift: how far the aligned canonical joints lie from their source joints (cm);
- feet: per frame, the lowest skinned-mesh vertex and the lowest foot/toe joint above the
  floor y = 0 (cm), as percentiles over frames;
- jumps: per joint, the largest frame-to-frame change of its local rotation (degrees).

Saves a PNG of one frame (mesh points and skeleton, front and side). Needs ../shared/data.

    python benchmarks/other_rigs.py [--clip mocap/cmu/02_01.bvh] [--character Kaya]
        [--frame 150] [--out cmu_on_kaya.png] [--reference-t-pose]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
import torch

from star_retarget import io
from star_retarget.core import CANONICAL_JOINTS, CANONICAL_PARENTS
from star_retarget.geometry import (
    forward_kinematics,
    quat_angle,
    quat_conjugate,
    quat_mul,
)
from star_retarget.geometry.posing import motion_fk, skin_character
from star_retarget.retarget.api import retarget
from star_retarget.rig.joint_maps import match_joint_map
from star_retarget.rig.rest_pose import (
    align_to_canonical,
    alignment_position_error_cm,
)

SHARED = Path(__file__).resolve().parents[1].parent / "shared" / "data"
_FEET = [
    CANONICAL_JOINTS.index(n) for n in ("LeftFoot", "LeftToeBase", "RightFoot", "RightToeBase")
]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--clip", default="mocap/cmu/02_01.bvh", help="relative to shared/data")
    parser.add_argument("--character", default="Kaya")
    parser.add_argument("--frame", type=int, default=150, help="frame to draw")
    parser.add_argument("--out", default="cmu_on_kaya.png")
    parser.add_argument(
        "--reference-t-pose",
        action="store_true",
        help="align to rest_pose.REFERENCE_T_POSE (what io.load_motion does), not the target's",
    )
    args = parser.parse_args()

    path = SHARED / args.clip
    character = io.load_character(SHARED / "mixamo" / "characters" / f"{args.character}.npz")
    raw = io.load_motion(path, canonical=False)
    joint_map = match_joint_map(raw.skeleton.joint_names, path)
    t_pose = None if args.reference_t_pose else character.skeleton
    aligned = align_to_canonical(raw, joint_map, path, t_pose=t_pose)
    drift = alignment_position_error_cm(raw, aligned, joint_map)  # (T, 22)
    result = retarget(aligned, None, character, "copy")

    rotations, positions = motion_fk(result)
    vertices, _ = skin_character(character, rotations, positions)  # (T, V, 3)
    mesh_floor = vertices[..., 1].amin(dim=1).numpy()
    joint_floor = positions[:, _FEET, 1].amin(dim=1).numpy()
    local = torch.tensor(result.rotations)
    jumps = np.rad2deg(
        quat_angle(quat_mul(quat_conjugate(local[:-1]), local[1:])).amax(dim=0).numpy()
    )

    print(
        f"{args.clip} ({joint_map.name}, {aligned.num_frames} frames at {raw.fps:.2f} fps)"
        f" -> {args.character}, h {aligned.skeleton.height_cm:.1f} -> "
        f"{character.height_cm:.1f} cm"
    )
    drifting = [j for j in range(len(CANONICAL_JOINTS)) if drift[:, j].max() > 1e-6]
    print("fold drift (cm, max / mean): " + ", ".join(
        f"{CANONICAL_JOINTS[j]} {drift[:, j].max():.2f} / {drift[:, j].mean():.2f}"
        for j in drifting
    ) + f"; the other joints within {np.delete(drift, drifting, axis=1).max():.1e}")  # fmt: skip
    for label, values in (("lowest mesh vertex", mesh_floor), ("lowest foot joint", joint_floor)):
        p = np.percentile(values, [0, 5, 50, 95, 100])
        print(
            f"{label:>18s} y (cm): min {p[0]:.1f}, p5 {p[1]:.1f}, median {p[2]:.1f}, "
            f"p95 {p[3]:.1f}, max {p[4]:.1f}"
        )
    order = np.argsort(-jumps)
    print("largest frame-to-frame local rotation change (deg): " + ", ".join(
        f"{CANONICAL_JOINTS[j]} {jumps[j]:.1f}" for j in order[:6]
    ) + f"; median over joints {np.median(jumps):.1f}")  # fmt: skip

    t = min(args.frame, result.num_frames - 1)
    v = vertices[t].numpy()[:: max(1, character.num_vertices // 4000)]
    p = positions[t].numpy()
    # The aligned source pose, drawn beside the result: 60 cm aside, lowest joints level.
    _, src = forward_kinematics(
        torch.tensor(aligned.rotations[t]),
        torch.tensor(aligned.skeleton.offsets_cm),
        CANONICAL_PARENTS,
        torch.tensor(aligned.root_positions_cm[t]),
    )
    src = (src - src[0]).numpy() + p[0] + (60.0, 0.0, 60.0)
    src[:, 1] += p[:, 1].min() - src[:, 1].min()
    fig, axes = plt.subplots(1, 2, figsize=(12, 6))
    for ax, (h, title) in zip(axes, ((0, "front (x, y)"), (2, "side (z, y)")), strict=True):
        ax.scatter(v[:, h], v[:, 1], s=0.5, c="0.6")
        for j, parent in enumerate(CANONICAL_PARENTS[1:], start=1):
            ax.plot(p[[parent, j], h], p[[parent, j], 1], "r-", lw=1.5)
            ax.plot(src[[parent, j], h], src[[parent, j], 1], "b-", lw=1.0)
        ax.axhline(0.0, color="k", lw=0.8)
        ax.set_aspect("equal")
        ax.set_title(f"{title}, frame {t}; blue: source, 60 cm aside")
    fig.suptitle(f"{args.clip} on {args.character} (Copy)")
    fig.savefig(args.out, dpi=100)
    print(f"saved {args.out}")


if __name__ == "__main__":
    main()
