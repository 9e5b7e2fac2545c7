"""The add-on in headless Blender 4.2: the bpy module (pip install "star-retarget[blender]").

Each test builds the zip with ``star blender-addon``, installs it into a fresh Blender user
folder and runs ``blender_scene.py`` in its own process; the add-on's ``star`` is this
checkout's (``$STAR_RETARGET_STAR``, a wrapper of ``python -m star_retarget``). The check of
issue 37: the new action's world joint positions equal those of ``star retarget``'s own GLB
output from the same inputs and options, read with star_retarget.io, within 0.01 cm on
every frame and joint. The inputs the add-on handed over are checked against the original
files too (axes and units on the way in).
"""

from __future__ import annotations

import importlib.util
import json
import os
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest

from star_retarget import io
from star_retarget.cli import main
from star_retarget.geometry.posing import motion_fk
from star_retarget.rig import strip_namespace

pytestmark = [
    pytest.mark.slow,
    pytest.mark.skipif(
        importlib.util.find_spec("bpy") is None,
        reason="bpy is not installed (pip install 'star-retarget[blender]')",
    ),
]

SCENE_SCRIPT = Path(__file__).with_name("blender_scene.py")
SRC = Path(__file__).resolve().parents[2] / "src"
# Issue 37's tolerance, cm.
POSITION_TOL_CM = 0.01
FBX_CLIP = "mixamo/fbx/clips/Ortiz/Situp To Idle.fbx"
CMU_CLIP = "mocap/cmu/02_01.bvh"
# Blender's BVH importer makes one file unit global_scale Blender units (metres); 0.01 makes
# it a centimetre, which is how star-retarget reads BVH units, so both read the same rig.
CMU_SCALE = 0.01


def _star_wrapper(folder: Path) -> Path:
    """An executable ``star`` that runs this checkout's star_retarget."""
    path = folder / "star"
    path.write_text(
        f'#!/bin/sh\nPYTHONPATH="{SRC}" exec "{sys.executable}" -m star_retarget "$@"\n',
        encoding="utf-8",
    )
    path.chmod(0o755)
    return path


def _run_scene(tmp_path: Path, spec: dict) -> tuple[dict, dict]:
    """Build and install the add-on, run the scene script; its JSON record and arrays."""
    zip_path = tmp_path / "star_retarget_blender.zip"
    assert main(["-q", "blender-addon", "-o", str(zip_path)]) == 0
    out = tmp_path / "scene.npz"
    spec = {**spec, "zip": str(zip_path), "out": str(out)}
    spec_path = tmp_path / "spec.json"
    spec_path.write_text(json.dumps(spec), encoding="utf-8")
    env = {
        **os.environ,
        "BLENDER_USER_RESOURCES": str(tmp_path / "blender_user"),  # never the user's own
        "STAR_RETARGET_STAR": str(_star_wrapper(tmp_path)),
    }
    done = subprocess.run(
        [sys.executable, str(SCENE_SCRIPT), str(spec_path)],
        env=env,
        capture_output=True,
        text=True,
        timeout=900,
        check=False,
    )
    assert done.returncode == 0, done.stderr[-3000:]
    record = json.loads(Path(f"{out}.json").read_text(encoding="utf-8"))
    arrays = dict(np.load(out)) if out.exists() else {}
    return record, arrays


def _reference_positions(work: Path, options: list[str], tmp_path: Path) -> dict[str, np.ndarray]:
    """star retarget's own GLB output from the add-on's inputs: joint name -> (T, 3) cm."""
    reference = tmp_path / f"reference_{work.name}.glb"
    argv = ["-q", "retarget", str(work / "source.bvh"), "--target", str(work / "target.glb")]
    assert main([*argv, "-o", str(reference), *options]) == 0
    motion = io.load_motion(reference, canonical=False)
    _, positions = motion_fk(motion)
    return {name: positions[:, j].numpy() for j, name in enumerate(motion.skeleton.joint_names)}


def _max_error_cm(record: dict, arrays: dict, reference: dict[str, np.ndarray]) -> float:
    heads = arrays["heads_cm"]  # (T, J, 3), Blender bone order
    names = [strip_namespace(name) for name in record["bone_names"]]
    assert sorted(names) == sorted(reference), "the action and star's output differ in joints"
    assert len(heads) == len(next(iter(reference.values())))
    return max(float(np.abs(heads[:, j] - reference[name]).max()) for j, name in enumerate(names))


def _check_runs(record: dict, arrays: dict) -> None:
    """FINISHED twice, two actions, the first one and the source untouched."""
    assert record["result_0"] == record["result_1"] == ["FINISHED"]
    assert record["bl_options"] == ["REGISTER", "UNDO"]
    first, second = record["action_names"]
    assert first != second and first.startswith(record["source_action"])
    np.testing.assert_array_equal(arrays["first_keys_after"], arrays["first_keys"])
    np.testing.assert_array_equal(arrays["source_after"], arrays["source_before"])


def _check_panel(record: dict) -> None:
    """The N panel: tab STaR, every setting, the target's meshes, one Retarget button."""
    panel = record["panel"]
    assert panel["where"] == ["VIEW_3D", "UI", "STaR"]
    settings = ["source", "action", "target", "method", "root", "feet_lock", "use_frame_range"]
    assert panel["props"] == [*settings, "joint_map"]
    assert panel["labels"] == ["Beta_Joints", "Beta_Surface"]  # x_bot's two meshes
    assert panel["button"] == ["star_retarget.retarget", "Retarget"]
    assert panel["operator"] == {"source": "Armature.001", "target": "Armature", "method": "copy"}


