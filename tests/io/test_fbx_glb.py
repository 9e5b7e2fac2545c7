"""A GLB output onto an FBX target keeps the target's whole rig and materials (issue 34),
as a GLB target's does (tests/io/test_gltf_full_rig.py)."""

from __future__ import annotations

import json
import struct
import subprocess
from pathlib import Path

import numpy as np
import pytest
import torch

from star_retarget import io, rig
from star_retarget.cli import main
from star_retarget.geometry import quat_angle
from star_retarget.geometry.posing import motion_fk
from star_retarget.io import fbx, gltf
from star_retarget.io._stream import open_binary

from .test_gltf_full_rig import _glb_checker


def _document(path: Path) -> dict:
    data = path.read_bytes()
    (length,) = struct.unpack_from("<I", data, 12)
    return json.loads(data[20 : 20 + length])


@pytest.fixture(scope="module")
def fbx_outputs(shared_data: Path, tmp_path_factory: pytest.TempPathFactory):
    """x_bot.fbx, its full look, and the GLB and BVH results of a Mixamo clip and CMU 02_01."""
    target = shared_data / "fbx" / "x_bot.fbx"
    clips = {
        "mixamo": shared_data / "mixamo" / "motions" / "r2et_demo" / "Mousey" / "Angry.bvh.gz",
        "cmu": shared_data / "mocap" / "cmu" / "02_01.bvh",
    }
    folder = tmp_path_factory.mktemp("fbx_target")
    outputs = {}
    for label, clip in clips.items():
        glb, bvh = folder / f"{label}.glb", folder / f"{label}.bvh"
        argv = ["retarget", str(clip), "--frames", ":40", "--target", str(target)]
        assert main([*argv, "-o", str(glb), "-o", str(bvh), "--quiet"]) == 0
        outputs[label] = (glb, bvh)
    look = fbx.read_look(open_binary(target), target, canonical=False)
    return target, look, outputs


def test_the_glb_has_the_fbx_rig_meshes_and_materials(fbx_outputs) -> None:
    _, look, outputs = fbx_outputs
    full_rig = look.character.skeleton
    assert full_rig.num_joints == 65  # every bone of x_bot.fbx, not the canonical 22
    assert [m["name"] for m in look.materials] == ["Beta_HighLimbsGeoSG3", "Beta_Joints_MAT1"]
    for glb, bvh in outputs.values():
        doc = _document(glb)
        assert len(doc["skins"][0]["joints"]) == full_rig.num_joints
        assert [m["name"] for m in doc["materials"]] == [m["name"] for m in look.materials]
        for written, wanted in zip(doc["materials"], look.materials, strict=True):
            color = written["pbrMetallicRoughness"]["baseColorFactor"]
            np.testing.assert_allclose(color, wanted["base_color"], atol=1e-6)
        primitives = doc["meshes"][0]["primitives"]
        assert sorted(p["material"] for p in primitives) == [0, 1]  # one per material
        # Each material's faces are the FBX file's faces of that material.
        counts = [doc["accessors"][p["indices"]]["count"] // 3 for p in primitives]
        assert sorted(counts) == sorted(np.bincount(look.face_materials).tolist())
        assert all("NORMAL" in p["attributes"] for p in primitives)
        written = gltf.read_motion(open_binary(glb), glb)
        assert written.skeleton.joint_names == full_rig.joint_names and written.num_frames == 40
        from_bvh = io.load_motion(bvh, canonical=False)
        assert from_bvh.skeleton.joint_names == full_rig.joint_names  # the BVH has every joint
        a = motion_fk(rig.to_canonical(written))[1]
        b = motion_fk(rig.to_canonical(from_bvh))[1]
        torch.testing.assert_close(a, b, atol=2e-3, rtol=0)  # float32 m against 6 decimals


def test_the_glb_mesh_is_the_fbx_mesh_in_its_bind_pose(fbx_outputs) -> None:
    _, look, outputs = fbx_outputs
    glb = outputs["cmu"][0]
    character = gltf.read_character(open_binary(glb), glb, canonical=False)
    assert character.num_vertices == look.character.num_vertices
    # Float32 metres: 1e-5 m of the positions, 1e-4 cm after the unit.
    np.testing.assert_allclose(
        character.rest_vertices_cm, look.character.rest_vertices_cm, atol=2e-3, rtol=0
    )


def test_fingers_follow_a_mixamo_source(fbx_outputs) -> None:
    _, look, outputs = fbx_outputs
    finger = next(n for n in look.character.skeleton.joint_names if n.endswith("LeftHandIndex2"))

    def angles(label: str) -> np.ndarray:
        motion = gltf.read_motion(open_binary(outputs[label][0]), outputs[label][0])
        index = motion.skeleton.index(finger)
        return quat_angle(torch.tensor(motion.rotations[:, index])).numpy()

    assert np.ptp(angles("mixamo")) > 0.05
    assert angles("cmu").max() < 1e-5  # float32 round trip of the bind pose


def test_outputs_pass_the_khronos_validator(fbx_outputs) -> None:
    _, look, outputs = fbx_outputs
    command = _glb_checker()
    glbs = [str(glb) for glb, _ in outputs.values()]
    done = subprocess.run([*command, *glbs], capture_output=True, text=True, timeout=600)
    reports = [json.loads(line) for line in done.stdout.splitlines()]
    assert len(reports) == len(glbs), done.stderr
    for report in reports:
        assert report["errors"] == 0, report
        assert report["bones"] == look.character.skeleton.num_joints, report
        assert report["materials"] == [m["name"] for m in look.materials]
