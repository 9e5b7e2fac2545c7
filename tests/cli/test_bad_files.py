"""Issue 16: every failure kind found by fuzzing, rebuilt from a real shared file mutated here.

Each case goes through ``star inspect --json`` in-process and must end in one stderr line that
names the file and the field, with exit status 1 (never an internal error, a hang, a
RuntimeWarning or a non-JSON ``Infinity``).
"""

from __future__ import annotations

import gzip
import json
import shutil
import struct
import warnings
import zipfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from star_retarget.cli import main

from ..fuzz.mutators import build_glb, split_glb

GLB = "gltf/Soldier.glb"
NPZ = "mixamo/characters/Castle_Guard.npz"
BVH_GZ = "mixamo/motions/r2et_demo/Ortiz/Angry.bvh.gz"


def assert_error(path: Path, cause: str, capsys: pytest.CaptureFixture[str]) -> None:
    """``star inspect --json path`` fails with one line naming the file and ``cause``."""
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a RuntimeWarning on the way is a failure too
        assert main(["inspect", "--json", str(path)]) == 1
    captured = capsys.readouterr()
    assert captured.out == ""
    assert captured.err.count("\n") == 1, captured.err
    assert captured.err.startswith(f"star: error: {path}: "), captured.err
    assert cause in captured.err, captured.err


# ---------------------------------------------------------------------------------- glTF


def mutated_glb(shared_data: Path, tmp_path: Path, edit: Callable[[dict[str, Any]], None]) -> Path:
    document, binary = split_glb((shared_data / GLB).read_bytes())
    edit(document)
    path = tmp_path / "mutated.glb"
    path.write_bytes(build_glb(document, binary))
    return path


def _own_child(d: dict[str, Any]) -> None:
    d["nodes"][5]["children"].append(5)


def _cycle(d: dict[str, Any]) -> None:
    d["nodes"][7]["children"] = [*d["nodes"][7].get("children", []), 0]  # 0 is the root


def _second_parent(d: dict[str, Any]) -> None:
    d["nodes"][1].setdefault("children", []).append(d["nodes"][0]["children"][1])


def _set(*path: Any) -> Callable[[dict[str, Any]], None]:
    def edit(document: dict[str, Any]) -> None:
        target = document
        for key in path[:-2]:
            target = target[key]
        target[path[-2]] = path[-1]

    return edit


def _ibm_not_mat4(d: dict[str, Any]) -> None:
    d["accessors"][d["skins"][0]["inverseBindMatrices"]]["type"] = "VEC4"


def _ibm_offset_past_the_end(d: dict[str, Any]) -> None:
    # The inverse bind matrices are read as a character and as a motion alike.
    d["bufferViews"][d["accessors"][d["skins"][0]["inverseBindMatrices"]]["bufferView"]][
        "byteOffset"
    ] = 2**40


GLTF_CASES = {
    "own child": (_own_child, "nodes[5].children: node 5 already has parent"),
    "cycle": (_cycle, "the node hierarchy has a cycle"),
    "two parents": (_second_parent, "already has parent 0"),
    "null accessor": (_set("accessors", 0, None), "accessors[0]: expected an object"),
    "null node": (_set("nodes", 3, None), "nodes[3]: expected an object"),
    "child out of range": (_set("nodes", 0, "children", 0, 999), "index 999 out of range"),
    "skin joint out of range": (_set("skins", 0, "joints", 2, 68), "skins[0].joints[2]"),
    "count is a string": (_set("accessors", 4, "count", "12"), "accessors[4].count"),
    "IBM not MAT4": (_ibm_not_mat4, "type VEC4, expected MAT4"),
    "4-value translation": (_set("nodes", 2, "translation", [0, 0, 0, 0]), "nodes[2].translation"),
    "negative byteOffset": (_set("bufferViews", 0, "byteOffset", -8), "bufferViews[0].byteOffset"),
    "byteOffset past the end": (_ibm_offset_past_the_end, "reads past the end of its buffer"),
    "NaN rotation": (
        _set("nodes", 4, "rotation", [float("nan")] * 4),
        "nodes[4].rotation: expected 4 finite numbers",
    ),
}


