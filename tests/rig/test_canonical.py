"""Folding any Mixamo-like rig onto the canonical 22 joints (Decision 1), and back."""

from __future__ import annotations

import io as stdio
from pathlib import Path

import numpy as np
import pytest
import torch

from star_retarget import io
from star_retarget.core import CANONICAL_JOINTS, CANONICAL_PARENTS, Motion
from star_retarget.errors import StarInputError
from star_retarget.geometry import forward_kinematics
from star_retarget.io import bvh
from star_retarget.rig import (
    canonical_mapping,
    canonicalize_motion,
    fold_skeleton,
    from_canonical,
    to_canonical,
)
from tests.io._bvh_samples import (
    MIXAMO_LIKE_RIG,
    ROOT_CHANNELS,
    bvh_text,
    canonical_bvh_text,
    mixamo_like_values,
    rotation_columns,
    without_joints,
    world_positions,
)

SAN_RIGS = ("Aj", "BigVegas", "Kaya", "Goblin_m", "Mousey_m", "Mremireh_m", "Vampire_m")


def read_text(text: str) -> Motion:
    return bvh.read(stdio.BytesIO(text.encode()), Path("clip.bvh"))


def assert_folding_keeps_world_positions(raw: Motion, folded: Motion, atol: float) -> None:
    idx = [raw.skeleton.index(name) for name in CANONICAL_JOINTS]
    torch.testing.assert_close(
        world_positions(folded), world_positions(raw)[:, idx], atol=atol, rtol=0
    )


def test_folding_keeps_every_canonical_world_pose() -> None:
    raw = read_text(canonical_bvh_text(num_frames=7, seed=1, prefix="newVegas:"))
    folded = to_canonical(raw)
    assert folded.skeleton.is_canonical
    # float64 FK of the same chain, reassociated: rounding only.
    assert_folding_keeps_world_positions(raw, folded, atol=1e-9)
    # Decision 1: Spine2's offset absorbs Spine1_split's (0, 6, 0.1) + its own (0, 6, 0.1).
    np.testing.assert_allclose(folded.skeleton.offsets_cm[3], [0.0, 12.0, 0.2], atol=1e-12)
    np.testing.assert_array_equal(folded.root_positions_cm, raw.root_positions_cm)


def test_fold_skeleton_keeps_rest_positions() -> None:
    raw = read_text(canonical_bvh_text())
    folded = fold_skeleton(raw.skeleton)
    idx = [raw.skeleton.index(name) for name in CANONICAL_JOINTS]
    np.testing.assert_allclose(
        folded.rest_positions_cm, raw.skeleton.rest_positions_cm[idx], atol=1e-12
    )


def test_rotating_intermediate_is_composed_and_its_drift_stated(
    caplog: pytest.LogCaptureFixture,
) -> None:
    # Issue 15: a rotating intermediate folds (rotations composed) instead of failing.
    channels, values = mixamo_like_values(4, seed=2, rotating=("Spine1_split",))
    raw = read_text(bvh_text(MIXAMO_LIKE_RIG, channels, values))
    folded = to_canonical(raw, "clip.bvh")
    idx = [raw.skeleton.index(name) for name in CANONICAL_JOINTS]
    raw_rotations, _ = forward_kinematics(
        torch.tensor(raw.rotations), torch.tensor(raw.skeleton.offsets_cm), raw.skeleton.parents
    )
    rotations, _ = forward_kinematics(
        torch.tensor(folded.rotations), torch.tensor(folded.skeleton.offsets_cm), CANONICAL_PARENTS
    )
    torch.testing.assert_close(rotations, raw_rotations[:, idx], atol=1e-12, rtol=0)
    with caplog.at_level("INFO"):
        canonicalize_motion(raw, "clip.bvh")
    assert "joint positions within" in caplog.text and "of the source's" in caplog.text


def test_tiny_intermediate_rotation_is_folded_into_the_child() -> None:
    channels, values = mixamo_like_values(3, seed=6)
    values[:, rotation_columns("Pelvis")] = [0.0, 0.02, 0.0]  # 3.5e-4 rad < 1e-3 rad
    raw = read_text(bvh_text(MIXAMO_LIKE_RIG, channels, values))
    folded = to_canonical(raw)
    idx = [raw.skeleton.index(name) for name in CANONICAL_JOINTS]
    raw_rotations, raw_positions = forward_kinematics(
        torch.tensor(raw.rotations), torch.tensor(raw.skeleton.offsets_cm), raw.skeleton.parents
    )
    rotations, positions = forward_kinematics(
        torch.tensor(folded.rotations), torch.tensor(folded.skeleton.offsets_cm), CANONICAL_PARENTS
    )
    # The product rule keeps every world rotation (rounding only) ...
    torch.testing.assert_close(rotations, raw_rotations[:, idx], atol=1e-12, rtol=0)
    # ... while positions move by at most angle x offset: 3.5e-4 rad x |(9, -5, 0)| = 3.6e-3 cm.
    error = (positions - raw_positions[:, idx]).norm(dim=-1).max()
    assert 1e-4 < error < 3.6e-3


