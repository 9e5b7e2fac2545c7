"""A motion written onto a GLB character file's own rig, keeping everything else of the file.

The output is the target file itself (meshes, materials, textures, UVs, skins, node names and
the scene) with its animations replaced by one clip that drives every joint of its rig: the
joint nodes' rotations in every frame and the root's translation. The motion is on the
file's full rig in our convention (``gltf.read_character(..., canonical=False).skeleton``:
identity local rotations = the bind pose, spec §0.1), so, with R(B_j) the bind world
rotation of joint j and G'_j(t) the motion's world rotation, the file's world rotation is
G_j(t) = G'_j(t) ⊗ R(B_j) and the node rotation G_parent(t)^-1 ⊗ G_j(t) (the rig root's
parent: its static node above, e.g. Mixamo's Armature, scale dropped). Node translations
other than the root's keep the file's, so bone lengths are the character's own.

The old clips' buffer data is dropped and the binary chunk rebuilt from the buffer views
that remain in use, so the file does not grow with clips nobody plays. Two defects of
common files are repaired on the way, so that the output validates: inverse bind matrices
in a strided buffer view, and skin weights that do not sum to 1.
"""

from __future__ import annotations

import io
import json
import os
import struct
from pathlib import Path
from typing import Any, BinaryIO

import numpy as np
import torch

from ..core import Motion, Skeleton
from ..errors import StarInputError
from ..geometry import matrix_to_quat, quat_to_matrix
from ..geometry.posing import motion_fk
from ..rig.bind import bind_skeleton, rotation_part
from ._gltf_doc import _split_glb, load_document
from ._stream import open_binary
from .gltf import CM_PER_METRE, _parents, _rest

__all__ = ["glb_rig", "write_onto_glb"]

_FLOAT = 5126
_JSON_CHUNK, _BIN_CHUNK = 0x4E4F534A, 0x004E4942


def _pad(data: bytes, fill: bytes) -> bytes:
    return data + fill * (-len(data) % 4)


class _Buffer:
    """The rebuilt binary chunk: the kept buffer views, then the new clip's arrays."""

    def __init__(self, document: dict[str, Any], blob: bytes) -> None:
        self.document, self.data = document, bytearray()
        views = document.get("bufferViews", [])
        used = {a["bufferView"] for a in document.get("accessors", []) if "bufferView" in a}
        used |= {i["bufferView"] for i in document.get("images", []) if "bufferView" in i}
        new_index: dict[int, int] = {}
        kept = []
        for k, view in enumerate(views):
            if k not in used or view.get("buffer", 0) != 0:
                continue
            start = view.get("byteOffset", 0)
            self.data.extend(b"\0" * (-len(self.data) % 16))  # any accessor alignment
            chunk = blob[start : start + view["byteLength"]]
            view = {**view, "byteOffset": len(self.data)}
            self.data.extend(chunk)
            new_index[k] = len(kept)
            kept.append(view)
        document["bufferViews"] = kept
        for holder in (*document.get("accessors", []), *document.get("images", [])):
            if "bufferView" in holder:
                holder["bufferView"] = new_index[holder["bufferView"]]

    def add(self, array: np.ndarray, kind: str, with_bounds: bool = False) -> int:
        raw = np.ascontiguousarray(array, dtype="<f4")
        self.data.extend(b"\0" * (-len(self.data) % 4))
        self.document["bufferViews"].append(
            {"buffer": 0, "byteOffset": len(self.data), "byteLength": raw.nbytes}
        )
        self.data.extend(raw.tobytes())
        flat = raw.reshape(len(raw), -1)
        accessor: dict[str, Any] = {
            "bufferView": len(self.document["bufferViews"]) - 1,
            "componentType": _FLOAT,
            "count": len(raw),
            "type": kind,
        }
        if with_bounds:
            accessor.update(min=flat.min(axis=0).tolist(), max=flat.max(axis=0).tolist())
        self.document.setdefault("accessors", []).append(accessor)
        return len(self.document["accessors"]) - 1


def _accessor_refs(document: dict[str, Any]) -> list[tuple[dict[str, Any], str]]:
    """Every (holder, key) of the meshes and skins that names an accessor."""
    refs = []
    for mesh in document.get("meshes", []):
        for prim in mesh["primitives"]:
            refs += [(prim["attributes"], name) for name in prim.get("attributes", {})]
            refs += [(prim, "indices")] if "indices" in prim else []
            refs += [(t, name) for t in prim.get("targets", []) for name in t]
    refs += [(skin, "inverseBindMatrices") for skin in document.get("skins", [])
             if "inverseBindMatrices" in skin]  # fmt: skip
    return refs


def _repairs(file: Any, document: dict[str, Any]) -> dict[int, tuple[np.ndarray, str]]:
    """Accessors rewritten as compact floats: inverse bind matrices (a byteStride there is
    invalid glTF) and skin weights renormalised to sum to 1 in float32 (three.js files
    carry sums of 0.989), accessor index -> (values, type)."""
    out = {s["inverseBindMatrices"]: (file.accessor(s["inverseBindMatrices"]), "MAT4")
           for s in document.get("skins", []) if "inverseBindMatrices" in s}  # fmt: skip
    for mesh in document.get("meshes", []):
        for prim in mesh["primitives"]:
            sets = sorted(n for n in prim.get("attributes", {}) if n.startswith("WEIGHTS_"))
            if not sets:
                continue
            ids = [prim["attributes"][n] for n in sets]
            weights = np.concatenate([file.accessor(a) for a in ids], axis=1)  # (V, 4n)
            sums = weights.sum(axis=1, keepdims=True)
            weights = np.divide(weights, sums, out=weights.copy(), where=sums > 0)
            single = weights.astype(np.float32)
            rows = np.arange(len(single))
            top = np.argmax(single, axis=1)
            residual = 1.0 - single.astype(np.float64).sum(axis=1)
            single[rows, top] = (single[rows, top] + residual * (sums[:, 0] > 0)).astype(np.float32)
            for k, a in enumerate(ids):
                out[a] = (single[:, 4 * k : 4 * k + 4], "VEC4")
    return out