@pytest.mark.parametrize("case", sorted(GLTF_CASES))
def test_gltf_structure_errors(
    case: str, shared_data: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    edit, cause = GLTF_CASES[case]
    assert_error(mutated_glb(shared_data, tmp_path, edit), cause, capsys)


def test_gltf_buffer_uri_that_is_not_a_file(
    shared_data: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    document, _ = split_glb((shared_data / GLB).read_bytes())
    document["buffers"][0]["uri"] = "/dev/zero"  # read_bytes would never return
    path = tmp_path / "device.gltf"
    path.write_text(json.dumps(document))
    assert_error(path, "buffers[0].uri: '/dev/zero' is not a file", capsys)


# --------------------------------------------------------------------------------- bvh.gz


def corrupt_gzip(shared_data: Path, path: Path) -> Path:
    """The real clip with 16 bytes of its deflate data overwritten (the header kept)."""
    data = bytearray((shared_data / BVH_GZ).read_bytes())
    data[5000:5016] = b"\xff" * 16
    path.write_bytes(bytes(data))
    with pytest.raises(Exception, match=r"decompress|invalid|CRC"):  # the input is truly broken
        gzip.decompress(bytes(data))
    return path


def test_corrupt_deflate_names_the_file(
    shared_data: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert_error(corrupt_gzip(shared_data, tmp_path / "Angry.bvh.gz"), "broken gzip", capsys)


def test_folder_mode_skips_a_corrupt_bvh_gz(
    shared_data: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    clips = tmp_path / "clips"
    clips.mkdir()
    for name in ("Angry", "Gangnam Style"):
        shutil.copy(shared_data / f"mixamo/motions/r2et_demo/Ortiz/{name}.bvh.gz", clips)
    corrupt_gzip(shared_data, clips / "Broken.bvh.gz")
    out = tmp_path / "out"
    args = ["-q", "retarget", str(clips), "--target", str(shared_data / NPZ), "-o", str(out)]
    args += ["--jobs", "1"]
    assert main(args) == 1
    assert sorted(p.name for p in out.glob("*.bvh")) == ["Angry.bvh", "Gangnam Style.bvh"]
    err = capsys.readouterr().err
    assert "Broken.bvh.gz: broken gzip stream" in err and "internal error" not in err


# ------------------------------------------------------------------------------------ npz


def mutated_npz(shared_data: Path, tmp_path: Path, **changes: np.ndarray) -> Path:
    with np.load(shared_data / NPZ) as archive:
        fields = {key: archive[key] for key in archive.files}
    fields.update(changes)
    path = tmp_path / "mutated.npz"
    np.savez(path, **fields)
    return path


def test_npz_zero_d_joint_names(
    shared_data: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = mutated_npz(shared_data, tmp_path, joint_names=np.array("Hips"))
    assert_error(path, "joint_names: expected (22,) strings", capsys)


def npz_with_skeleton_header(shared_data: Path, tmp_path: Path, header: str) -> Path:
    """The shared npz with its skeleton.npy header text replaced (padded to its length)."""
    source = zipfile.ZipFile(shared_data / NPZ)
    path = tmp_path / "header.npz"
    with zipfile.ZipFile(path, "w") as target:
        for name in source.namelist():
            member = source.read(name)
            if name == "skeleton.npy":
                size = struct.unpack_from("<H", member, 8)[0]
                member = member[:10] + header.ljust(size - 1).encode() + b"\n" + member[10 + size :]
            target.writestr(name, member)
    return path


def test_npz_huge_header_is_refused_before_allocating(
    shared_data: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    header = "{'descr': '<f4', 'fortran_order': False, 'shape': (100000000000, 3), }"  # 1.2 TB
    path = npz_with_skeleton_header(shared_data, tmp_path, header)
    assert_error(path, "skeleton: header declares shape (100000000000, 3)", capsys)


def test_npz_header_with_an_unclosed_bracket(
    shared_data: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # Found by the long fuzz job (npz seed 1 case 5763): numpy's header tokenizer raises
    # tokenize.TokenError, which is not a ValueError.
    header = "{'descr': '<f4', 'fortran_order': False, 'shape': (22, 3, }"
    path = npz_with_skeleton_header(shared_data, tmp_path, header)
    assert_error(path, "not a readable npz file", capsys)


def test_npz_infinite_weights_without_warnings(
    shared_data: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    with np.load(shared_data / NPZ) as archive:
        weights = archive["skinning_weights"].copy()
    weights[10, 3] = np.inf
    path = mutated_npz(shared_data, tmp_path, skinning_weights=weights)
    assert_error(path, "skinning_weights: non-finite values", capsys)


def test_npz_huge_skeleton_is_an_error_not_infinity(
    shared_data: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    with np.load(shared_data / NPZ) as archive:
        skeleton = archive["skeleton"].astype(np.float64)
    skeleton[4, 1] = 1e308
    path = mutated_npz(shared_data, tmp_path, skeleton=skeleton)
    assert_error(path, "skeleton: value 1e+308 is not within", capsys)


# ------------------------------------------------------------------------------------ BVH


def test_bvh_frame_time_1e_300_is_refused(
    shared_data: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    text = gzip.decompress((shared_data / BVH_GZ).read_bytes()).decode()
    path = tmp_path / "fast.bvh"
    path.write_text(text.replace("Frame Time: 0.016667", "Frame Time: 1e-300"))
    assert_error(path, "Frame Time: 1e-300 is not within", capsys)


def test_inspect_json_is_strict_on_a_real_file(
    shared_data: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["inspect", "--json", str(shared_data / NPZ)]) == 0

    def reject(name: str) -> None:
        raise ValueError(name)

    report = json.loads(capsys.readouterr().out, parse_constant=reject)
    assert np.isfinite(report["mesh_height_cm"]) and np.isfinite(report["bone_sum_height_cm"])
