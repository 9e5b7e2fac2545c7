"""BVH reader and writer: channel orders, position channels, gzip, fps, round trips."""

from __future__ import annotations

import gzip
import io as stdio
from pathlib import Path

import numpy as np
import pytest
import torch

from star_retarget import io
from star_retarget.core import Motion, Skeleton
from star_retarget.errors import StarInputError
from star_retarget.geometry import EULER_ORDERS, euler_to_quat, quat_rotate
from star_retarget.io import bvh
from star_retarget.rig import to_canonical

from ._bvh_samples import MIXAMO_LIKE_RIG, bvh_text, canonical_bvh_text, world_positions

TWO_JOINTS = (("Hips", -1, (0.0, 90.0, 0.0)), ("Spine", 0, (0.0, 10.0, 0.0)))


def read_text(text: str, name: str = "clip.bvh") -> Motion:
    return bvh.read(stdio.BytesIO(text.encode()), Path(name))


def test_rotation_channels_follow_the_file_order() -> None:
    rng = np.random.default_rng(0)
    values = rng.uniform(-170.0, 170.0, (5, 9))
    channels = [
        "Xposition Yposition Zposition Zrotation Xrotation Yrotation",
        "Yrotation Zrotation Xrotation",
    ]
    motion = read_text(bvh_text(TWO_JOINTS, channels, values))
    angles_rad = torch.tensor(np.deg2rad(values))
    # float64 products of three unit quaternions: agreement to rounding.
    np.testing.assert_allclose(
        motion.rotations[:, 0], euler_to_quat(angles_rad[:, 3:6], "ZXY").numpy(), atol=1e-12
    )
    np.testing.assert_allclose(
        motion.rotations[:, 1], euler_to_quat(angles_rad[:, 6:9], "YZX").numpy(), atol=1e-12
    )
    np.testing.assert_allclose(motion.root_positions_cm, values[:, :3], atol=0)


def test_yrotation_90_takes_z_to_x() -> None:
    values = np.array([[0.0, 0.0, 0.0, 0.0, 90.0, 0.0, 0.0, 0.0, 0.0]])
    channels = [
        "Xposition Yposition Zposition Xrotation Yrotation Zrotation",
        "Xrotation Yrotation Zrotation",
    ]
    motion = read_text(bvh_text(TWO_JOINTS, channels, values))
    z_axis = torch.tensor([0.0, 0.0, 1.0], dtype=torch.float64)
    turned = quat_rotate(torch.tensor(motion.rotations[0, 0]), z_axis)
    torch.testing.assert_close(turned, torch.tensor([1.0, 0.0, 0.0], dtype=torch.float64))


def test_names_lose_namespaces_and_fps_is_unrounded() -> None:
    motion = read_text(canonical_bvh_text(prefix="mixamorig:"), "Angry.bvh.gz")
    assert motion.skeleton.joint_names[:3] == ("Hips", "Pelvis", "LeftUpLeg")
    assert motion.fps == 1.0 / 0.016667
    assert motion.name == "Angry"
    assert motion.skeleton.num_joints == len(MIXAMO_LIKE_RIG)
    np.testing.assert_array_equal(motion.skeleton.offsets_cm[3], [0.0, -40.0, 1.0])


def test_constant_position_channels_replace_the_offset() -> None:
    # Bandai-style: six channels on a non-root joint, constant over the clip.
    values = np.zeros((3, 12))
    values[:, 6:9] = [1.5, 12.25, -0.5]
    values[1, 7] += 0.5e-4  # within the 1e-4 cm tolerance
    six = "Xposition Yposition Zposition Xrotation Yrotation Zrotation"
    motion = read_text(bvh_text(TWO_JOINTS, [six, six], values))
    np.testing.assert_array_equal(motion.skeleton.offsets_cm[1], [1.5, 12.25, -0.5])


def test_moving_position_channels_on_a_child_are_rejected() -> None:
    values = np.zeros((3, 12))
    values[:, 6:9] = [1.5, 12.25, -0.5]
    values[2, 6] += 1e-3
    six = "Xposition Yposition Zposition Xrotation Yrotation Zrotation"
    with pytest.raises(StarInputError, match="joint 'Spine' translates"):
        read_text(bvh_text(TWO_JOINTS, [six, six], values))


def test_partial_rotation_channels_are_rejected() -> None:
    channels = [
        "Xposition Yposition Zposition Xrotation Yrotation Zrotation",
        "Xrotation Yrotation",
    ]
    with pytest.raises(StarInputError, match="need 0 or 3 distinct rotation axes"):
        read_text(bvh_text(TWO_JOINTS, channels, np.zeros((2, 8))))


def test_gzip_is_found_by_magic_bytes_not_the_name(tmp_path: Path) -> None:
    path = tmp_path / "plain_name.bvh"
    path.write_bytes(gzip.compress(canonical_bvh_text().encode()))
    assert io.load_motion(path).skeleton.is_canonical


@pytest.mark.parametrize("fps", [60.0, 1.0 / 0.016667, 30.0, 1.0 / 0.008333, 24.0])
def test_frame_time_text_round_trips_fps(fps: float) -> None:
    assert 1.0 / float(bvh._frame_time_text(fps)) == fps