def test_missing_canonical_joints_are_listed_in_canonical_order() -> None:
    rig = without_joints(MIXAMO_LIKE_RIG, {"RightHand", "LeftForeArm"})
    channels = [ROOT_CHANNELS] + ["Xrotation Yrotation Zrotation"] * (len(rig) - 1)
    raw = read_text(bvh_text(rig, channels, np.zeros((2, 3 + 3 * len(rig)))))
    mapping = canonical_mapping(raw.skeleton)
    assert mapping.missing == ("LeftForeArm", "RightHand")
    assert len(mapping.source_idx) == 20
    with pytest.raises(StarInputError, match="canonical joints missing: LeftForeArm, RightHand"):
        to_canonical(raw, "clip.bvh")


def test_a_canonical_joint_under_the_wrong_parent_is_an_error() -> None:
    names = [j[0] for j in MIXAMO_LIKE_RIG]
    spine = names.index("Spine")
    # Hang the right arm chain under Spine instead of Spine2 (still depth-first: the
    # RightShoulder subtree comes last in the file).
    rig = tuple(
        (name, spine if name == "RightShoulder" else p, off) for name, p, off in MIXAMO_LIKE_RIG
    )
    channels, values = mixamo_like_values(2, seed=0)
    with pytest.raises(
        StarInputError, match="'RightShoulder': nearest canonical ancestor is Spine,"
    ):
        to_canonical(read_text(bvh_text(rig, channels, values)))


def test_joint_map_renames_source_joints() -> None:
    renamed = {"Spine1": "Chest", "LeftUpLeg": "LHip"}
    rig = tuple((renamed.get(n, n), p, off) for n, p, off in MIXAMO_LIKE_RIG)
    channels, values = mixamo_like_values(3, seed=7)
    raw = read_text(bvh_text(rig, channels, values))
    with pytest.raises(StarInputError, match="canonical joints missing: Spine1, LeftUpLeg"):
        to_canonical(raw)
    joint_map = {n: n for n in CANONICAL_JOINTS} | {"Chest": "Spine1", "LHip": "LeftUpLeg"}
    folded = to_canonical(raw, joint_map=joint_map)
    reference = to_canonical(read_text(bvh_text(MIXAMO_LIKE_RIG, channels, values)))
    np.testing.assert_array_equal(folded.rotations, reference.rotations)


def test_two_joints_claiming_one_canonical_name_is_an_error() -> None:
    raw = read_text(canonical_bvh_text())
    with pytest.raises(StarInputError, match="both map to canonical Spine"):
        canonical_mapping(raw.skeleton, joint_map={"Spine": "Spine", "Spine1": "Spine"})


def test_canonical_motion_passes_through() -> None:
    folded = to_canonical(read_text(canonical_bvh_text()))
    assert to_canonical(folded) is folded


def test_from_canonical_sets_other_joints_to_identity() -> None:
    raw = read_text(canonical_bvh_text(num_frames=3, seed=8))
    full = from_canonical(to_canonical(raw), raw.skeleton)
    for name, _, _ in MIXAMO_LIKE_RIG:
        j = raw.skeleton.index(name)
        if name in CANONICAL_JOINTS:
            np.testing.assert_array_equal(full.rotations[:, j], raw.rotations[:, j])
        else:
            np.testing.assert_array_equal(full.rotations[:, j], [[1.0, 0.0, 0.0, 0.0]] * 3)


def _check_san_rig(shared_data: Path, rig: str, num_clips: int) -> None:
    clips = sorted((shared_data / "mixamo/motions/san" / rig).glob("*.bvh.gz"))[:num_clips]
    assert len(clips) == num_clips
    for path in clips:
        raw = io.load_motion(path, canonical=False)
        # Acceptance: folded canonical world positions equal the full rig's FK within 1e-3 cm.
        assert_folding_keeps_world_positions(raw, to_canonical(raw, path), atol=1e-3)


@pytest.mark.parametrize("rig", SAN_RIGS)
def test_folding_san_rig_first_clip(shared_data: Path, rig: str) -> None:
    _check_san_rig(shared_data, rig, 1)


@pytest.mark.slow
@pytest.mark.parametrize("rig", SAN_RIGS)
def test_folding_san_rig_five_clips(shared_data: Path, rig: str) -> None:
    _check_san_rig(shared_data, rig, 5)
