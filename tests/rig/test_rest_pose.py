"""Rest-pose alignment: exact recovery on synthetic rigs, and CMU/Bandai clips on Kaya."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from star_retarget import io
from star_retarget.core import CANONICAL_JOINTS, CANONICAL_PARENTS, Motion, Skeleton
from star_retarget.errors import StarInputError
from star_retarget.geometry import (
    axis_angle_to_quat,
    forward_kinematics,
    quat_angle,
    quat_conjugate,
    quat_identity,
    quat_mul,
    quat_normalize,
    quat_rotate,
)
from star_retarget.geometry.posing import motion_fk, skin_character
from star_retarget.rig.joint_maps import BANDAI, CMU_3DSMAX, CMU_MOTIONBUILDER, MIXAMO, JointMap
from star_retarget.rig.rest_pose import (
    REFERENCE_T_POSE,
    align_to_canonical,
    alignment_position_error_cm,
    canonicalize_motion,
)

SYNTHETIC = JointMap("synthetic", {name: f"bone_{name}" for name in CANONICAL_JOINTS})
_PARENTS = list(CANONICAL_PARENTS[1:])
_MAIN_CHILD = {c: CANONICAL_PARENTS.index(c) for c in range(22) if c in CANONICAL_PARENTS}


def _angle_between(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Rotation angle (rad) between quaternion arrays, sign-blind. (..., 4) -> (...)."""
    a, b = torch.tensor(np.asarray(a)), torch.tensor(np.asarray(b))
    return quat_angle(quat_mul(quat_conjugate(a), b)).numpy()


def _frame_jumps(rotations: np.ndarray) -> np.ndarray:
    """(T-1, J) angles (rad) between consecutive frames' rotations."""
    return _angle_between(rotations[:-1], rotations[1:])


def _skeleton(seed: int) -> Skeleton:
    """A left-right symmetric T-pose skeleton whose bones are off the axes by a few cm.

    Symmetric, so that its facing (Decision 2's across vector) is exactly +Z.
    """
    rng = np.random.default_rng(seed)
    offsets = REFERENCE_T_POSE.offsets_cm + rng.normal(0.0, 1.5, (22, 3))
    offsets[:6, 0] = 0.0  # hips, spine, neck, head on the mid-plane
    for left, right in ((6, 10), (14, 18)):  # legs, arms
        offsets[right : right + 4] = offsets[left : left + 4] * (-1.0, 1.0, 1.0)
    return Skeleton.canonical(offsets)


def _random_rotations(rng: np.random.Generator, shape: tuple[int, ...], scale: float) -> np.ndarray:
    q = np.concatenate((np.ones(shape + (1,)), rng.normal(0.0, scale, shape + (3,))), axis=-1)
    return quat_normalize(torch.tensor(q)).numpy()


def _source_rig(
    canonical: Motion, frames: np.ndarray, cm_per_unit: float = 1.0
) -> tuple[Motion, np.ndarray]:
    """The same clip on a rig whose joint frames differ by constant rotations R_j.

    Source world rotations are G_j ⊗ R_j, so the source offsets are R_parent^-1 · offset_j
    and the source locals R_parent^-1 ⊗ Q_j ⊗ R_j; world positions are unchanged. Lengths
    are divided by ``cm_per_unit``.
    """
    r = torch.tensor(frames)  # (22, 4)
    q = torch.tensor(canonical.rotations)  # (T, 22, 4)
    offsets = torch.tensor(canonical.skeleton.offsets_cm)
    src_offsets = offsets.clone()
    src_offsets[1:] = quat_rotate(quat_conjugate(r[_PARENTS]), offsets[1:])
    src = q.clone()
    src[:, 0] = quat_mul(q[:, 0], r[0])
    src[:, 1:] = quat_mul(quat_mul(quat_conjugate(r[_PARENTS]), q[:, 1:]), r[1:])
    skeleton = Skeleton(
        tuple(SYNTHETIC.joints[n] for n in CANONICAL_JOINTS),
        CANONICAL_PARENTS,
        src_offsets.numpy() / cm_per_unit,
    )
    motion = Motion(
        skeleton, src.numpy(), canonical.root_positions_cm / cm_per_unit, canonical.fps, "synthetic"
    )
    return motion, src_offsets.numpy()


def _canonical_clip(seed: int, reference_yaw_rad: float) -> Motion:
    """Frame 0: the T-pose turned by a yaw; then 9 frames of random poses."""
    rng = np.random.default_rng(seed)
    rotations = _random_rotations(rng, (10, 22), 0.4)
    rotations[0] = quat_identity((22,), like=torch.zeros(1, dtype=torch.float64)).numpy()
    up = torch.tensor([0.0, 1.0, 0.0], dtype=torch.float64)
    yaw = axis_angle_to_quat(up, torch.tensor(reference_yaw_rad, dtype=torch.float64))
    rotations[0, 0] = yaw.numpy()
    roots = rng.normal(0.0, 20.0, (10, 3)) + (0.0, 90.0, 0.0)
    return Motion(_skeleton(seed), rotations, roots, 60.0, "clip")