def _canonical_positions(path: Path, **kwargs) -> np.ndarray:
    _, positions = motion_fk(io.load_motion(path, **kwargs))
    return positions.numpy()


def test_fbx_clip_onto_fbx_character_equals_star_output(shared_data: Path, tmp_path: Path) -> None:
    work = tmp_path / "work"
    options = {"method": "star", "root": "height", "feet_lock": True}
    spec = {
        "install": "classic",
        "target_fbx": str(shared_data / "fbx" / "x_bot.fbx"),
        "source": {"fbx": str(shared_data / FBX_CLIP)},
        "runs": [{**options, "keep_files": str(work)}, {"method": "copy"}],
    }
    record, arrays = _run_scene(tmp_path, spec)
    _check_runs(record, arrays)
    _check_panel(record)
    reference = _reference_positions(work, ["--method", "star", "--root", "height", "--feet",
                                            "lock"], tmp_path)  # fmt: skip
    error = _max_error_cm(record, arrays, reference)
    print(
        f"FBX pair: max world position error {error:.6g} cm over {len(arrays['heads_cm'])} frames"
    )
    assert error <= POSITION_TOL_CM

    # What the add-on handed over is the scene's clip and character (axes, cm).
    handed = _canonical_positions(work / "source.bvh")
    original = _canonical_positions(shared_data / FBX_CLIP)
    source_error = float(np.abs(handed - original).max())
    print(f"FBX pair: source.bvh against the FBX clip {source_error:.3g} cm")
    assert source_error <= POSITION_TOL_CM
    exported = io.load_character(work / "target.glb").skeleton.rest_positions_cm
    own = io.load_character(shared_data / "fbx" / "x_bot.fbx").skeleton.rest_positions_cm
    target_error = float(np.abs(exported - own).max())
    print(f"FBX pair: target.glb skeleton against x_bot.fbx {target_error:.3g} cm")
    assert target_error <= POSITION_TOL_CM


def test_cmu_bvh_imported_in_blender_onto_fbx_character(shared_data: Path, tmp_path: Path) -> None:
    work = tmp_path / "work"
    spec = {
        "install": "extension",
        "target_fbx": str(shared_data / "fbx" / "x_bot.fbx"),
        "source": {"bvh": str(shared_data / CMU_CLIP), "scale": CMU_SCALE},
        "runs": [{"method": "star", "keep_files": str(work)}, {"method": "copy"}],
    }
    record, arrays = _run_scene(tmp_path, spec)
    assert record["module"] == "bl_ext.user_default.star_retarget_blender"
    assert record["fps"] == 120
    _check_runs(record, arrays)
    reference = _reference_positions(work, ["--method", "star"], tmp_path)
    error = _max_error_cm(record, arrays, reference)
    print(f"CMU BVH: max world position error {error:.6g} cm over {len(arrays['heads_cm'])} frames")
    assert error <= POSITION_TOL_CM
    handed = _canonical_positions(work / "source.bvh")
    original = _canonical_positions(shared_data / CMU_CLIP)
    source_error = float(np.abs(handed - original).max())
    print(f"CMU BVH: source.bvh against the CMU file {source_error:.3g} cm")
    assert source_error <= POSITION_TOL_CM


def test_failures_are_one_clear_message_and_change_nothing(
    shared_data: Path, tmp_path: Path
) -> None:
    spec = {
        "install": "classic",
        "target_fbx": str(shared_data / "fbx" / "x_bot.fbx"),
        "source": {"fbx": str(shared_data / FBX_CLIP)},
        "errors": True,
    }
    record, _ = _run_scene(tmp_path, spec)
    messages = record["messages"]
    print(json.dumps(messages, indent=1))
    assert all("\n" not in m and "Traceback" not in m for m in messages.values())
    assert "'star' command was not found" in messages["no_star"]
    assert "/nonexistent/star" in messages["bad_star_path"]
    # star's own line, its input named as the armature it came from
    assert "source 'Stick': unknown rig" in messages["unmappable_rig"]
    assert "has no action" in messages["no_action"]
    assert "works in Object or Pose mode" in messages["edit_mode"]
    assert "'Stick' is not in the view layer" in messages["not_in_view_layer"]
    assert "265 frames long" in messages["long_clip"] and "limit of 10" in messages["long_clip"]
    assert record["target_untouched"]


def _validate_extension(path: Path) -> subprocess.CompletedProcess:
    """Blender's own extension validator (bl_pkg's ``blender_ext.py validate``) on a zip."""
    bpy_folder = Path(next(iter(importlib.util.find_spec("bpy").submodule_search_locations)))
    (validator,) = bpy_folder.glob("*/scripts/addons_core/bl_pkg/cli/blender_ext.py")
    return subprocess.run(
        [sys.executable, str(validator), "validate", str(path)],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )


def test_zip_is_a_valid_extension(tmp_path: Path) -> None:
    path = tmp_path / "addon.zip"
    assert main(["-q", "blender-addon", "-o", str(path)]) == 0
    done = _validate_extension(path)
    assert done.returncode == 0 and "Success" in done.stdout, done.stdout + done.stderr
    # The validator does refuse a bad manifest (a tagline may not end with punctuation).
    broken = tmp_path / "broken.zip"
    with zipfile.ZipFile(path) as source, zipfile.ZipFile(broken, "w") as target:
        for name in source.namelist():
            data = source.read(name)
            if name.endswith("blender_manifest.toml"):
                data = data.replace(b'tagline = "', b'tagline = "Broken. ').replace(
                    b'star-retarget"\n', b'star-retarget."\n'
                )
            target.writestr(name, data)
    assert _validate_extension(broken).returncode != 0