def test_frame_time_text_without_exact_reciprocal_is_within_an_ulp() -> None:
    # No double x has 1 / x == 29.97; the reciprocal of the exact 1 / 29.97 is one ulp off.
    assert abs(1.0 / float(bvh._frame_time_text(29.97)) - 29.97) <= np.spacing(29.97)


@pytest.mark.parametrize("order", EULER_ORDERS)
def test_write_read_round_trip_every_order(tmp_path: Path, order: str) -> None:
    source = read_text(canonical_bvh_text(num_frames=6, seed=3))
    motion = to_canonical(source)
    path = tmp_path / "out.bvh"
    with path.open("wb") as stream:
        bvh.write(motion, stream, order=order)
    again = io.load_motion(path)
    assert again.fps == motion.fps and again.num_frames == motion.num_frames
    # %.6f degrees on ~150 cm chains: about 1e-5 cm.
    torch.testing.assert_close(world_positions(again), world_positions(motion), atol=1e-4, rtol=0)


def test_full_rig_writer_keeps_rig_joints_at_rest(tmp_path: Path) -> None:
    raw = read_text(canonical_bvh_text(num_frames=5, seed=4))
    motion = to_canonical(raw)
    path = tmp_path / "rig.bvh.gz"
    io.save_motion(motion, path, rig=raw.skeleton)
    written = io.load_motion(path, canonical=False)
    assert written.skeleton.joint_names == raw.skeleton.joint_names
    for name in ("Pelvis", "Spine1_split", "HeadTop_End"):
        j = written.skeleton.index(name)
        np.testing.assert_allclose(np.abs(written.rotations[:, j, 0]), 1.0, atol=1e-12)
    torch.testing.assert_close(world_positions(written), world_positions(raw), atol=1e-4, rtol=0)


def test_full_rig_writer_needs_a_canonical_motion(tmp_path: Path) -> None:
    raw = read_text(canonical_bvh_text())
    with pytest.raises(ValueError, match="canonical"):
        io.save_motion(raw, tmp_path / "x.bvh", rig=raw.skeleton)


def test_writer_output_is_atomic_and_plain_text(tmp_path: Path) -> None:
    motion = to_canonical(read_text(canonical_bvh_text()))
    path = tmp_path / "out.bvh"
    io.save_motion(motion, path)
    text = path.read_text()
    assert text.startswith("HIERARCHY\nROOT Hips\n")
    assert "CHANNELS 6 Xposition Yposition Zposition Xrotation Yrotation Zrotation" in text
    assert list(tmp_path.iterdir()) == [path]  # no temporary file left behind


def test_skeleton_in_non_dfs_order_writes_matching_columns(tmp_path: Path) -> None:
    # Canonical order is not depth-first (LeftShoulder comes after the legs); columns
    # must follow the written hierarchy.
    rng = np.random.default_rng(5)
    skeleton = Skeleton(("Hips", "A", "B", "A1"), (-1, 0, 0, 1), rng.normal(size=(4, 3)) * 10)
    rotations = rng.normal(size=(3, 4, 4))
    rotations /= np.linalg.norm(rotations, axis=-1, keepdims=True)
    motion = Motion(skeleton, rotations, rng.normal(size=(3, 3)), 60.0)
    buffer = stdio.BytesIO()
    bvh.write(motion, buffer)
    again = bvh.read(stdio.BytesIO(buffer.getvalue()), Path("x.bvh"))
    assert again.skeleton.joint_names == ("Hips", "A", "A1", "B")
    reorder = [0, 1, 3, 2]
    torch.testing.assert_close(
        world_positions(again), world_positions(motion)[:, reorder], atol=1e-4, rtol=0
    )


def test_mousey_angry_has_1151_frames(shared_data: Path) -> None:
    motion = io.load_motion(shared_data / "mixamo/motions/r2et_demo/Mousey/Angry.bvh.gz")
    assert motion.num_frames == 1151
    assert motion.fps == 1.0 / 0.016667
    # Decision 1 point 4: Q[0, LeftArm] of the regression vector (local, not facing-rotated).
    np.testing.assert_allclose(
        motion.rotations[0, 15], [0.744928, 0.005761, 0.046290, -0.665512], atol=1e-6
    )


@pytest.mark.parametrize("rig", ["Aj", "Mousey_m"])
def test_real_round_trip_22_and_full_rig(shared_data: Path, tmp_path: Path, rig: str) -> None:
    path = shared_data / f"mixamo/motions/san/{rig}/Baseball Pitching.bvh.gz"
    raw = io.load_motion(path, canonical=False)
    motion = to_canonical(raw, path)
    io.save_motion(motion, tmp_path / "canonical.bvh")
    io.save_motion(motion, tmp_path / "rig.bvh", rig=raw.skeleton)
    expected = world_positions(motion)
    for name in ("canonical.bvh", "rig.bvh"):
        again = io.load_motion(tmp_path / name)
        # Acceptance: same world joint positions within 1e-3 cm.
        torch.testing.assert_close(world_positions(again), expected, atol=1e-3, rtol=0)
