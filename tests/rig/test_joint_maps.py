"""Joint maps of other rigs: coverage, rig matching, the unknown-rig error, real files."""

from __future__ import annotations

import dataclasses
import io as pyio
import re
from pathlib import Path

import numpy as np
import pytest

from star_retarget import io
from star_retarget.core import CANONICAL_JOINTS
from star_retarget.errors import StarInputError
from star_retarget.io import bvh
from star_retarget.rig.joint_maps import (
    BANDAI,
    CMU_3DSMAX,
    CMU_CM_PER_UNIT,
    CMU_MOTIONBUILDER,
    JOINT_MAPS,
    MIXAMO,
    JointMap,
    match_joint_map,
    unmapped_joints,
)

# File orders from ../shared/data/mocap/*/SOURCES.md.
CMU_MOTIONBUILDER_NAMES = (
    "Hips",
    "LHipJoint",
    "LeftUpLeg",
    "LeftLeg",
    "LeftFoot",
    "LeftToeBase",
    "RHipJoint",
    "RightUpLeg",
    "RightLeg",
    "RightFoot",
    "RightToeBase",
    "LowerBack",
    "Spine",
    "Spine1",
    "Neck",
    "Neck1",
    "Head",
    "LeftShoulder",
    "LeftArm",
    "LeftForeArm",
    "LeftHand",
    "LeftFingerBase",
    "LeftHandIndex1",
    "LThumb",
    "RightShoulder",
    "RightArm",
    "RightForeArm",
    "RightHand",
    "RightFingerBase",
    "RightHandIndex1",
    "RThumb",
)
CMU_3DSMAX_NAMES = (
    "Hips",
    "LHipJoint",
    "LeftHip",
    "LeftKnee",
    "LeftAnkle",
    "LeftToe",
    "RHipJoint",
    "RightHip",
    "RightKnee",
    "RightAnkle",
    "RightToe",
    "lowerback",
    "Chest",
    "Chest2",
    "lowerneck",
    "Neck",
    "Head",
    "LeftCollar",
    "LeftShoulder",
    "LeftElbow",
    "LeftWrist",
    "lhand",
    "LFingers",
    "LThumb",
    "RightCollar",
    "RightShoulder",
    "RightElbow",
    "RightWrist",
    "rhand",
    "RFingers",
    "RThumb",
)
BANDAI_NAMES = (
    "Hips",
    "Spine",
    "Chest",
    "Neck",
    "Head",
    "Shoulder_L",
    "UpperArm_L",
    "LowerArm_L",
    "Hand_L",
    "Shoulder_R",
    "UpperArm_R",
    "LowerArm_R",
    "Hand_R",
    "UpperLeg_L",
    "LowerLeg_L",
    "Foot_L",
    "Toes_L",
    "UpperLeg_R",
    "LowerLeg_R",
    "Foot_R",
    "Toes_R",
)
MIXAMO_NAMES = (*CANONICAL_JOINTS, "Pelvis", "HeadTop_End", "LeftHandIndex1")


def test_every_map_covers_the_canonical_joints_once() -> None:
    for joint_map in JOINT_MAPS:
        covered = [*joint_map.joints, *joint_map.inserted]
        assert sorted(covered) == sorted(CANONICAL_JOINTS), joint_map.name
        assert len(set(joint_map.joints.values())) == len(joint_map.joints), joint_map.name


@pytest.mark.parametrize(
    ("names", "expected"),
    [
        (MIXAMO_NAMES, MIXAMO),
        (CMU_MOTIONBUILDER_NAMES, CMU_MOTIONBUILDER),
        (CMU_3DSMAX_NAMES, CMU_3DSMAX),
        (BANDAI_NAMES, BANDAI),
    ],
)
def test_match_joint_map_picks_the_rig(names: list[str], expected: JointMap) -> None:
    assert match_joint_map(names) is expected
    assert unmapped_joints(names, expected) == ()


def test_cmu_namings_map_the_same_semantics() -> None:
    # 3dsMax "LeftShoulder" is the upper arm, Motionbuilder "LeftShoulder" the clavicle.
    assert CMU_MOTIONBUILDER.joints["LeftShoulder"] == "LeftShoulder"
    assert CMU_3DSMAX.joints["LeftArm"] == "LeftShoulder"
    assert CMU_3DSMAX.joints["RightHand"] == "RightWrist"
    assert CMU_MOTIONBUILDER.joints["RightToeBase"] == "RightToeBase"
    assert BANDAI.joints["RightForeArm"] == "LowerArm_R"


def test_cmu_unit_is_the_asf_unit() -> None:
    # CMU FAQ: metres = value * (1 / 0.45) * 2.54 / 100.
    assert abs(CMU_CM_PER_UNIT - 5.644444) < 1e-6
    assert CMU_MOTIONBUILDER.cm_per_unit == CMU_3DSMAX.cm_per_unit == CMU_CM_PER_UNIT
    assert BANDAI.cm_per_unit == MIXAMO.cm_per_unit == 1.0


