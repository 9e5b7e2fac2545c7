"""Writing a character and its motion as a skinned, animated GLB (glTF 2.0).

The file is in metres (cm / 100), Y up, facing +Z, as glTF requires. Joints are the
character's (the canonical 22, or a full rig read from FBX) as nodes with identity rest
rotations (our convention, spec §0.1), so each inverse bind matrix is a
pure translation by minus the joint's rest position. Every vertex keeps its four largest
weights (JOINTS_0 unsigned short, WEIGHTS_0 float, renormalised to sum to 1): three.js and
most engines read four influences only. The clip is one LINEAR animation: translation of the
root, rotation (x, y, z, w) of every joint, key times in seconds (frame t at t / fps).
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any, BinaryIO

import numpy as np
import pygltflib

from ..core import Character, Motion
from ._atomic import atomic_write
from .gltf import CM_PER_METRE

__all__ = ["MAX_INFLUENCES", "write", "write_glb"]

MAX_INFLUENCES = 4
_FLOAT, _USHORT, _UINT = 5126, 5123, 5125
_ARRAY_BUFFER, _ELEMENT_ARRAY_BUFFER = 34962, 34963


class _Blob:
    """The binary chunk being built, with one buffer view and accessor per array."""

    def __init__(self, gltf: pygltflib.GLTF2) -> None:
        self.gltf, self.data = gltf, bytearray()

    def add(self, array: np.ndarray, kind: str, component: int, target: int | None = None,
            with_bounds: bool = False) -> int:  # fmt: skip
        """Append ``array`` (count, width) and return its accessor index."""
        dtype = {_FLOAT: "<f4", _USHORT: "<u2", _UINT: "<u4"}[component]
        raw = np.ascontiguousarray(array, dtype=dtype)
        self.data.extend(b"\0" * (-len(self.data) % 4))  # 4-byte alignment (spec §3.6.2.4)
        view = pygltflib.BufferView(
            buffer=0, byteOffset=len(self.data), byteLength=raw.nbytes, target=target
        )
        self.data.extend(raw.tobytes())
        self.gltf.bufferViews.append(view)
        flat = raw.reshape(len(raw), -1)
        accessor = pygltflib.Accessor(
            bufferView=len(self.gltf.bufferViews) - 1,
            componentType=component,
            count=len(raw),
            type=kind,
            min=flat.min(axis=0).tolist() if with_bounds else None,
            max=flat.max(axis=0).tolist() if with_bounds else None,
        )
        self.gltf.accessors.append(accessor)
        return len(self.gltf.accessors) - 1


def _top_weights(weights: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(V, 4) joint indices and weights: the four largest per vertex, summing to 1.

    Dropping the smaller weights moves a vertex only where more than four bones share it.
    """
    joints = np.argsort(-weights, axis=1, kind="stable")[:, :MAX_INFLUENCES]
    top = np.take_along_axis(weights, joints, axis=1)
    joints[top == 0] = 0  # unused slots point at joint 0 (validator: JOINTS_USED_ZERO_WEIGHT)
    return joints, top / top.sum(axis=1, keepdims=True)


