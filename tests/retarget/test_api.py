"""retarget(): copy semantics, Decision 2 global motion, root height, errors, atomic saves."""

from __future__ import annotations

import numpy as np
import pytest
import torch

import star_retarget.io as star_io
from star_retarget.core import CANONICAL_JOINTS, Character, Motion, Skeleton
from star_retarget.data.procedural import walk_and_clap
from star_retarget.errors import StarError, StarInputError
from star_retarget.geometry.posing import motion_fk
from star_retarget.io import bvh, gltf_write, load_motion
from star_retarget.retarget import METHODS, retarget, save_result
from star_retarget.retarget.feet import motion_contacts, motion_foot_report


@pytest.fixture(scope="module")
def clip(slim) -> Motion:
    return walk_and_clap(slim.skeleton, fps=30.0, walk_s=1.5, clap_s=1.0)


def _positions(motion: Motion) -> torch.Tensor:
    return motion_fk(motion)[1]


def test_copy_keeps_rotations_and_scales_the_root_path(clip, slim, stout) -> None:
    result = retarget(clip, slim, stout, method="copy", root="height")
    assert result.skeleton is stout.skeleton
    assert (result.num_frames, result.fps, result.name) == (clip.num_frames, clip.fps, clip.name)
    # Copy: every local rotation, the root's world rotation included, is the source's
    # (facing is removed and put back with the same F_t). float64 round trip.
    np.testing.assert_allclose(result.rotations, clip.rotations, atol=1e-12)
    # Decision 2: D_B = (v_A h_B / h_A, r_A), so the root path is the source's scaled about
    # its start, vertical motion included, and starts at the source's x/z.
    ratio = stout.height_cm / slim.height_cm
    source_path = clip.root_positions_cm - clip.root_positions_cm[0]
    result_path = result.root_positions_cm - result.root_positions_cm[0]
    np.testing.assert_allclose(result_path, ratio * source_path, atol=1e-9)
    np.testing.assert_allclose(
        result.root_positions_cm[0, [0, 2]], clip.root_positions_cm[0, [0, 2]], atol=1e-12
    )


def test_root_height_puts_the_lowest_joint_where_the_source_has_it(clip, slim, stout) -> None:
    result = retarget(clip, slim, stout)
    # [C]'s floor_diff (Decision 5): frame 0's lowest joint at the source's height.
    source_low = _positions(clip)[0, :, 1].min()
    result_low = _positions(result)[0, :, 1].min()
    torch.testing.assert_close(result_low, source_low, atol=1e-9, rtol=0)
    assert abs(result.root_positions_cm[0, 1] - stout.skeleton.offsets_cm[0, 1]) < 5.0


def test_retarget_onto_its_own_character_is_the_identity(clip, slim) -> None:
    result = retarget(clip, slim, slim)
    np.testing.assert_allclose(result.rotations, clip.rotations, atol=1e-12)
    np.testing.assert_allclose(result.root_positions_cm, clip.root_positions_cm, atol=1e-9)


def test_any_length_and_a_meshless_source(clip, stout) -> None:
    for num_frames in (1, 2, clip.num_frames):
        result = retarget(clip.slice(0, num_frames), None, stout)
        assert result.num_frames == num_frames
        assert np.isfinite(result.root_positions_cm).all()


def test_a_full_rig_is_folded_first(clip, slim, stout) -> None:
    # Add a non-canonical end joint under the head: Decision 1 drops it.
    skeleton = clip.skeleton
    rig = Skeleton(
        skeleton.joint_names + ("HeadTop_End",),
        skeleton.parents + (5,),
        np.concatenate((skeleton.offsets_cm, [[0.0, 20.0, 0.0]])),
    )
    identity = np.tile([1.0, 0.0, 0.0, 0.0], (clip.num_frames, 1, 1))
    rotations = np.concatenate((clip.rotations, identity), axis=1)
    full = Motion(rig, rotations, clip.root_positions_cm, clip.fps, clip.name)
    np.testing.assert_allclose(
        retarget(full, slim, stout).rotations, retarget(clip, slim, stout).rotations, atol=1e-12
    )


def test_unknown_rig_lists_the_missing_canonical_joints(clip, stout) -> None:
    names = tuple("LeftPaw" if n == "LeftHand" else n for n in CANONICAL_JOINTS)
    names = tuple("Noggin" if n == "Head" else n for n in names)
    rig = Skeleton(names, clip.skeleton.parents, clip.skeleton.offsets_cm)
    motion = Motion(rig, clip.rotations, clip.root_positions_cm, clip.fps, "paws")
    with pytest.raises(StarInputError, match="canonical joints missing: Head, LeftHand"):
        retarget(motion, None, stout)


def test_non_canonical_target_is_rejected(clip, stout) -> None:
    names = tuple("Chest" if n == "Spine2" else n for n in CANONICAL_JOINTS)
    odd = Character(
        "Odd",
        Skeleton(names, stout.skeleton.parents, stout.skeleton.offsets_cm),
        stout.rest_vertices_cm,
        stout.faces,
        stout.skinning_weights,
    )
    with pytest.raises(StarError, match=r"target character 'Odd'.*missing: Spine2"):
        retarget(clip, None, odd)