def test_unknown_rig_lists_the_canonical_joints_it_could_not_map() -> None:
    names = [n for n in MIXAMO_NAMES if n not in ("LeftHand", "RightHand", "Neck")]
    with pytest.raises(StarInputError) as caught:
        match_joint_map(names, "robot.bvh")
    message = str(caught.value)
    assert message.startswith("robot.bvh: unknown rig: canonical joints missing: ")
    assert "Neck, LeftHand, RightHand (closest joint map: mixamo" in message


def test_unknown_rig_with_no_overlap_names_the_closest_map() -> None:
    names = [f"bone{k}" for k in range(30)] + ["Hips", "LowerBack", "Spine", "Spine1"]
    with pytest.raises(StarInputError, match="closest joint map: cmu_motionbuilder"):
        match_joint_map(names)


def test_joint_map_rejects_bad_definitions() -> None:
    with pytest.raises(ValueError, match="not covered"):
        dataclasses.replace(MIXAMO, joints={n: n for n in CANONICAL_JOINTS[:-1]})
    with pytest.raises(ValueError, match="cannot insert"):
        dataclasses.replace(BANDAI, inserted={"Spine": 1.5})
    with pytest.raises(ValueError, match="cannot insert"):  # Spine2 has three children
        JointMap("x", {n: n for n in CANONICAL_JOINTS if n != "Spine2"}, {"Spine2": 0.5})
    with pytest.raises(ValueError, match="two canonical joints"):
        dataclasses.replace(MIXAMO, joints={**MIXAMO.joints, "Head": "Neck"})


def _static_root_bvh(root_rotation: str) -> bytes:
    """A ground root above a translating Hips with one child, Bandai-style (6 channels)."""
    channels = "CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation"
    text = (
        f"HIERARCHY\nROOT joint_Root\n{{\nOFFSET 0 0 0\n{channels}\n"
        f"JOINT Hips\n{{\nOFFSET 0 90 0\n{channels}\n"
        f"JOINT Spine\n{{\nOFFSET 10 0 0\n{channels}\n"
        "End Site\n{\nOFFSET 0 0 0\n}\n}\n}\n}\n"
        "MOTION\nFrames:\t2\nFrame Time:\t0.0333333\n"
        f"0 0 0 {root_rotation} 1 90 2 0 0 90 10 0 0 0 0 0\n"
        f"0 0 0 {root_rotation} 3 91 4 10 0 90 10 0 0 0 0 0\n"
    )
    return text.encode()


def test_bvh_drops_a_static_ground_root() -> None:
    motion = bvh.read(pyio.BytesIO(_static_root_bvh("0 0 0")), "ground.bvh")
    assert motion.skeleton.joint_names == ("Hips", "Spine")
    np.testing.assert_array_equal(motion.root_positions_cm, [[1, 90, 2], [3, 91, 4]])
    np.testing.assert_array_equal(motion.skeleton.offsets_cm[1], [10, 0, 0])


def test_bvh_keeps_a_moving_root_and_rejects_its_translating_child() -> None:
    with pytest.raises(StarInputError, match="'Hips' translates"):
        bvh.read(pyio.BytesIO(_static_root_bvh("0 0 5")), "turning.bvh")


def _joint_names(path: Path) -> list[str]:
    """The ROOT/JOINT names of a BVH file's HIERARCHY (cheaper than reading its frames)."""
    header = path.read_bytes().split(b"MOTION", 1)[0].decode()
    return re.findall(r"(?:ROOT|JOINT)\s+(\S+)", header)


def test_shared_mocap_files_match_their_maps(shared_data: Path) -> None:
    expected = {"01": CMU_MOTIONBUILDER, "02": CMU_MOTIONBUILDER, "131": CMU_3DSMAX}
    files = sorted((shared_data / "mocap").glob("*/*.bvh"))
    assert len(files) == 8
    for path in files:
        names = _joint_names(path)
        assert len(names) == (22 if path.parent.name == "bandai" else 31), path.name
        want = BANDAI if path.parent.name == "bandai" else expected[path.stem.split("_")[0]]
        assert match_joint_map(names, path) is want, path.name


def test_bandai_clips_map_to_22_joints_at_30_fps(shared_data: Path) -> None:
    for path in sorted((shared_data / "mocap" / "bandai").glob("*.bvh")):
        raw = io.load_motion(path, canonical=False)
        assert raw.skeleton.num_joints == 21  # joint_Root dropped: static at the origin
        motion = io.load_motion(path)
        assert motion.skeleton.is_canonical
        assert motion.rotations.shape == (raw.num_frames, 22, 4)
        assert motion.fps == pytest.approx(30.0, abs=1e-4)  # Frame Time 0.0333333
        # The root's trajectory is the Bandai Hips' (its position channels), in cm.
        np.testing.assert_array_equal(motion.root_positions_cm, raw.root_positions_cm)
