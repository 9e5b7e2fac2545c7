"""glTF/GLB reading and writing: real three.js characters, a GLB round trip, bad input."""

from __future__ import annotations

import io
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pygltflib
import pytest
import torch
from scipy.spatial.transform import Rotation

from star_retarget.core import CANONICAL_JOINTS, Character, Motion
from star_retarget.errors import StarInputError
from star_retarget.geometry.posing import motion_fk, skin_character
from star_retarget.io import gltf, load_character, load_motion
from star_retarget.io._gltf_doc import GltfFile, load_document
from star_retarget.io._stream import open_binary
from star_retarget.io.gltf_write import write_glb
from star_retarget.rig import to_canonical

GLTF_FILES = ("Soldier", "Michelle", "Xbot")


@dataclass
class _Loaded:
    file: GltfFile
    character: Character  # canonical
    full: Character  # the file's own rig
    motion: Motion  # clip 0, full rig


@pytest.fixture(scope="module")
def loaded(shared_data: Path) -> Callable[[str], _Loaded]:
    """Each file parsed once per module: pygltflib's JSON decoding takes ~0.5-1.5 s a file."""
    cache: dict[str, _Loaded] = {}

    def get(name: str) -> _Loaded:
        if name not in cache:
            path = _path(shared_data, name)
            cache[name] = _Loaded(
                load_document(open_binary(path), path),
                load_character(path),
                gltf.read_character(open_binary(path), path, canonical=False),
                gltf.read_motion(open_binary(path), path, clip=0),
            )
        return cache[name]

    return get


def _path(shared_data: Path, name: str) -> Path:
    return shared_data / "gltf" / f"{name}.glb"


def _trs(t, r, s) -> np.ndarray:
    m = np.eye(4)
    m[:3, :3] = Rotation.from_quat(r).as_matrix() * np.asarray(s)[None, :]
    m[:3, 3] = t
    return m


def _reference_skinning(file: GltfFile, key: int | None) -> np.ndarray:
    """The glTF spec's skinning, written independently: (V, 3) metres, all skinned meshes.

    key None: the node pose; else every channel of animation 0 at its key ``key``.
    """
    doc = file.gltf
    local = {}
    for i, n in enumerate(doc.nodes):
        local[i] = (
            np.asarray(n.matrix).reshape(4, 4).T
            if n.matrix
            else _trs(n.translation or [0, 0, 0], n.rotation or [0, 0, 0, 1], n.scale or [1, 1, 1])
        )
    if key is not None:
        parts = {}
        for ch in doc.animations[0].channels:
            values = file.accessor(doc.animations[0].samplers[ch.sampler].output)
            parts.setdefault(ch.target.node, {})[ch.target.path] = values[key]
        for i, p in parts.items():
            n = doc.nodes[i]
            local[i] = _trs(
                p.get("translation", n.translation or [0, 0, 0]),
                p.get("rotation", n.rotation or [0, 0, 0, 1]),
                p.get("scale", n.scale or [1, 1, 1]),
            )
    parent = {c: i for i, n in enumerate(doc.nodes) for c in n.children or ()}

    def world(i: int) -> np.ndarray:
        return local[i] if i not in parent else world(parent[i]) @ local[i]

    out = []
    for n in doc.nodes:
        if n.mesh is None or n.skin is None:
            continue
        s = doc.skins[n.skin]
        ibm = file.accessor(s.inverseBindMatrices).reshape(-1, 4, 4).transpose(0, 2, 1)
        bone = np.stack([world(j) @ ibm[k] for k, j in enumerate(s.joints)])
        for prim in doc.meshes[n.mesh].primitives:
            v = file.accessor(prim.attributes.POSITION)
            j = file.accessor(prim.attributes.JOINTS_0)
            w = file.accessor(prim.attributes.WEIGHTS_0)
            w = w / w.sum(1, keepdims=True)  # three.js normalises skin weights too
            m = np.einsum("vk,vkab->vab", w, bone[j])
            out.append(np.einsum("vab,vb->va", m[:, :3, :3], v) + m[:, :3, 3])
    return np.concatenate(out)


def _fk(motion: Motion) -> tuple[torch.Tensor, torch.Tensor]:
    return motion_fk(motion)


@pytest.mark.parametrize("name", GLTF_FILES)
def test_character_maps_to_canonical_and_keeps_its_bind_mesh(loaded, name: str) -> None:
    character = loaded(name).character
    assert character.skeleton.is_canonical
    np.testing.assert_allclose(character.skinning_weights.sum(1), 1.0, atol=1e-12)
    # Bind-pose mesh as the file defines it (spec skinning at the node pose), in metres;
    # 1e-4 m is the acceptance bound; measured <= 1.4e-6 m (the float32 node pose and
    # inverse bind matrices agree to ~1e-6).
    reference = _reference_skinning(loaded(name).file, key=None)
    np.testing.assert_allclose(character.rest_vertices_cm / 100.0, reference, atol=1e-4)
    # Our own skinning of that rest pose gives it back.
    rest = torch.tensor(character.skeleton.rest_positions_cm)
    identity = torch.zeros(22, 4, dtype=torch.float64)
    identity[:, 0] = 1.0
    posed, _ = skin_character(character, identity, rest)
    np.testing.assert_allclose(posed.numpy() / 100.0, reference, atol=1e-4)
    # Finger weights went to the hands: both hands carry vertices on all three meshes.
    assert (character.vertex_part == CANONICAL_JOINTS.index("LeftHand")).any()


