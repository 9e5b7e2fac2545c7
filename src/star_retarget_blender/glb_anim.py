"""The node transforms of a GLB file, at rest and in every frame of its first animation.

Plain numpy, no bpy, so it runs (and is tested) outside Blender. Conventions are glTF's:
metres, Y up, quaternions (x, y, z, w) in the file; every matrix here is a 4 x 4 column-vector
transform (``world @ point``). A node's world matrix is the product of its ancestors' local
matrices and its own. Only what ``star retarget`` writes is read: float accessors and
LINEAR or STEP samplers with one key a frame, all of one length.
"""

import json
import os
import struct
from dataclasses import dataclass

import numpy as np

from .errors import RetargetError

__all__ = ["GlbNodes", "read_glb_nodes", "quat_xyzw_to_matrix"]

_GLB_MAGIC, _JSON_CHUNK, _BIN_CHUNK = 0x46546C67, 0x4E4F534A, 0x004E4942
_FLOAT = 5126
_WIDTH = {"SCALAR": 1, "VEC3": 3, "VEC4": 4}


@dataclass(frozen=True, eq=False)
class GlbNodes:
    """The nodes of a GLB file and their world matrices.

    Attributes:
        names: N node names, in file order ("" for an unnamed node).
        rest_world: (N, 4, 4) float64 world matrices from the nodes' own transforms.
        frames_world: (T, N, 4, 4) float64 world matrices in each key of the first animation
            (T = 0 when the file has none); a node it does not animate keeps its own
            transform.
    """

    names: list[str]
    rest_world: np.ndarray
    frames_world: np.ndarray

    def index(self, name: str) -> int:
        """The index of the node called ``name`` (the first, if several are)."""
        return self.names.index(name)


def quat_xyzw_to_matrix(q: np.ndarray) -> np.ndarray:
    """Rotation matrices of glTF quaternions.

    Args:
        q: (..., 4) quaternions (x, y, z, w), normalised here.
    Returns:
        (..., 3, 3) rotation matrices.
    """
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    x, y, z, w = np.moveaxis(q, -1, 0)
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], -1),
            np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], -1),
            np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], -1),
        ],
        -2,
    )


def _trs_matrix(t: np.ndarray, r: np.ndarray, s: np.ndarray) -> np.ndarray:
    """(..., 4, 4) matrices T @ R @ S from (..., 3) t, (..., 4) xyzw r and (..., 3) s."""
    out = np.zeros((*t.shape[:-1], 4, 4))
    out[..., :3, :3] = quat_xyzw_to_matrix(r) * s[..., None, :]
    out[..., :3, 3] = t
    out[..., 3, 3] = 1.0
    return out


def _split(path: str, blob: bytes) -> tuple[dict, bytes]:
    """The JSON document and binary chunk of a GLB file."""
    if len(blob) < 20 or struct.unpack_from("<I", blob, 0)[0] != _GLB_MAGIC:
        raise RetargetError(f"{path}: not a GLB file")
    document, binary, offset = None, b"", 12
    while offset + 8 <= len(blob):
        length, kind = struct.unpack_from("<II", blob, offset)
        chunk = blob[offset + 8 : offset + 8 + length]
        if kind == _JSON_CHUNK:
            document = json.loads(chunk)
        elif kind == _BIN_CHUNK:
            binary = chunk
        offset += 8 + length
    if document is None:
        raise RetargetError(f"{path}: GLB file without a JSON chunk")
    return document, binary