@pytest.mark.parametrize(("seed", "yaw_rad"), [(0, 0.0), (1, 1.3), (2, -2.9)])
def test_a_t_pose_reference_recovers_the_canonical_motion_exactly(
    seed: int, yaw_rad: float
) -> None:
    canonical = _canonical_clip(seed, yaw_rad)
    frames = _random_rotations(np.random.default_rng(seed + 10), (22,), 2.0)
    source, _ = _source_rig(canonical, frames, cm_per_unit=2.5)
    scaled_map = JointMap("synthetic", SYNTHETIC.joints, cm_per_unit=2.5)
    aligned = align_to_canonical(source, scaled_map, reference=0, t_pose=canonical.skeleton)
    # float64 round-off of a few quaternion products and one unit scaling.
    assert _angle_between(aligned.rotations, canonical.rotations).max() < 1e-9
    np.testing.assert_allclose(
        aligned.skeleton.offsets_cm[1:], canonical.skeleton.offsets_cm[1:], atol=1e-9
    )
    np.testing.assert_allclose(aligned.root_positions_cm, canonical.root_positions_cm, atol=1e-9)


def test_any_reference_keeps_world_positions_and_rests_in_the_t_pose() -> None:
    canonical = _canonical_clip(3, 0.7)
    frames = _random_rotations(np.random.default_rng(4), (22,), 2.0)
    source, src_offsets = _source_rig(canonical, frames)
    t_pose = _skeleton(5)
    for reference in ("zero", 4):
        aligned = align_to_canonical(source, SYNTHETIC, t_pose=t_pose, reference=reference)
        # Every joint hangs rigidly from its driving joint: positions exact to round-off.
        assert alignment_position_error_cm(source, aligned, SYNTHETIC).max() < 1e-9
        # Identity local rotations lay each bone along the T-pose's, with the source's length.
        for c, k in _MAIN_CHILD.items():
            got, want = aligned.skeleton.offsets_cm[k], t_pose.offsets_cm[k]
            cosine = got @ want / (np.linalg.norm(got) * np.linalg.norm(want))
            assert cosine == pytest.approx(1.0, abs=1e-12), CANONICAL_JOINTS[c]
            assert np.linalg.norm(got) == pytest.approx(np.linalg.norm(src_offsets[k]), abs=1e-9)
    # The rest root height puts the lowest rest joint on y = 0.
    _, rest = forward_kinematics(
        torch.tensor(quat_identity((22,), like=torch.zeros(1, dtype=torch.float64)).numpy()),
        torch.tensor(aligned.skeleton.offsets_cm),
        CANONICAL_PARENTS,
    )
    assert float(rest[:, 1].min()) == pytest.approx(0.0, abs=1e-9)


def test_world_rotation_changes_are_the_sources() -> None:
    canonical = _canonical_clip(6, 0.0)
    source, _ = _source_rig(canonical, _random_rotations(np.random.default_rng(7), (22,), 2.0))
    aligned = align_to_canonical(source, SYNTHETIC, reference="zero")
    world = [
        forward_kinematics(
            torch.tensor(m.rotations), torch.tensor(m.skeleton.offsets_cm), CANONICAL_PARENTS
        )[0].numpy()
        for m in (source, aligned)
    ]
    # G' = G ⊗ M with M constant: frame-to-frame world changes have the same angles.
    np.testing.assert_allclose(_frame_jumps(world[1]), _frame_jumps(world[0]), atol=1e-9)


def test_bad_inputs_are_errors() -> None:
    canonical = _canonical_clip(8, 0.0)
    source, _ = _source_rig(canonical, _random_rotations(np.random.default_rng(9), (22,), 1.0))
    with pytest.raises(
        StarInputError, match="not a cmu_3dsmax rig: canonical joints missing: Hips"
    ):
        align_to_canonical(source, CMU_3DSMAX, "clip.bvh")
    with pytest.raises(ValueError, match="fold by Decision 1"):
        align_to_canonical(canonical, MIXAMO)
    with pytest.raises(ValueError, match="reference"):
        align_to_canonical(source, SYNTHETIC, reference=10)


def test_a_mixamo_rig_folds_by_decision_1() -> None:
    canonical = _canonical_clip(11, 0.0)
    assert canonicalize_motion(canonical) is canonical  # already canonical: unchanged


# --- real data ------------------------------------------------------------------------------

