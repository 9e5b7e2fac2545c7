"""Results written onto a GLB character's own full rig: every joint, materials, fingers."""

from __future__ import annotations

import json
import shutil
import struct
import subprocess
from pathlib import Path

import numpy as np
import pytest
import torch

from star_retarget import io
from star_retarget.cli import main
from star_retarget.geometry import quat_angle
from star_retarget.geometry.posing import motion_fk
from star_retarget.io import gltf
from star_retarget.io._stream import open_binary
from star_retarget.rig import to_canonical

SCRIPTS = Path(__file__).resolve().parents[2] / "scripts"


def _document(path: Path) -> dict:
    data = path.read_bytes()
    (length,) = struct.unpack_from("<I", data, 12)
    return json.loads(data[20 : 20 + length])


def _finger_angles(motion, name: str = "LeftHandIndex2") -> np.ndarray:
    return quat_angle(torch.tensor(motion.rotations[:, motion.skeleton.index(name)])).numpy()


@pytest.fixture(scope="module", params=["Xbot", "Soldier"])
def full_rig_outputs(
    request: pytest.FixtureRequest, shared_data: Path, tmp_path_factory: pytest.TempPathFactory
) -> tuple[Path, dict[str, tuple[Path, Path]]]:
    """A GLB target and its results (GLB, BVH) from a Mixamo clip and from CMU 02_01."""
    target = shared_data / "gltf" / f"{request.param}.glb"
    mixamo = shared_data / "mixamo" / "motions" / "r2et_demo" / "Mousey" / "Angry.bvh.gz"
    cmu = shared_data / "mocap" / "cmu" / "02_01.bvh"
    folder = tmp_path_factory.mktemp(request.param)
    outputs = {}
    for label, clip in (("mixamo", mixamo), ("cmu", cmu)):
        glb, bvh = folder / f"{label}.glb", folder / f"{label}.bvh"
        argv = ["retarget", str(clip), "--frames", ":40", "--target", str(target)]
        assert main([*argv, "-o", str(glb), "-o", str(bvh), "--quiet"]) == 0
        outputs[label] = (glb, bvh)
    return target, outputs


def test_output_glb_is_the_target_file_with_the_new_clip(
    full_rig_outputs: tuple[Path, dict[str, tuple[Path, Path]]],
) -> None:
    target, outputs = full_rig_outputs
    source_doc = _document(target)
    rig = gltf.read_character(open_binary(target), target, canonical=False).skeleton
    for glb, bvh in outputs.values():
        doc = _document(glb)
        for key in ("materials", "textures", "images", "samplers", "meshes", "skins"):
            assert len(doc.get(key, [])) == len(source_doc.get(key, [])), key
        assert [n.get("name") for n in doc["nodes"]] == [n.get("name") for n in source_doc["nodes"]]
        assert [a["name"] for a in doc["animations"]] in (["Angry"], ["02_01"])
        written = gltf.read_motion(open_binary(glb), glb)
        assert written.skeleton.joint_names == rig.joint_names  # every joint of the rig
        assert written.num_frames == 40
        from_bvh = io.load_motion(bvh, canonical=False)
        assert from_bvh.skeleton.joint_names == rig.joint_names
        # The same pose in both files: canonical world positions agree (float32 metres in
        # the GLB, 6 decimals in the BVH).
        a = motion_fk(to_canonical(written))[1]
        b = motion_fk(to_canonical(from_bvh))[1]
        torch.testing.assert_close(a, b, atol=2e-3, rtol=0)
    # Fingers move with a Mixamo source (it has them) and stay at rest with CMU's.
    mixamo_fingers = _finger_angles(gltf.read_motion(open_binary(outputs["mixamo"][0]), target))
    cmu_fingers = _finger_angles(gltf.read_motion(open_binary(outputs["cmu"][0]), target))
    assert np.ptp(mixamo_fingers) > 0.05
    assert cmu_fingers.max() < 1e-5  # float32 round trip of the bind pose


