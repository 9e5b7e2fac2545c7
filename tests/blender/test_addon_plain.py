"""The add-on's plain modules (no bpy) and ``star blender-addon``; fast, no Blender needed."""

from __future__ import annotations

import ast
import dataclasses
import os
import sys
import tomllib
import zipfile
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import star_retarget
from star_retarget import io
from star_retarget.cli import main
from star_retarget.geometry.posing import motion_fk
from star_retarget.retarget import METHODS
from star_retarget.retarget.footlock import FEET_MODES
from star_retarget.retarget.root import ROOT_POLICIES
from star_retarget.rig import strip_namespace
from star_retarget_blender import bvh_write, glb_anim, pose_math, star_process
from star_retarget_blender.errors import RetargetError

ADDON = Path(__file__).resolve().parents[2] / "src" / "star_retarget_blender"


def _rotations(rng: np.random.Generator, shape: tuple[int, ...]) -> np.ndarray:
    return Rotation.random(int(np.prod(shape)), random_state=rng).as_matrix().reshape(*shape, 3, 3)


def _fk(rig: bvh_write.BvhRig) -> np.ndarray:
    """(T, J, 3) world joint positions of a BvhRig, cm (BVH: position channels replace OFFSET)."""
    num_frames, num_joints = rig.local_rotations.shape[:2]
    world = np.empty_like(rig.local_rotations)
    positions = np.empty((num_frames, num_joints, 3))
    for j, p in enumerate(rig.parents):
        if p < 0:
            world[:, j], positions[:, j] = rig.local_rotations[:, j], rig.root_positions_cm
            continue
        local = rig.joint_positions_cm.get(j, np.broadcast_to(rig.offsets_cm[j], (num_frames, 3)))
        world[:, j] = world[:, p] @ rig.local_rotations[:, j]
        positions[:, j] = positions[:, p] + np.einsum("tij,tj->ti", world[:, p], local)
    return positions


# --- what the add-on may import -------------------------------------------------------------


def test_the_addon_imports_neither_star_retarget_nor_torch() -> None:
    imported = set()
    for path in ADDON.glob("*.py"):
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.Import):
                imported |= {alias.name.split(".")[0] for alias in node.names}
            elif isinstance(node, ast.ImportFrom) and node.level == 0:
                imported.add(node.module.split(".")[0])
    # Blender's Python has the standard library, numpy, bpy and mathutils; nothing of ours.
    allowed = set(sys.stdlib_module_names) | {"numpy", "bpy", "mathutils"}
    assert imported <= allowed, imported - allowed


def test_the_addon_choices_are_stars() -> None:
    assert {m[0] for m in star_process.METHODS} == set(METHODS)
    assert {r[0] for r in star_process.ROOT_POLICIES} == set(ROOT_POLICIES)
    assert star_process.FEET_MODES == FEET_MODES


# --- BVH out ------------------------------------------------------------------------------


def test_euler_xyz_composes_back_including_gimbal_lock() -> None:
    rng = np.random.default_rng(0)
    rotations = _rotations(rng, (200,))
    locked = Rotation.from_euler("XYZ", [[0.3, np.pi / 2, 0.7], [-1.0, -np.pi / 2, 2.0]])
    rotations = np.concatenate([rotations, locked.as_matrix()])
    angles = bvh_write.matrix_to_euler_xyz(rotations)
    # BVH's "Xrotation Yrotation Zrotation" is intrinsic X, Y, Z: scipy's "XYZ".
    back = Rotation.from_euler("XYZ", angles).as_matrix()
    np.testing.assert_allclose(back, rotations, atol=1e-12)


def test_written_bvh_reads_back_in_star_retarget(tmp_path: Path) -> None:
    rng = np.random.default_rng(1)
    # Parents first but not depth first: the file lists Hips, Spine, Head, Leg, Neck, Arm.
    num_frames, parents = 7, [-1, 0, 0, 1, 2, 1]
    offsets = rng.normal(scale=10.0, size=(6, 3))
    moving = rng.normal(size=(num_frames, 3)) + offsets[4]  # a constant one would be an OFFSET
    names = ["Hips", "Spine", "mixamorig:Neck", "Head", "Arm", "Leg"]
    rig = bvh_write.BvhRig(
        names=names,
        parents=parents,
        offsets_cm=offsets,
        local_rotations=_rotations(rng, (num_frames, 6)),
        root_positions_cm=rng.normal(scale=50.0, size=(num_frames, 3)),
        joint_positions_cm={4: moving},
        fps=29.97,
    )
    path = tmp_path / "rig.bvh"
    bvh_write.write_bvh(rig, path)
    with pytest.raises(star_retarget.StarInputError, match="'Arm' translates"):
        io.load_motion(path, canonical=False)  # star takes only the root's translation
    still = dataclasses.replace(rig, joint_positions_cm={})
    bvh_write.write_bvh(still, path)
    motion = io.load_motion(path, canonical=False)
    assert motion.skeleton.joint_names == ("Hips", "Spine", "Head", "Leg", "Neck", "Arm")
    assert motion.fps == pytest.approx(29.97, rel=1e-9)
    _, positions = motion_fk(motion)
    order = [[strip_namespace(n) for n in names].index(n) for n in motion.skeleton.joint_names]
    # %.6f of degrees and cm: 1e-6 cm, and 1.7e-8 rad over a 30 cm arm.
    np.testing.assert_allclose(positions.numpy(), _fk(still)[:, order], atol=1e-5)