def _accessor(path: str, document: dict, binary: bytes, index: int) -> np.ndarray:
    """A float accessor as a (count, width) float64 array."""
    accessor = document["accessors"][index]
    width = _WIDTH.get(accessor["type"])
    if accessor.get("componentType") != _FLOAT or width is None or "bufferView" not in accessor:
        raise RetargetError(f"{path}: accessor {index} is not a float SCALAR/VEC3/VEC4 array")
    view = document["bufferViews"][accessor["bufferView"]]
    start = view.get("byteOffset", 0) + accessor.get("byteOffset", 0)
    stride = view.get("byteStride", 4 * width)
    count = accessor["count"]
    if start + stride * (count - 1) + 4 * width > len(binary):
        raise RetargetError(f"{path}: accessor {index} runs past the end of the binary chunk")
    rows = np.lib.stride_tricks.as_strided(
        np.frombuffer(binary, dtype="<f4", offset=start, count=(stride * (count - 1)) // 4 + width),
        shape=(count, width),
        strides=(stride, 4),
    )
    return rows.astype(np.float64)


def _local_trs(node: dict) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    if "matrix" in node:
        return None
    return (
        np.asarray(node.get("translation", (0.0, 0.0, 0.0)), dtype=np.float64),
        np.asarray(node.get("rotation", (0.0, 0.0, 0.0, 1.0)), dtype=np.float64),
        np.asarray(node.get("scale", (1.0, 1.0, 1.0)), dtype=np.float64),
    )


def _animated_locals(path: str, document: dict, binary: bytes, rest_local: np.ndarray):
    """(T, N, 4, 4) local matrices in each key of the first animation (T = 0 without one)."""
    nodes = document.get("nodes", [])
    animations = document.get("animations", [])
    if not animations:
        return np.zeros((0, *rest_local.shape))
    channels: dict[tuple[int, str], np.ndarray] = {}
    num_frames = None
    animation = animations[0]
    for channel in animation.get("channels", []):
        target = channel.get("target", {})
        kind = target.get("path")
        if "node" not in target or kind not in ("translation", "rotation", "scale"):
            continue
        sampler = animation["samplers"][channel["sampler"]]
        if sampler.get("interpolation", "LINEAR") not in ("LINEAR", "STEP"):
            raise RetargetError(f"{path}: {sampler['interpolation']} animation is not supported")
        times = _accessor(path, document, binary, sampler["input"])
        values = _accessor(path, document, binary, sampler["output"])
        if num_frames is None:
            num_frames = len(times)
        if len(times) != num_frames or len(values) != num_frames:
            raise RetargetError(f"{path}: animation channels differ in key count")
        channels[target["node"], kind] = values
    num_frames = num_frames or 0
    local = np.broadcast_to(rest_local, (num_frames, *rest_local.shape)).copy()
    for n, node in enumerate(nodes):
        animated = [kind for kind in ("translation", "rotation", "scale") if (n, kind) in channels]
        if not animated:
            continue
        trs = _local_trs(node)
        if trs is None:
            raise RetargetError(f"{path}: node {n} is animated but gives a matrix")
        t, r, s = (
            channels.get((n, kind), np.broadcast_to(value, (num_frames, len(value))))
            for kind, value in zip(("translation", "rotation", "scale"), trs, strict=True)
        )
        local[:, n] = _trs_matrix(t, r, s)
    return local


def _world(local: np.ndarray, parents: list[int], order: list[int]) -> np.ndarray:
    """(..., N, 4, 4) world matrices from local ones, parents before children in ``order``."""
    world = np.empty_like(local)
    for n in order:
        p = parents[n]
        world[..., n, :, :] = (
            local[..., n, :, :] if p < 0 else world[..., p, :, :] @ local[..., n, :, :]
        )
    return world


def read_glb_nodes(path: str | os.PathLike) -> GlbNodes:
    """Read a GLB file's nodes, at rest and in every key of its first animation.

    Raises:
        RetargetError: naming the file, if it cannot be read or holds what is not supported.
    """
    path = os.fspath(path)
    try:
        with open(path, "rb") as stream:
            blob = stream.read()
    except OSError as err:
        raise RetargetError(f"{path}: cannot read: {err.strerror or err}") from err
    try:
        document, binary = _split(path, blob)
        nodes = document.get("nodes", [])
        parents = [-1] * len(nodes)
        for n, node in enumerate(nodes):
            for child in node.get("children", []):
                parents[child] = n
        rest_local = np.empty((len(nodes), 4, 4))
        for n, node in enumerate(nodes):
            trs = _local_trs(node)
            if trs is None:
                rest_local[n] = np.asarray(node["matrix"], dtype=np.float64).reshape(4, 4).T
            else:
                rest_local[n] = _trs_matrix(*trs)
        frames_local = _animated_locals(path, document, binary, rest_local)
    except (KeyError, IndexError, TypeError, ValueError, struct.error) as err:
        raise RetargetError(f"{path}: malformed GLB file ({type(err).__name__}: {err})") from err
    order = sorted(range(len(nodes)), key=lambda n: _depth(n, parents))
    return GlbNodes(
        names=[node.get("name", "") for node in nodes],
        rest_world=_world(rest_local, parents, order),
        frames_world=_world(frames_local, parents, order),
    )


def _depth(node: int, parents: list[int]) -> int:
    depth = 0
    while parents[node] >= 0:
        node, depth = parents[node], depth + 1
        if depth > len(parents):
            raise ValueError(f"node {node} is its own ancestor")
    return depth