def write(
    character: Character,
    motion: Motion,
    stream: BinaryIO,
    *,
    materials: Sequence[dict[str, Any]] = (),
    face_materials: np.ndarray | None = None,
) -> None:
    """Write a GLB of ``character`` carrying ``motion`` to a binary stream.

    Args:
        character: a character on the canonical 22 joints or on a full rig (identity rest
            rotations, our convention), bind pose in cm.
        motion: a motion on a skeleton with the character's joints (names and parents),
            normally ``character.skeleton`` itself (a retargeted clip). Its offsets become the
            joint nodes' translations while the inverse bind matrices come from the
            character, so other offsets stretch the mesh's bones.
        stream: where the GLB bytes go.
        materials: glTF materials, each with ``name``, ``base_color`` (RGBA in [0, 1]),
            ``metallic`` and ``roughness`` (``fbx.FbxLook.materials``); with them the mesh
            gets smooth vertex normals too.
        face_materials: (F,) int64 material of each face (-1: none): one primitive per
            material. Needs ``materials``.
    Raises:
        ValueError: if the two skeletons' joints differ, or face_materials does not fit.
    """
    rig = (character.skeleton.joint_names, character.skeleton.parents)
    if rig != (motion.skeleton.joint_names, motion.skeleton.parents):
        raise ValueError("write needs a motion on the character's own joints")
    if face_materials is not None and (
        face_materials.shape != (len(character.faces),) or face_materials.max() >= len(materials)
    ):
        raise ValueError("face_materials needs one index into materials per face")
    skeleton = motion.skeleton
    num_joints = skeleton.num_joints
    rest = character.skeleton.rest_positions_cm / CM_PER_METRE  # (J, 3) m, world
    gltf = pygltflib.GLTF2(asset=pygltflib.Asset(version="2.0", generator="star-retarget"))
    blob = _Blob(gltf)
    children: list[list[int]] = [[] for _ in range(num_joints)]
    for j, p in enumerate(skeleton.parents[1:], start=1):
        children[p].append(j)
    offsets = skeleton.offsets_cm / CM_PER_METRE
    gltf.nodes = [
        pygltflib.Node(name=name, translation=offsets[j].tolist(), children=children[j] or None)
        for j, name in enumerate(skeleton.joint_names)
    ]
    joints, weights = _top_weights(character.skinning_weights)
    ibm = np.broadcast_to(np.eye(4), (num_joints, 4, 4)).copy()
    ibm[:, :3, 3] = -rest
    normals = _unit_normals(character) if materials else None
    primitives = []
    for material, vertex_idx, faces in _face_groups(
        character.faces, face_materials, character.num_vertices
    ):
        # Each primitive has its own vertices (a material's faces use their own in FBX
        # meshes), so a reader that merges primitives does not count a vertex twice.
        attributes = pygltflib.Attributes(
            POSITION=blob.add(
                character.rest_vertices_cm[vertex_idx] / CM_PER_METRE,
                "VEC3", _FLOAT, _ARRAY_BUFFER, True,
            ),
            NORMAL=None if normals is None
            else blob.add(normals[vertex_idx], "VEC3", _FLOAT, _ARRAY_BUFFER),
            JOINTS_0=blob.add(joints[vertex_idx], "VEC4", _USHORT, _ARRAY_BUFFER),
            WEIGHTS_0=blob.add(weights[vertex_idx], "VEC4", _FLOAT, _ARRAY_BUFFER),
        )  # fmt: skip
        indices = blob.add(faces.reshape(-1, 1), "SCALAR", _UINT, _ELEMENT_ARRAY_BUFFER)
        primitives.append(
            pygltflib.Primitive(attributes=attributes, indices=indices, material=material, mode=4)
        )
    gltf.materials = [_material(m) for m in materials]
    gltf.meshes = [pygltflib.Mesh(name=character.name, primitives=primitives)]
    gltf.skins = [
        pygltflib.Skin(
            name=character.name,
            joints=list(range(num_joints)),
            skeleton=0,
            inverseBindMatrices=blob.add(ibm.transpose(0, 2, 1).reshape(-1, 16), "MAT4", _FLOAT),
        )
    ]
    gltf.nodes.append(pygltflib.Node(name=character.name, mesh=0, skin=0))
    times = blob.add(
        (np.arange(motion.num_frames) / motion.fps)[:, None], "SCALAR", _FLOAT, None, True
    )
    samplers = [
        pygltflib.AnimationSampler(
            input=times,
            output=blob.add(motion.root_positions_cm / CM_PER_METRE, "VEC3", _FLOAT),
            interpolation="LINEAR",
        )
    ]
    channels = [
        pygltflib.AnimationChannel(
            sampler=0, target=pygltflib.AnimationChannelTarget(node=0, path="translation")
        )
    ]
    xyzw = motion.rotations[..., [1, 2, 3, 0]]
    for j in range(num_joints):
        samplers.append(
            pygltflib.AnimationSampler(
                input=times, output=blob.add(xyzw[:, j], "VEC4", _FLOAT), interpolation="LINEAR"
            )
        )
        channels.append(
            pygltflib.AnimationChannel(
                sampler=len(samplers) - 1,
                target=pygltflib.AnimationChannelTarget(node=j, path="rotation"),
            )
        )
    gltf.animations = [
        pygltflib.Animation(name=motion.name or "motion", samplers=samplers, channels=channels)
    ]
    gltf.scenes = [pygltflib.Scene(nodes=[0, num_joints])]
    gltf.scene = 0
    gltf.buffers = [pygltflib.Buffer(byteLength=len(blob.data))]
    gltf.set_binary_blob(bytes(blob.data))
    for chunk in gltf.save_to_bytes():
        stream.write(chunk)


def _unit_normals(character: Character) -> np.ndarray:
    """(V, 3) unit vertex normals; +Y where a vertex has none (glTF wants unit length)."""
    normals = character.rest_vertex_normals.copy()
    normals[np.linalg.norm(normals, axis=1) == 0] = (0.0, 1.0, 0.0)
    return normals


def _material(material: dict[str, Any]) -> pygltflib.Material:
    return pygltflib.Material(
        name=material["name"],
        pbrMetallicRoughness=pygltflib.PbrMetallicRoughness(
            baseColorFactor=[float(np.clip(x, 0.0, 1.0)) for x in material["base_color"]],
            metallicFactor=float(np.clip(material["metallic"], 0.0, 1.0)),
            roughnessFactor=float(np.clip(material["roughness"], 0.0, 1.0)),
        ),
    )


def _face_groups(
    faces: np.ndarray, face_materials: np.ndarray | None, num_vertices: int
) -> list[tuple[int | None, np.ndarray, np.ndarray]]:
    """Per primitive: its material (or None), (n,) the vertices it uses, its (f, 3) faces
    over them; without materials, one primitive of every vertex and face."""
    if face_materials is None:
        return [(None, np.arange(num_vertices), faces)]
    groups = []
    for k in np.unique(face_materials):
        own = faces[face_materials == k]
        vertex_idx, local = np.unique(own, return_inverse=True)
        groups.append((None if k < 0 else int(k), vertex_idx, local.reshape(own.shape)))
    return groups


def write_glb(character: Character, motion: Motion, path: str | os.PathLike) -> None:
    """Write ``write``'s GLB atomically to ``path`` (its folder is created)."""
    with atomic_write(Path(path), "wb") as stream:
        write(character, motion, stream)
