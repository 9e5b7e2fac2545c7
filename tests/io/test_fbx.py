"""FBX reading through ufbx: Mixamo characters, clips against their BVH twins, bad input."""

from __future__ import annotations

import io
import multiprocessing
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

import star_retarget.io as star_io
from star_retarget.core import Motion
from star_retarget.errors import StarDependencyError, StarInputError
from star_retarget.geometry.posing import motion_fk, skin_character
from star_retarget.io import fbx, load_character, load_motion
from star_retarget.io._stream import open_binary

from ..fuzz.mutators import fuzz_case, load_seeds

pytest.importorskip("ufbx")

ORTIZ_CLIPS = (
    "Hip Hop Dancing",
    "Hip Hop Dancing2",
    "House Dancing",
    "Removing Driver",
    "Robot Hip Hop Dance",
    "Situp To Idle",
)


def _fk(motion: Motion) -> tuple[torch.Tensor, torch.Tensor]:
    return motion_fk(motion)


def _ufbx_skinned(path: Path, time_s: float | None) -> np.ndarray:
    """ufbx's own skinning of every skinned mesh (V, 3), cm: at the node pose or a time.

    Runs in a child process like the reader itself (ufbx's wrappers can crash a process).
    """
    return fbx._isolated(_ufbx_skinned_in_child, open_binary(path).read(), path, time_s)


def _ufbx_skinned_in_child(data: bytes, path: Path, time_s: float | None) -> np.ndarray:
    with fbx._Scene(data, path, evaluate_skinning=True) as scene:
        evaluated = None
        if time_s is not None:
            stacks = {s.name: s for s in scene.items(scene.scene.anim_stacks)}
            evaluated = scene.scene.evaluate(
                stacks["mixamo.com"].anim, time_s, evaluate_skinning=True
            )
        meshes = scene.items((evaluated or scene.scene).meshes)
        out = [
            np.array(m.skinned_position.values).reshape(-1, 3)
            for m in meshes
            if len(scene.items(m.skin_deformers))
        ]
        if evaluated is not None:
            evaluated.free()
    return np.concatenate(out)


def test_x_bot_maps_to_canonical_and_keeps_its_bind_mesh(shared_data: Path) -> None:
    path = shared_data / "fbx" / "x_bot.fbx"
    character = load_character(path)
    assert character.skeleton.is_canonical and character.metadata["source_unit"] == "0.01 m"
    np.testing.assert_allclose(character.skinning_weights.sum(1), 1.0, atol=1e-12)
    # The file's bind mesh as ufbx skins it at the stored pose (the T-pose), cm = its unit;
    # 1e-4 is the acceptance bound, measured 5.3e-5 (float32 cluster matrices).
    np.testing.assert_allclose(character.rest_vertices_cm, _ufbx_skinned(path, None), atol=1e-4)
    assert character.num_vertices == 14232 + 10514  # Beta_Surface + Beta_Joints


@pytest.mark.slow
def test_samba_frame_matches_ufbx_skinning(shared_data: Path) -> None:
    """Frame 100 of the dance on the full rig: FK + our LBS == ufbx's skinning (~4 s read)."""
    path = shared_data / "fbx" / "samba_dancing.fbx"
    character = fbx.read_character(open_binary(path), path, canonical=False)
    motion = fbx.read_motion(open_binary(path), path)
    assert motion.fps == 30.0 and motion.num_frames == 547
    rotations, positions = _fk(motion.slice(100, 101))
    posed, _ = skin_character(character, rotations[0], positions[0])
    # Same float64 maths on the same matrices: measured 1.1e-13 cm.
    np.testing.assert_allclose(posed.numpy(), _ufbx_skinned(path, 100 / 30.0), atol=1e-6)


def _check_against_bvh(shared_data: Path, name: str) -> None:
    path = shared_data / "mixamo" / "fbx" / "clips" / "Ortiz" / f"{name}.fbx"
    motion = load_motion(path)
    twin = load_motion(
        shared_data / "mixamo" / "motions" / "r2et_demo" / "Ortiz" / f"{name}.bvh.gz"
    )
    assert motion.skeleton.is_canonical and motion.fps == 60.0
    assert motion.num_frames == twin.num_frames
    # World positions of the 22 joints in every frame within the acceptance 1e-2 cm
    # (measured worst 6.3e-3 cm, Hip Hop Dancing2: the two are separate exports of float32
    # curves; the BVH's 6-decimal rounding alone would give ~1e-5 cm).
    torch.testing.assert_close(_fk(motion)[1], _fk(twin)[1], atol=1e-2, rtol=0)
    # Identity = the bind T-pose, as in the BVH: the local rotations agree too (measured
    # worst 2.7e-4 rad, Hip Hop Dancing2).
    dot = np.abs((motion.rotations * twin.rotations).sum(-1)).clip(max=1.0)
    assert 2.0 * np.arccos(dot.min()) < 1e-3


def test_ortiz_clip_equals_its_bvh_twin(shared_data: Path) -> None:
    _check_against_bvh(shared_data, "Situp To Idle")


@pytest.mark.slow
@pytest.mark.parametrize("name", ORTIZ_CLIPS[:-1])
def test_every_ortiz_clip_equals_its_bvh_twin(shared_data: Path, name: str) -> None:
    _check_against_bvh(shared_data, name)