def test_write_bvh_refuses_a_child_before_its_parent(tmp_path: Path) -> None:
    rig = bvh_write.BvhRig(
        ["a", "b"], [1, -1], np.zeros((2, 3)), np.tile(np.eye(3), (1, 2, 1, 1)),
        np.zeros((1, 3)), {}, 30.0,
    )  # fmt: skip
    with pytest.raises(RetargetError, match="one tree"):
        bvh_write.write_bvh(rig, tmp_path / "x.bvh")


# --- Blender <-> Y up ---------------------------------------------------------------------


def _armature_world(rng: np.random.Generator):
    """A four-bone chain in a Blender-like armature: object rotated and scaled like an FBX
    import (90° about X, 0.01), bone axes random (Blender's bones point along +Y)."""
    parents = [-1, 0, 1, 1]
    object_world = np.eye(4)
    object_world[:3, :3] = Rotation.from_euler("x", 90, degrees=True).as_matrix() * 0.01
    object_world[:3, 3] = (0.5, -0.2, 0.0)
    bone_rest = np.tile(np.eye(4), (4, 1, 1))
    bone_rest[:, :3, :3] = _rotations(rng, (4,))
    bone_rest[:, :3, 3] = [[0, 100, 0], [0, 110, 2], [5, 150, 0], [-5, 150, 0]]
    return parents, object_world, bone_rest


def _pose(basis: np.ndarray, bone_rest: np.ndarray, parents: list[int]) -> np.ndarray:
    """Blender's FK: P_j = P_p @ B_p^-1 @ B_j @ basis_j."""
    pose = np.empty_like(basis)
    for j, p in enumerate(parents):
        rest_local = bone_rest[j] if p < 0 else np.linalg.inv(bone_rest[p]) @ bone_rest[j]
        pose[:, j] = (np.eye(4) if p < 0 else pose[:, p]) @ rest_local @ basis[:, j]
    return pose


def test_bvh_rig_is_the_armature_in_y_up_cm() -> None:
    rng = np.random.default_rng(2)
    parents, object_world, bone_rest = _armature_world(rng)
    basis = np.tile(np.eye(4), (5, 4, 1, 1))
    basis[..., :3, :3] = _rotations(rng, (5, 4))
    basis[:, 0, :3, 3] = rng.normal(scale=20.0, size=(5, 3))  # the root moves
    posed = object_world @ _pose(basis, bone_rest, parents)
    rig = pose_math.bvh_rig(
        ["Hips", "Spine", "Left Arm", "Right Arm"], parents, object_world @ bone_rest, posed, 60.0
    )
    assert rig.names[2] == "Left_Arm" and not rig.joint_positions_cm
    heads = posed[..., :3, 3] @ pose_math.BLENDER_TO_Y_UP.T * pose_math.CM_PER_METRE
    np.testing.assert_allclose(_fk(rig), heads, atol=1e-9)


def test_bvh_rig_refuses_a_scaled_bone() -> None:
    rng = np.random.default_rng(3)
    parents, object_world, bone_rest = _armature_world(rng)
    basis = np.tile(np.eye(4), (2, 4, 1, 1))
    basis[1, 2, :3, :3] *= 1.1
    posed = object_world @ _pose(basis, bone_rest, parents)
    with pytest.raises(RetargetError, match="bone 'c' is scaled in frame 1"):
        pose_math.bvh_rig(list("abcd"), parents, object_world @ bone_rest, posed, 30.0)


