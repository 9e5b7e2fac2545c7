"""Issue 35, Deliver 5: a Z-up rig (spine along +Z, legs along -Z, facing -Y) is found and
turned Y up, so it retargets as the same clip in Y-up axes does; Y-up rigs are untouched."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest
import torch

from star_retarget.cli import ExitStatus, main
from star_retarget.core import Motion
from star_retarget.errors import StarError
from star_retarget.geometry.quat import quat_conjugate, quat_mul, quat_rotate
from star_retarget.io import load_motion, save_motion
from star_retarget.rig import map_rig
from star_retarget.rig.up_axis import axis_vector, to_our_axes

CLIPS = {
    "cmu": "mocap/cmu/02_01.bvh",  # the zero pose is the T-pose
    "bandai": "mocap/bandai/dataset-1_walk_normal_001.bvh",  # zero pose along +X, frame 0 used
    "mixamo": "mixamo/motions/r2et_demo/Ortiz/Angry.bvh.gz",  # folds (Decision 1)
}
TARGET = "mixamo/characters/Kaya.npz"


def z_up(motion: Motion) -> Motion:
    """The same clip in Z-up axes: the whole rig turned +90° about X (Y up -> Z up)."""
    half = math.pi / 4
    r = torch.tensor([math.cos(half), math.sin(half), 0.0, 0.0], dtype=torch.float64)
    q = torch.tensor(motion.rotations, dtype=torch.float64)
    turned = quat_mul(quat_mul(r.expand_as(q), q), quat_conjugate(r).expand_as(q))

    def rotate(v: np.ndarray) -> np.ndarray:
        v = torch.tensor(v, dtype=torch.float64)
        return quat_rotate(r.expand(*v.shape[:-1], 4), v).numpy()

    skeleton = dataclasses.replace(motion.skeleton, offsets_cm=rotate(motion.skeleton.offsets_cm))
    return dataclasses.replace(
        motion, skeleton=skeleton, rotations=turned.numpy(),
        root_positions_cm=rotate(motion.root_positions_cm),
    )  # fmt: skip


@pytest.fixture(scope="module")
def z_files(shared_data: Path, tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    folder = tmp_path_factory.mktemp("zup")
    files = {}
    for name, clip in CLIPS.items():
        files[name] = folder / f"{name}_zup.bvh"
        save_motion(z_up(load_motion(shared_data / clip, canonical=False)), files[name])
    return files


def test_the_z_up_file_is_z_up(z_files: dict[str, Path]) -> None:
    offsets = load_motion(z_files["cmu"], canonical=False).skeleton.offsets_cm
    leg = offsets[1:4].sum(axis=0)  # LHipJoint, LeftUpLeg, LeftLeg: the hips to the knee
    assert leg[2] < 0 and abs(leg[2]) > 5 * abs(leg[1])  # down along -Z, not -Y


@pytest.mark.parametrize("name", sorted(CLIPS))
def test_a_z_up_rig_canonicalizes_as_its_y_up_twin(
    shared_data: Path, z_files: dict[str, Path], name: str
) -> None:
    ours, turned = load_motion(shared_data / CLIPS[name]), load_motion(z_files[name])
    assert turned.num_frames == ours.num_frames
    dots = np.abs((ours.rotations * turned.rotations).sum(axis=-1))  # |q·q'| = 1: same turn
    # The BVH writer's 6 decimals: about 1e-6 degrees and 1e-6 cm.
    np.testing.assert_allclose(dots, 1.0, atol=1e-9)
    np.testing.assert_allclose(turned.root_positions_cm, ours.root_positions_cm, atol=1e-4)
    np.testing.assert_allclose(turned.skeleton.offsets_cm, ours.skeleton.offsets_cm, atol=1e-4)


@pytest.mark.parametrize("name", sorted(CLIPS))
def test_y_up_rigs_keep_their_axes(shared_data: Path, name: str) -> None:
    raw = load_motion(shared_data / CLIPS[name], canonical=False)
    mapping = map_rig(raw.skeleton, name)
    full = mapping.apply(raw)
    assert to_our_axes(full, mapping.joint_map) is full


def test_given_axes_and_bad_ones(shared_data: Path, z_files: dict[str, Path]) -> None:
    raw = load_motion(z_files["cmu"], canonical=False)
    mapping = map_rig(raw.skeleton, "cmu")
    full = mapping.apply(raw)
    found = to_our_axes(full, mapping.joint_map)
    given = to_our_axes(full, mapping.joint_map, up="z", forward="-y")
    np.testing.assert_array_equal(given.rotations, found.rotations)
    assert axis_vector("-z").tolist() == [0.0, 0.0, -1.0]
    with pytest.raises(StarError, match="two different axes"):
        to_our_axes(full, mapping.joint_map, up="z", forward="-z")
    with pytest.raises(StarError, match="expected one of"):
        axis_vector("w")


def test_a_z_up_clip_through_the_cli(
    shared_data: Path, z_files: dict[str, Path], tmp_path: Path, capsys
) -> None:
    outs = {}
    for label, clip in (("y", shared_data / CLIPS["cmu"]), ("z", z_files["cmu"])):
        outs[label] = tmp_path / f"{label}.bvh"
        argv = ["-q", "retarget", str(clip), "--target", str(shared_data / TARGET)]
        # Copy: the axes alone decide its output, so the two clips must agree to rounding.
        assert main([*argv, "--method", "copy", "-o", str(outs[label])]) == ExitStatus.OK
    y, z = load_motion(outs["y"]), load_motion(outs["z"])
    np.testing.assert_allclose(np.abs((y.rotations * z.rotations).sum(-1)), 1.0, atol=1e-6)
    np.testing.assert_allclose(z.root_positions_cm, y.root_positions_cm, atol=1e-3)
    argv = ["retarget", str(z_files["cmu"]), "--target", str(shared_data / TARGET)]
    code = main([*argv, "--up", "z", "--forward", "-z", "-o", str(tmp_path / "bad.bvh")])
    err = capsys.readouterr().err
    assert code == ExitStatus.ERROR and err.count("\n") == 1 and "two different axes" in err