def test_clip_selection(shared_data: Path) -> None:
    path = shared_data / "fbx" / "x_bot.fbx"
    assert fbx.clip_names(open_binary(path), path) == ["Take 001", "mixamo.com"]
    pose = fbx.read_motion(open_binary(path), path)  # the longest take by default
    assert pose.num_frames == 101 and pose.fps == 30.0  # Take 001: 0 to 100/30 s
    assert fbx.default_clip(open_binary(path), path) == 0
    mixamo = fbx.read_motion(open_binary(path), path, clip="mixamo.com")
    assert mixamo.num_frames == 2  # 0 to 1/30 s
    with pytest.raises(StarInputError, match="no animation stack 'Walk'"):
        fbx.read_motion(open_binary(path), path, clip="Walk")
    with pytest.raises(StarInputError, match="index 2 out of range"):
        fbx.read_motion(open_binary(path), path, clip=2)


def test_the_default_take_is_the_longest(shared_data: Path) -> None:
    # x_bot.fbx: "Take 001" (101 frames) over "mixamo.com" (2); samba: the 547-frame dance
    # over an empty 30-frame "Take 001".
    assert star_io.default_clip(shared_data / "fbx" / "x_bot.fbx") == "Take 001"
    samba = shared_data / "fbx" / "samba_dancing.fbx"
    assert star_io.default_clip(samba) == "mixamo.com"
    assert star_io.load_motion(samba, canonical=False).num_frames == 547


@pytest.mark.parametrize(
    "data", [b"", b"Kaydara FBX Binary  \x00\x1a\x00\xe8\x1c\x00\x00", b"; FBX 7.4.0\n{{{"]
)
def test_bad_files_raise_one_line(tmp_path: Path, data: bytes) -> None:
    path = tmp_path / "bad.fbx"
    path.write_bytes(data)
    with pytest.raises(StarInputError, match="not a readable FBX file") as err:
        load_character(path)
    assert str(path) in str(err.value) and "\n" not in str(err.value)


def test_truncated_real_fbx(shared_data: Path) -> None:
    data = (shared_data / "fbx" / "x_bot.fbx").read_bytes()
    with pytest.raises(StarInputError, match="not a readable FBX file"):
        fbx.read_character(io.BytesIO(data[: len(data) // 3]), "cut.fbx")


def test_cluster_vertex_index_out_of_range(shared_data: Path) -> None:
    # Found by the long fuzz job (fbx seed 1 case 504, replayed here by the mutator): nine
    # random bytes in x_bot.fbx turn a skin cluster's vertex index into 2,667,584,527.
    case = fuzz_case("fbx", load_seeds(shared_data, "fbx"), 1, 504)
    with pytest.raises(StarInputError, match="an index outside the mesh's 14232 vertices"):
        fbx.read_character(io.BytesIO(case.data), "x_bot.fbx")


def test_non_finite_bind_pose(shared_data: Path) -> None:
    # Found by the long fuzz job (fbx seed 1 case 7333): eight 0xff bytes in Situp To Idle.fbx
    # make a bind matrix NaN, which reached the Skeleton's own check as an internal error.
    case = fuzz_case("fbx", load_seeds(shared_data, "fbx"), 1, 7333)
    with pytest.raises(StarInputError, match="bind pose: value nan is not within"):
        fbx.read_motion(io.BytesIO(case.data), "Situp To Idle.fbx")


def test_overflowing_skin_bind_matrix(shared_data: Path) -> None:
    # Found by the long fuzz job (fbx seed 1 case 5040): ten random bytes in x_bot.fbx make a
    # skin cluster's bind matrix overflow (RuntimeWarnings, then NaN vertices that reached the
    # Character's own check as an internal error).
    case = fuzz_case("fbx", load_seeds(shared_data, "fbx"), 1, 5040)
    with pytest.raises(StarInputError, match="bind matrices put vertices beyond"):
        fbx.read_character(io.BytesIO(case.data), "x_bot.fbx")


def test_animation_only_file_has_no_character(shared_data: Path) -> None:
    path = shared_data / "mixamo" / "fbx" / "clips" / "Ortiz" / "Situp To Idle.fbx"
    with pytest.raises(StarInputError, match="no skinned mesh"):
        load_character(path)


def _vertices_in_child(path: Path, conn) -> None:
    try:
        conn.send(load_character(path).num_vertices)
    except BaseException as err:  # a process boundary: sent to the test, which fails on it
        conn.send(repr(err))


@pytest.mark.skipif(sys.platform != "linux", reason="batch workers are forked on Linux only")
def test_a_forked_process_reads_fbx_after_its_parent_did(shared_data: Path) -> None:
    # Batch workers are forked after the batch read its FBX target: the fork server that read
    # started is the parent's child, and the worker's first FBX read must not try to use it.
    path = shared_data / "fbx" / "x_bot.fbx"
    vertices = load_character(path).num_vertices  # this process's fork server runs now
    context = multiprocessing.get_context("fork")
    ours, theirs = context.Pipe()
    child = context.Process(target=_vertices_in_child, args=(path, theirs))
    child.start()
    assert ours.poll(120), "the forked reader hung"
    assert ours.recv() == vertices
    child.join()


def test_missing_ufbx_names_the_package(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "ufbx", None)  # import ufbx now raises ImportError
    with pytest.raises(StarDependencyError, match=r"pip install 'ufbx'"):
        fbx.read_character(io.BytesIO(b""), "any.fbx")