def _glb_checker() -> list[str]:
    """The command that runs scripts/glb_check.mjs, or skip when node or its packages are
    missing (``cd scripts && npm ci`` installs them, pinned by scripts/package-lock.json)."""
    node = shutil.which("node")
    if node is None:
        pytest.skip("node not found (the Khronos validator and three.js run on Node.js)")
    probe = "await import('gltf-validator'); await import('three');"
    found = subprocess.run(
        [node, "--input-type=module", "-e", probe], cwd=SCRIPTS, capture_output=True
    )
    if found.returncode != 0:
        pytest.skip("gltf-validator / three not installed: cd scripts && npm ci")
    return [node, str(SCRIPTS / "glb_check.mjs")]


def test_outputs_pass_the_khronos_validator_and_load_in_three_js(
    full_rig_outputs: tuple[Path, dict[str, tuple[Path, Path]]],
) -> None:
    # What Blender and three.js users get: 0 validator errors, and three.js's GLTFLoader
    # finds every bone, skinned mesh and material that it finds in the target, and one clip.
    # (The target itself may have errors: three.js's Soldier.glb has 36, repaired on output.)
    target, outputs = full_rig_outputs
    command = _glb_checker()
    glbs = [target] + [glb for glb, _ in outputs.values()]
    done = subprocess.run([*command, *map(str, glbs)], capture_output=True, text=True, timeout=600)
    reports = [json.loads(line) for line in done.stdout.splitlines()]
    assert len(reports) == len(glbs), done.stderr
    source, results = reports[0], reports[1:]
    for report in results:
        assert report["errors"] == 0, report
        assert report["bones"] == source["bones"] > 0, report  # the skins' joints
        assert report["skinnedMeshes"] == source["skinnedMeshes"] > 0
        assert report["materials"] == source["materials"] and report["materials"]
        assert len(report["clips"]) == 1, report["clips"]


def test_bvh_end_sites_are_not_zero(shared_data: Path, tmp_path: Path) -> None:
    target = shared_data / "gltf" / "Xbot.glb"
    clip = shared_data / "mocap" / "cmu" / "02_01.bvh"
    out = tmp_path / "x.bvh"
    assert (
        main(
            ["retarget", str(clip), "--frames", ":5", "--target", str(target), "-o", str(out), "-q"]
        )
        == 0
    )
    lines = out.read_text().splitlines()
    ends = [lines[k + 2].split()[1:] for k, line in enumerate(lines) if line.strip() == "End Site"]
    assert len(ends) == 15  # Xbot's leaves: head top, two eyes, ten finger tips, two toe ends
    for offset in ends:
        assert np.linalg.norm(np.array(offset, dtype=float)) > 0.5


def test_end_sites_reach_the_end_of_the_mesh(tmp_path: Path) -> None:
    from star_retarget.data.humanoid import STOUT, make_humanoid
    from star_retarget.data.procedural import walk_and_clap

    stout = make_humanoid(STOUT)
    path = io.save(
        walk_and_clap(stout.skeleton, 10.0, walk_s=0.3, clap_s=0.1), tmp_path / "a.bvh", stout
    )
    lines = path.read_text().splitlines()
    joints = [line.split()[1] for line in lines if line.strip().startswith(("ROOT", "JOINT"))]
    ends = [np.array(lines[k + 2].split()[1:], dtype=float)
            for k, line in enumerate(lines) if line.strip() == "End Site"]  # fmt: skip
    leaves = [
        j for j in joints if j in ("Head", "LeftToeBase", "LeftHand", "RightHand", "RightToeBase")
    ]
    assert len(ends) == len(leaves) == 5
    head = ends[[n for n in joints if n in leaves].index("Head")]
    top = stout.rest_vertices_cm[:, 1].max() - stout.skeleton.rest_positions_cm[5, 1]
    np.testing.assert_allclose(np.linalg.norm(head), top, rtol=0.05)  # the top of the head