def write_onto_glb(
    target: str | os.PathLike, motion: Motion, stream: BinaryIO, *, name: str | None = None
) -> None:
    """Write the GLB ``target`` with ``motion`` as its one animation.

    Args:
        target: the character's .glb file.
        motion: a clip on the file's full rig (every joint, our convention, cm).
        stream: where the GLB bytes go.
        name: the animation's name (default the motion's).
    Raises:
        StarInputError: if ``target`` is not a GLB, has no single buffer, or its rig's joint
            names differ from the motion's.
    """
    target = Path(target)
    data = open_binary(target).read()
    file = load_document(io.BytesIO(data), target)
    if data[:4] != b"glTF" or len(file.buffers) != 1:
        raise StarInputError(target, "writing onto a character file needs a .glb with one buffer")
    text, blob = _split_glb(data)
    document = json.loads(text)
    rest_world, rig = _rest(file)
    names = [file.gltf.nodes[n].name for n in rig.nodes]
    if [n.rsplit(":", 1)[-1] for n in names] != list(motion.skeleton.joint_names):
        raise StarInputError(target, "the motion is not on this file's rig")
    global_rotations, _ = motion_fk(motion)  # (T, J, 4) world G'
    bind = rotation_part(rig.bind_world[:, :3, :3])  # (J, 3, 3) R(B_j)
    world = torch.einsum(
        "tjab,jbc->tjac",
        quat_to_matrix(global_rotations),
        torch.from_numpy(bind),
    ).numpy()  # (T, J, 3, 3) file world rotations
    parents = _parents(file.gltf)
    above = parents.get(rig.nodes[0])
    top = np.eye(4) if above is None else rest_world[above]
    local = world.copy()
    local[:, 0] = rotation_part(top[:3, :3]).T @ world[:, 0]
    local[:, 1:] = np.swapaxes(world[:, list(rig.parents[1:])], -1, -2) @ world[:, 1:]
    xyzw = matrix_to_quat(torch.from_numpy(local)).numpy()[..., [1, 2, 3, 0]]
    root_world = np.concatenate(
        (motion.root_positions_cm / CM_PER_METRE, np.ones((motion.num_frames, 1))), axis=1
    )
    root_local = (np.linalg.inv(top) @ root_world.T).T[:, :3]
    repairs = _repairs(file, document)
    refs = _accessor_refs(document)
    used = {holder[key] for holder, key in refs}
    keep = [k for k in range(len(document.get("accessors", []))) if k in used and k not in repairs]
    new_index = {k: i for i, k in enumerate(keep)}
    document["accessors"] = [document["accessors"][k] for k in keep]
    document["animations"] = []
    buffer = _Buffer(document, blob or b"")
    for k, (values, kind) in repairs.items():
        new_index[k] = buffer.add(values, kind)
    for holder, key in refs:
        holder[key] = new_index[holder[key]]
    times = buffer.add((np.arange(motion.num_frames) / motion.fps)[:, None], "SCALAR", True)
    samplers = [
        {"input": times, "output": buffer.add(root_local, "VEC3"), "interpolation": "LINEAR"}
    ]
    channels = [{"sampler": 0, "target": {"node": rig.nodes[0], "path": "translation"}}]
    for j, node in enumerate(rig.nodes):
        samplers.append(
            {"input": times, "output": buffer.add(xyzw[:, j], "VEC4"), "interpolation": "LINEAR"}
        )
        channels.append(
            {"sampler": len(samplers) - 1, "target": {"node": node, "path": "rotation"}}
        )
    document["animations"] = [
        {"name": name or motion.name or "motion", "samplers": samplers, "channels": channels}
    ]
    document["buffers"] = [{"byteLength": len(buffer.data)}]
    document.setdefault("asset", {})["generator"] = "star-retarget"
    json_chunk = _pad(json.dumps(document, separators=(",", ":")).encode(), b" ")
    bin_chunk = _pad(bytes(buffer.data), b"\0")
    total = 12 + 8 + len(json_chunk) + 8 + len(bin_chunk)
    stream.write(struct.pack("<4sII", b"glTF", 2, total))
    stream.write(struct.pack("<II", len(json_chunk), _JSON_CHUNK) + json_chunk)
    stream.write(struct.pack("<II", len(bin_chunk), _BIN_CHUNK) + bin_chunk)


def glb_rig(target: str | os.PathLike) -> Skeleton:
    """The full rig of a GLB character (its skeleton in our convention), without its mesh."""
    target = Path(target)
    file = load_document(open_binary(target), target)
    _, rig = _rest(file)
    names = [file.gltf.nodes[n].name or f"node{n}" for n in rig.nodes]
    skeleton, _ = bind_skeleton(names, rig.parents, rig.bind_world, CM_PER_METRE)
    return skeleton
