"""Writing a canonical character and its motion as a skinned, animated GLB (glTF 2.0).

The file is in metres (cm / 100), Y up, facing +Z, as glTF requires. Joints are 22 nodes
with identity rest rotations (our convention, spec §0.1), so each inverse bind matrix is a
pure translation by minus the joint's rest position. Every vertex keeps its four largest
weights (JOINTS_0 unsigned short, WEIGHTS_0 float, renormalised to sum to 1): three.js and
most engines read four influences only. The clip is one LINEAR animation: translation of the
root, rotation (x, y, z, w) of every joint, key times in seconds (frame t at t / fps).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import BinaryIO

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


def write(character: Character, motion: Motion, stream: BinaryIO) -> None:
    """Write a GLB of ``character`` carrying ``motion`` to a binary stream.

    Args:
        character: a canonical character (22 joints), bind pose in cm.
        motion: a canonical motion, normally on ``character.skeleton`` (a retargeted
            clip). Its offsets become the joint nodes' translations while the inverse bind
            matrices come from the character, so other offsets stretch the mesh's bones.
        stream: where the GLB bytes go.
    Raises:
        ValueError: if either is not canonical.
    """
    if not (character.skeleton.is_canonical and motion.skeleton.is_canonical):
        raise ValueError("write needs a canonical character and a canonical motion")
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
    attributes = pygltflib.Attributes(
        POSITION=blob.add(
            character.rest_vertices_cm / CM_PER_METRE, "VEC3", _FLOAT, _ARRAY_BUFFER, True
        ),
        JOINTS_0=blob.add(joints, "VEC4", _USHORT, _ARRAY_BUFFER),
        WEIGHTS_0=blob.add(weights, "VEC4", _FLOAT, _ARRAY_BUFFER),
    )
    indices = blob.add(character.faces.reshape(-1, 1), "SCALAR", _UINT, _ELEMENT_ARRAY_BUFFER)
    gltf.meshes = [
        pygltflib.Mesh(
            name=character.name,
            primitives=[pygltflib.Primitive(attributes=attributes, indices=indices, mode=4)],
        )
    ]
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


def write_glb(character: Character, motion: Motion, path: str | os.PathLike) -> None:
    """Write ``write``'s GLB atomically to ``path`` (its folder is created)."""
    with atomic_write(Path(path), "wb") as stream:
        write(character, motion, stream)
