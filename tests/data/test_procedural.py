"""The walk-and-clap clip: shape, smooth start, forward walk, and hands that just touch."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from star_retarget.core import Skeleton
from star_retarget.data.humanoid import SLIM, STOUT, hand_contact_cm, humanoid_skeleton
from star_retarget.data.procedural import walk_and_clap
from star_retarget.geometry import quat_rotate
from star_retarget.geometry.posing import motion_fk


def _world(motion):
    return motion_fk(motion)


def test_shape_and_units() -> None:
    motion = walk_and_clap(humanoid_skeleton(SLIM), fps=30.0, walk_s=1.0, clap_s=1.0)
    assert motion.rotations.shape == (75, 22, 4)  # (1 + 0.5 + 1) s at 30 fps
    assert motion.fps == 30.0
    np.testing.assert_allclose(np.linalg.norm(motion.rotations, axis=-1), 1.0, atol=1e-12)
    np.testing.assert_allclose(motion.root_positions_cm[0, [0, 2]], 0.0, atol=1e-12)


def test_walks_forward_then_stops_with_feet_near_the_floor() -> None:
    skeleton = humanoid_skeleton(SLIM)
    motion = walk_and_clap(skeleton)
    root = motion.root_positions_cm
    walk_end = round(2.5 * 60)
    assert root[walk_end, 2] > 150.0  # about 1.2 m/s for 2.5 s, turning 37.5 degrees
    clap = slice(round(3.0 * 60), None)
    np.testing.assert_allclose(root[clap], root[clap][:1].repeat(len(root[clap]), 0), atol=1e-9)
    _, positions = _world(motion)
    lowest = positions[:, [8, 9, 12, 13], 1].amin(dim=1)  # feet and toes
    # The toe joint rests 2.7 cm above the floor; the legs bend but never sink below it.
    assert float(lowest.min()) > -0.1 * skeleton.offsets_cm[0, 1]
    assert float(lowest.max()) < 0.15 * skeleton.offsets_cm[0, 1]


@pytest.mark.parametrize("build", [SLIM, STOUT], ids=lambda b: b.name)
def test_hands_just_touch_at_each_clap(build) -> None:
    skeleton = humanoid_skeleton(build)
    reach, half = hand_contact_cm(build)
    motion = walk_and_clap(skeleton, hand_reach_cm=reach, hand_half_thickness_cm=half)
    global_rotations, positions = _world(motion)
    # Contact points: `reach` beyond each wrist along the arm (the elbow is straight).
    contact = []
    for arm, hand in ((15, 17), (19, 21)):
        direction = positions[:, hand] - positions[:, arm]
        direction = direction / direction.norm(dim=-1, keepdim=True)
        contact.append(positions[:, hand] + reach * direction)
    # Lateral axis of the (fixed) facing during the clap: the root's rotated +X.
    lateral = quat_rotate(
        global_rotations[:, 0], torch.tensor([1.0, 0.0, 0.0], dtype=torch.float64)
    )
    gap = ((contact[0] - contact[1]) * lateral).sum(-1)
    peaks = [round((3.25 + 0.5 * k) * 60) for k in range(3)]  # the 2 Hz clap closes here
    expected = torch.full((3,), 2 * half, dtype=torch.float64)
    torch.testing.assert_close(gap[peaks], expected, atol=1e-9, rtol=0)  # float64 FK
    assert float(gap[round(3.5 * 60)]) > 2 * half + 10.0  # open between claps


def test_non_canonical_skeleton_is_rejected() -> None:
    skeleton = Skeleton(("Hips", "Spine"), (-1, 0), np.zeros((2, 3)))
    with pytest.raises(ValueError, match="canonical"):
        walk_and_clap(skeleton)