def test_unknown_method_lists_the_known_ones(clip, stout) -> None:
    with pytest.raises(StarError, match="unknown method 'magic'; known: copy"):
        retarget(clip, None, stout, method="magic")


def test_star_uses_the_shipped_model_and_refuses_a_bad_file(clip, stout, tmp_path) -> None:
    assert {"star", "star_optimize"} <= set(METHODS)
    result = retarget(clip, None, stout, method="star")  # the packaged model
    assert result.num_frames == clip.num_frames
    checkpoint = tmp_path / "model.pt"
    checkpoint.write_bytes(b"not a network")
    with pytest.raises(StarError, match=r"model\.pt: not a readable safetensors file"):
        retarget(clip, None, stout, method="star", checkpoint=checkpoint)


def test_io_save_writes_every_output_suffix_and_needs_a_character_for_glb(
    clip, stout, tmp_path
) -> None:
    from star_retarget import io
    from star_retarget.errors import StarInputError

    result = retarget(clip, None, stout)
    assert set(io.supported_suffixes()["output"]) == {".bvh", ".bvh.gz", ".glb"}
    for suffix in io.supported_suffixes()["output"]:
        path = io.save(result, tmp_path / f"walk{suffix}", stout)
        assert path.stat().st_size > 0
    assert (tmp_path / "walk.bvh.gz").read_bytes()[:2] == b"\x1f\x8b"
    with pytest.raises(StarInputError, match="needs the character"):
        io.save(result, tmp_path / "bare.glb")
    with pytest.raises(StarInputError, match="unsupported file type"):
        io.save(result, tmp_path / "walk.fbx", stout)


def test_save_result_bvh_round_trip(clip, slim, stout, tmp_path) -> None:
    result = retarget(clip, slim, stout)
    path = save_result(result, stout, tmp_path / "out" / "walk.bvh")
    back = load_motion(path)
    # BVH stores 6 decimals of cm and degrees: 1e-6 deg x ~100 cm lever ~ 2e-6 cm.
    torch.testing.assert_close(_positions(back), _positions(result), atol=1e-4, rtol=0)
    with pytest.raises(StarInputError, match=r"unsupported file type; expected one of \.bvh"):
        save_result(result, stout, tmp_path / "walk.txt")


def _fail_midway(exception: BaseException):
    def write(motion, stream, **kwargs) -> None:
        stream.write(b"half a file")
        raise exception

    return write


@pytest.mark.parametrize("exception", [KeyboardInterrupt(), OSError("disk full")])
@pytest.mark.parametrize("suffix", ["bvh", "glb"])
def test_a_failing_writer_leaves_no_file(clip, stout, tmp_path, monkeypatch, exception, suffix):
    if suffix == "bvh":
        assert star_io._MOTION_WRITERS[".bvh"] is bvh.write  # the writer save_result reaches
        monkeypatch.setitem(star_io._MOTION_WRITERS, ".bvh", _fail_midway(exception))
    else:
        monkeypatch.setattr(gltf_write, "write", lambda c, m, s: _fail_midway(exception)(m, s))
    result = retarget(clip, None, stout)
    # An OSError of the write is reported as one StarInputError line (io/_atomic.py).
    with pytest.raises(StarInputError if isinstance(exception, OSError) else type(exception)):
        save_result(result, stout, tmp_path / f"walk.{suffix}")
    assert list(tmp_path.iterdir()) == []  # neither the file nor a temporary one


def test_feet_lock_keeps_the_result_on_the_floor(clip, slim, stout) -> None:
    contacts = motion_contacts(clip)
    plain = motion_foot_report(retarget(clip, slim, stout), stout, contacts)
    locked = retarget(clip, slim, stout, feet="lock")
    report = motion_foot_report(locked, stout, contacts)
    assert report.floor_pen_max_cm < 1e-2
    assert report.skate_cm_s <= plain.skate_cm_s + 1e-9  # the procedural walk plants its feet
    assert report.floor_float_cm < 0.1 < plain.floor_float_cm  # Stout's feet are put down
    # Only the legs and the root height change.
    legs = [
        CANONICAL_JOINTS.index(f"{side}{part}")
        for side in ("Left", "Right")
        for part in ("UpLeg", "Leg", "Foot")
    ]
    others = [j for j in range(22) if j not in legs]
    np.testing.assert_array_equal(
        locked.rotations[:, others], retarget(clip, slim, stout).rotations[:, others]
    )


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [({"root": "hips"}, "unknown root policy 'hips'"), ({"feet": "glue"}, "unknown feet mode")],
)
def test_unknown_root_or_feet_is_a_star_error(clip, slim, stout, kwargs, message) -> None:
    with pytest.raises(StarError, match=message):
        retarget(clip, slim, stout, **kwargs)