def test_target_pose_and_basis_invert_the_glb_export() -> None:
    """Whatever the joints' own axes in the GLB (the exporter's choice), the bones' basis
    comes back: world deltas do not see a per-joint axis change."""
    rng = np.random.default_rng(4)
    parents, object_world, bone_rest = _armature_world(rng)
    basis = np.tile(np.eye(4), (6, 4, 1, 1))
    basis[..., :3, :3] = _rotations(rng, (6, 4))
    basis[:, 0, :3, 3] = rng.normal(scale=20.0, size=(6, 3))
    axes = np.eye(4)
    axes[:3, :3] = pose_math.BLENDER_TO_Y_UP
    joint_axes = np.tile(np.eye(4), (4, 1, 1))
    joint_axes[:, :3, :3] = _rotations(rng, (4,))
    glb_rest = axes @ object_world @ bone_rest @ joint_axes
    glb_frames = axes @ object_world @ _pose(basis, bone_rest, parents) @ joint_axes
    pose = pose_math.target_pose(glb_rest, glb_frames, object_world, bone_rest)
    np.testing.assert_allclose(pose_math.bone_basis(pose, bone_rest, parents), basis, atol=1e-9)


def test_quaternions_match_scipy_and_are_continuous() -> None:
    rng = np.random.default_rng(5)
    rotations = _rotations(rng, (300, 2))
    q = pose_math.matrix_to_quat_wxyz(rotations)
    reference = Rotation.from_matrix(rotations.reshape(-1, 3, 3)).as_quat()[:, [3, 0, 1, 2]]
    same_or_opposite = np.abs(np.einsum("ti,ti->t", q.reshape(-1, 4), reference))
    np.testing.assert_allclose(same_or_opposite, 1.0, atol=1e-12)
    turning = Rotation.from_euler("y", np.linspace(0, 4 * np.pi, 50)[:, None]).as_matrix()
    q = pose_math.matrix_to_quat_wxyz(turning)
    assert (np.einsum("ti,ti->t", q[1:], q[:-1]) > 0).all()  # no sign flip between frames


def test_check_inheritance_refuses_a_bone_that_does_not_inherit() -> None:
    pose_math.check_inheritance("Hips", True, "FULL", True)
    with pytest.raises(RetargetError, match="target bone 'Hand' does not inherit"):
        pose_math.check_inheritance("Hand", True, "NONE", True)


# --- GLB in -------------------------------------------------------------------------------


def test_glb_nodes_equal_star_retargets_reading(shared_data: Path, tmp_path: Path) -> None:
    target = shared_data / "gltf" / "Xbot.glb"
    clip = shared_data / "mixamo" / "motions" / "r2et_demo" / "Mousey" / "Angry.bvh.gz"
    out = tmp_path / "out.glb"
    argv = ["-q", "retarget", str(clip), "--frames", ":20", "--target", str(target)]
    assert main([*argv, "-o", str(out)]) == 0
    nodes = glb_anim.read_glb_nodes(out)
    motion = io.load_motion(out, canonical=False)
    _, positions = motion_fk(motion)
    assert nodes.frames_world.shape[0] == motion.num_frames == 20
    for j, name in enumerate(motion.skeleton.joint_names):
        k = nodes.index(f"mixamorig:{name}")
        # float32 in the file: 1e-7 of a few metres
        np.testing.assert_allclose(
            nodes.frames_world[:, k, :3, 3] * 100.0, positions[:, j].numpy(), atol=1e-3
        )
    rest = io.load_character(target, canonical=False).skeleton.rest_positions_cm
    names = io.load_character(target, canonical=False).skeleton.joint_names
    k = [nodes.index(f"mixamorig:{name}") for name in names]
    np.testing.assert_allclose(nodes.rest_world[k, :3, 3] * 100.0, rest, atol=1e-3)


@pytest.mark.parametrize(
    ("data", "cause"),
    [(b"", "not a GLB file"), (b"glTF" + b"\0" * 30, "without a JSON chunk")],
)
def test_bad_glb_is_one_line(tmp_path: Path, data: bytes, cause: str) -> None:
    path = tmp_path / "bad.glb"
    path.write_bytes(data)
    with pytest.raises(RetargetError, match=cause):
        glb_anim.read_glb_nodes(path)


# --- star in a subprocess -----------------------------------------------------------------


def _script(folder: Path, name: str, body: str) -> Path:
    path = folder / name
    path.write_text(f"#!/bin/sh\n{body}\n", encoding="utf-8")
    path.chmod(0o755)
    return path


def test_find_star_prefers_preferences_then_env_then_path(tmp_path: Path, monkeypatch) -> None:
    on_path = _script(tmp_path, "star", "exit 0")
    env = _script(tmp_path, "env_star", "exit 0")
    chosen = _script(tmp_path, "my_star", "exit 0")
    monkeypatch.setenv("PATH", str(tmp_path))
    monkeypatch.delenv(star_process.ENV_VAR, raising=False)
    assert star_process.find_star() == str(on_path)
    monkeypatch.setenv(star_process.ENV_VAR, str(env))
    assert star_process.find_star() == str(env)
    assert star_process.find_star(str(chosen)) == str(chosen)
    (tmp_path / "plain").write_text("", encoding="utf-8")
    with pytest.raises(RetargetError, match=r"in preferences .* is not an executable file"):
        star_process.find_star(str(tmp_path / "plain"))
    monkeypatch.delenv(star_process.ENV_VAR)
    monkeypatch.setenv("PATH", str(tmp_path / "nowhere"))
    with pytest.raises(RetargetError, match="'star' command was not found"):
        star_process.find_star()