@pytest.mark.parametrize("name", GLTF_FILES)
def test_posed_frame_matches_the_files_own_skinning(loaded, name: str) -> None:
    """Frame 5 of clip 0 on the full rig: FK + our LBS == the glTF formula at key 5."""
    character, motion = loaded(name).full, loaded(name).motion
    assert motion.skeleton.joint_names == character.skeleton.joint_names
    rotations, positions = _fk(motion.slice(5, 6))
    posed, _ = skin_character(character, rotations[0], positions[0])
    # 1e-4 m as above (measured <= 9e-7 m): the clips keep their bones' bind lengths, so
    # rigid FK is exact.
    np.testing.assert_allclose(
        posed.numpy() / 100.0, _reference_skinning(loaded(name).file, 5), atol=1e-4
    )


def test_clips_by_name_and_index(shared_data: Path) -> None:
    path = _path(shared_data, "Soldier")
    assert gltf.clip_names(open_binary(path), path) == ["Idle", "Run", "TPose", "Walk"]
    run = gltf.read_motion(open_binary(path), path, clip="Run")
    assert run.name == "Run"
    # 22 keys from 0 to 0.7 s: 30 fps keys, the first at frame 0.
    assert run.num_frames == 22 and run.fps == 30.0
    with pytest.raises(StarInputError, match="no animation 'Jump'"):
        gltf.read_motion(open_binary(path), path, clip="Jump")
    with pytest.raises(StarInputError, match="index 4 out of range"):
        gltf.read_motion(open_binary(path), path, clip=4)
    idle = load_motion(path)  # the registry folds clip 0 onto the canonical 22
    assert idle.name == "Idle" and idle.skeleton.is_canonical and idle.num_frames == 60


def test_written_glb_reads_back(shared_data: Path, tmp_path: Path) -> None:
    mixamo = shared_data / "mixamo"
    character = load_character(mixamo / "characters" / "Ortiz.npz")
    clip = load_motion(mixamo / "motions" / "r2et_demo" / "Ortiz" / "Situp To Idle.bvh.gz")
    motion = Motion(
        character.skeleton, clip.rotations[:90], clip.root_positions_cm[:90], clip.fps, "situp"
    )
    path = tmp_path / "ortiz.glb"
    write_glb(character, motion, path)
    back = to_canonical(gltf.read_motion(open_binary(path), path), path)
    assert back.num_frames == 90 and back.fps == pytest.approx(motion.fps, rel=1e-6)
    # float32 metres and key times in the file; measured 5.7e-5 cm, bound 1e-3 cm.
    torch.testing.assert_close(_fk(back)[1], _fk(motion)[1], atol=1e-3, rtol=0)
    read = load_character(path)
    np.testing.assert_allclose(read.rest_vertices_cm, character.rest_vertices_cm, atol=1e-4)
    np.testing.assert_allclose(read.skeleton.offsets_cm, character.skeleton.offsets_cm, atol=1e-4)
    np.testing.assert_array_equal(read.faces, character.faces)
    doc = pygltflib.GLTF2().load(str(path))
    prim = doc.meshes[0].primitives[0]
    pos = doc.accessors[prim.attributes.POSITION]
    assert pos.min is not None and pos.max is not None
    assert doc.accessors[prim.attributes.JOINTS_0].componentType == pygltflib.UNSIGNED_SHORT
    np.testing.assert_allclose(read.skinning_weights.sum(1), 1.0, atol=1e-6)
    assert {s.interpolation for s in doc.animations[0].samplers} == {"LINEAR"}
    paths = [(c.target.node, c.target.path) for c in doc.animations[0].channels]
    assert paths[0] == (0, "translation") and len(paths) == 23


@pytest.mark.parametrize(
    "data, cause",
    [
        (b"glTF\x02\x00\x00\x00\xff\x00\x00\x00", "header says 255 bytes"),
        (b"glTF\x01\x00\x00\x00\x0c\x00\x00\x00", "container version 1"),
        (b"{not json", "not a valid glTF 2.0 file"),
        (b"glTF\x02\x00\x00\x00\x0c\x00\x00\x00", "no JSON chunk"),
        (b'{"asset": {"version": "1.0"}}', "not a glTF 2.0 file"),
        (b'{"asset": {"version": "2.0"}}', "no skinned mesh"),
    ],
)
def test_bad_files_raise_one_line(tmp_path: Path, data: bytes, cause: str) -> None:
    path = tmp_path / "bad.glb"
    path.write_bytes(data)
    with pytest.raises(StarInputError, match=cause) as err:
        load_character(path)
    assert str(path) in str(err.value) and "\n" not in str(err.value)


def test_truncated_real_glb(shared_data: Path) -> None:
    data = _path(shared_data, "Soldier").read_bytes()
    with pytest.raises(StarInputError, match="header says"):
        gltf.read_character(io.BytesIO(data[: len(data) // 2]), "cut.glb")


def test_a_rig_with_no_facing_is_one_line_naming_the_file(
    shared_data: Path, tmp_path: Path
) -> None:
    # Found by the fuzz job (gltf seed 1 case 1039, replayed here by the mutator): Xbot's
    # inverse bind matrices deleted. The thighs then give no left across the up axis, and the
    # axis finder's error spoke of flags nobody gave ("--forward None lies along --up None").
    from ..fuzz.mutators import fuzz_case, load_seeds

    case = fuzz_case("gltf", load_seeds(shared_data, "gltf"), 1, 1039)
    path = tmp_path / f"fuzz{case.suffix}"
    path.write_bytes(case.data)
    assert case.sidecar is not None
    (tmp_path / case.sidecar[0]).write_bytes(case.sidecar[1])
    with pytest.raises(StarInputError, match="cannot find the rig's facing") as raised:
        load_motion(path)
    assert str(path) in str(raised.value)