_CMU_DRIFTING = (CANONICAL_JOINTS.index("Neck"), CANONICAL_JOINTS.index("Head"))


@pytest.mark.parametrize(
    ("clip", "joint_map", "max_drift_cm"),
    [
        # Measured maxima 2.34 and 2.04 cm (benchmarks/other_rigs.py); margin for changes.
        ("cmu/02_01.bvh", CMU_MOTIONBUILDER, 3.0),
        ("cmu/131_01.bvh", CMU_3DSMAX, 3.0),
        ("bandai/dataset-1_walk_normal_001.bvh", BANDAI, 1e-9),
    ],
)
def test_shared_clips_keep_their_joint_positions(
    shared_data: Path, clip: str, joint_map: JointMap, max_drift_cm: float
) -> None:
    raw = io.load_motion(shared_data / "mocap" / clip, canonical=False)
    aligned = align_to_canonical(raw, joint_map)
    drift = alignment_position_error_cm(raw, aligned, joint_map)
    rigid = [c for c in range(22) if joint_map is BANDAI or c not in _CMU_DRIFTING]
    assert drift[:, rigid].max() < 1e-9  # float64 FK round-off on ~100 cm chains
    assert drift.max() < max_drift_cm
    # Units: CMU's ASF unit is 5.64 cm, so the Decision 2 height is that of an adult.
    assert 125.0 < aligned.skeleton.height_cm < 150.0


def test_bandai_inserted_spine_turns_with_the_hips(shared_data: Path) -> None:
    path = shared_data / "mocap" / "bandai" / "dataset-1_kick_normal_001.bvh"
    motion = io.load_motion(path)
    # Inserted on the straight Hips -> Spine bone, both +Y in the T-pose: identity local.
    assert quat_angle(torch.tensor(motion.rotations[:, 1])).max() < 1e-9


def test_cmu_synthetic_t_pose_frame_is_dropped(shared_data: Path) -> None:
    raw = io.load_motion(shared_data / "mocap" / "cmu" / "02_01.bvh", canonical=False)
    assert align_to_canonical(raw, CMU_MOTIONBUILDER).num_frames == raw.num_frames - 1
    kept = align_to_canonical(raw, CMU_MOTIONBUILDER, keep_rest_frame=True)
    assert kept.num_frames == raw.num_frames
    # A slice without the T-pose frame loses nothing.
    tail = raw.slice(5, raw.num_frames)
    assert align_to_canonical(tail, CMU_MOTIONBUILDER).num_frames == tail.num_frames


def test_cmu_clip_on_kaya_is_plausible(shared_data: Path) -> None:
    """Acceptance: CMU walk 02_01 by Copy onto Kaya: feet at the floor, no flips."""
    from star_retarget.retarget.api import retarget

    kaya = io.load_character(shared_data / "mixamo" / "characters" / "Kaya.npz")
    raw = io.load_motion(shared_data / "mocap" / "cmu" / "02_01.bvh", canonical=False)
    aligned = align_to_canonical(raw, CMU_MOTIONBUILDER, t_pose=kaya.skeleton)
    result = retarget(aligned, None, kaya, "copy")
    world, positions = motion_fk(result)
    vertices, _ = skin_character(kaya, world, positions)
    lowest = vertices[..., 1].amin(dim=1).numpy()  # (T,) lowest mesh point per frame, cm
    # Measured: median 0.1 cm, p5 -3.9, min -6.0 (a walk: one foot is always down).
    assert abs(np.median(lowest)) < 2.0
    assert np.percentile(lowest, 5) > -6.0 and lowest.min() > -10.0
    assert np.percentile(lowest, 95) < 6.0
    # No flips: at 120 fps the largest local change is 7.3° (RightHand), the source's own.
    assert np.rad2deg(_frame_jumps(result.rotations)).max() < 12.0
    # Copy: the non-root local rotations are the aligned ones, whose world rotations turn
    # frame to frame exactly as their driving source joints do (G' = G ⊗ M, M constant).
    assert _angle_between(result.rotations[:, 1:], aligned.rotations[:, 1:]).max() < 1e-9
    aligned_world, _ = forward_kinematics(
        torch.tensor(aligned.rotations),
        torch.tensor(aligned.skeleton.offsets_cm),
        CANONICAL_PARENTS,
    )
    src_world, _ = forward_kinematics(
        torch.tensor(raw.rotations[1:]),  # without the T-pose frame, as aligned
        torch.tensor(raw.skeleton.offsets_cm),
        raw.skeleton.parents,
    )
    driving = [raw.skeleton.index(CMU_MOTIONBUILDER.joints[n]) for n in CANONICAL_JOINTS]
    np.testing.assert_allclose(
        _frame_jumps(aligned_world.numpy()), _frame_jumps(src_world[:, driving].numpy()), atol=1e-9
    )