def test_retarget_command_carries_every_setting() -> None:
    command = star_process.retarget_command(
        "star", "s.bvh", "t.glb", "r.glb", method="optimize", root="in_place", feet_lock=True,
        joint_map="map.json",
    )  # fmt: skip
    assert command == [
        "star", "retarget", "s.bvh", "--target", "t.glb", "-o", "r.glb", "--method", "optimize",
        "--root", "in_place", "--feet", "lock", "--joint-map", "map.json",
    ]  # fmt: skip
    star = star_process.retarget_command("star", "s.bvh", "t.glb", "r.glb", method="star",
                                         root="legs", feet_lock=False, strength=0.6)  # fmt: skip
    assert star[-2:] == ["--option", "strength=0.6"]
    # Only star takes a strength; at 1 (star's own default) none is passed.
    for method, strength in (("optimize", 0.6), ("star", 1.0)):
        assert "--option" not in star_process.retarget_command(
            "star", "s", "t", "r", method=method, root="legs", feet_lock=False, strength=strength
        )
    with pytest.raises(RetargetError, match="unknown method"):
        star_process.retarget_command("star", "s", "t", "r", method="x", root="legs",
                                      feet_lock=False)  # fmt: skip


def test_run_star_passes_stars_line_through(tmp_path: Path) -> None:
    ok = _script(tmp_path, "ok", "echo working; echo 'clip: 3 frames -> t by copy'")
    assert star_process.run_star([str(ok)], 10).summary == "clip: 3 frames -> t by copy"
    failing = _script(tmp_path, "bad", "echo 'star: error: s.bvh: unknown rig' >&2; exit 1")
    with pytest.raises(RetargetError, match=r"^s\.bvh: unknown rig$"):
        star_process.run_star([str(failing)], 10)
    slow = _script(tmp_path, "slow", "sleep 5")
    with pytest.raises(RetargetError, match=r"longer than 0\.2 s"):
        star_process.run_star([str(slow)], 0.2)
    with pytest.raises(RetargetError, match="cannot run"):
        star_process.run_star([str(tmp_path / "missing")], 10)


# --- star blender-addon -------------------------------------------------------------------


def test_blender_addon_zip_holds_the_package_and_its_manifest(tmp_path: Path) -> None:
    path = tmp_path / "addon.zip"
    assert main(["-q", "blender-addon", "-o", str(path)]) == 0
    with zipfile.ZipFile(path) as archive:
        names = set(archive.namelist())
        manifest = tomllib.loads(
            archive.read("star_retarget_blender/blender_manifest.toml").decode()
        )
        init = archive.read("star_retarget_blender/__init__.py").decode()
    expected = {f"star_retarget_blender/{p.name}" for p in ADDON.glob("*.py")}
    assert names == expected | {"star_retarget_blender/blender_manifest.toml"}
    assert manifest["schema_version"] == "1.0.0" and manifest["type"] == "add-on"
    assert manifest["id"] == "star_retarget_blender"
    assert manifest["blender_version_min"] == "4.2.0"
    bl_info = next(
        ast.literal_eval(node.value)
        for node in ast.parse(init).body
        if isinstance(node, ast.Assign) and node.targets[0].id == "bl_info"
    )
    version = ".".join(map(str, bl_info["version"]))
    assert version == manifest["version"] == star_retarget.__version__
    assert bl_info["blender"] == (4, 2, 0)
    again = tmp_path / "again.zip"
    assert main(["-q", "blender-addon", "-o", str(again)]) == 0
    assert again.read_bytes() == path.read_bytes()  # same add-on, same bytes


def test_blender_addon_errors_are_one_line(tmp_path: Path, capsys) -> None:
    assert main(["blender-addon", "-o", str(tmp_path / "addon.tar")]) == 1
    assert (
        capsys.readouterr().err.strip().endswith("addon.tar: the add-on is written as a .zip file")
    )
    (tmp_path / "file").write_text("", encoding="utf-8")
    assert main(["blender-addon", "-o", str(tmp_path / "file" / "addon.zip")]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "cannot write" in err
    assert not any(name.endswith(".tmp") for name in os.listdir(tmp_path))
