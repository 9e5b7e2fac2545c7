"""The glTF 2.0 document layer: GLB container, JSON, buffers and typed accessors.

Parsed with ``json`` itself: pygltflib's dataclass decoding took 1.6-5.1 s per three.js
file here (thousands of animation channels), this module 20-55 ms. ``JsonObject`` is
a read-only attribute view of the JSON in which an absent property reads as None, its
default in the spec.
"""

from __future__ import annotations

import base64
import json
import struct
from dataclasses import dataclass
from pathlib import Path
from typing import Any, BinaryIO

import numpy as np

from ..errors import StarInputError

__all__ = ["GltfFile", "JsonObject", "load_document"]

_COMPONENTS = {
    5120: np.int8,
    5121: np.uint8,
    5122: np.int16,
    5123: np.uint16,
    5125: np.uint32,
    5126: np.float32,
}
_WIDTHS = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT2": 4, "MAT3": 9, "MAT4": 16}
_JSON_CHUNK, _BIN_CHUNK = 0x4E4F534A, 0x004E4942


class JsonObject:
    """Read-only attribute view of a glTF JSON object; an absent property reads as None."""

    __slots__ = ("_data",)

    def __init__(self, data: dict[str, Any]) -> None:
        self._data = data

    def __getattr__(self, name: str) -> Any:
        return self._data.get(name)


def _wrap(value: Any) -> Any:
    if isinstance(value, dict):
        return JsonObject({k: _wrap(v) for k, v in value.items()})
    if isinstance(value, list):
        return [_wrap(v) for v in value]
    return value


@dataclass
class GltfFile:
    """A parsed glTF document, its buffers and the path for messages."""

    gltf: JsonObject
    buffers: list[bytes]
    source: Path

    def error(self, cause: str) -> StarInputError:
        return StarInputError(self.source, cause)

    def accessor(self, index: int | None) -> np.ndarray:
        """(count, width) array of an accessor; normalised integers become floats in [0, 1]."""
        try:
            acc = self.gltf.accessors[index]
            view = self.gltf.bufferViews[acc.bufferView]
            dtype = np.dtype(_COMPONENTS[acc.componentType]).newbyteorder("<")
            width = _WIDTHS[acc.type]
            blob = self.buffers[view.buffer]
        except (IndexError, KeyError, TypeError) as err:
            raise self.error(f"accessor {index}: bad reference ({type(err).__name__})") from err
        if acc.sparse is not None:
            raise self.error(f"accessor {index}: sparse accessors are not supported")
        item = dtype.itemsize * width
        stride = view.byteStride or item
        start = (view.byteOffset or 0) + (acc.byteOffset or 0)
        end = start + stride * (acc.count - 1) + item if acc.count else start
        if end > (view.byteOffset or 0) + view.byteLength or end > len(blob):
            raise self.error(f"accessor {index}: reads past the end of its buffer")
        raw = np.frombuffer(blob, np.uint8, count=end - start, offset=start)
        rows = np.lib.stride_tricks.as_strided(raw, (acc.count, item), (stride, 1))
        values = np.ascontiguousarray(rows).view(dtype).reshape(acc.count, width)
        if acc.normalized and dtype.kind in "iu":
            return values.astype(np.float64) / np.iinfo(dtype).max
        return values.astype(np.float64) if dtype.kind == "f" else values.astype(np.int64)


def _split_glb(data: bytes) -> tuple[bytes, bytes | None]:
    """The JSON and BIN chunks of a GLB container (glTF 2.0 spec, §4.4)."""
    if len(data) < 12:
        raise ValueError("truncated GLB header")
    version, length = struct.unpack_from("<II", data, 4)
    if version != 2:
        raise ValueError(f"GLB container version {version}, expected 2")
    if length != len(data):
        raise ValueError(f"GLB header says {length} bytes, file has {len(data)}")
    chunks: dict[int, bytes] = {}
    offset = 12
    while offset + 8 <= length:
        size, kind = struct.unpack_from("<II", data, offset)
        if offset + 8 + size > length:
            raise ValueError(f"GLB chunk at byte {offset} runs past the end of the file")
        chunks.setdefault(kind, data[offset + 8 : offset + 8 + size])
        offset += 8 + size
    if _JSON_CHUNK not in chunks:
        raise ValueError("GLB has no JSON chunk")
    return chunks[_JSON_CHUNK], chunks.get(_BIN_CHUNK)


def load_document(stream: BinaryIO, source: Path) -> GltfFile:
    """Parse a .glb or .gltf stream and fetch its buffers (external ones beside ``source``).

    Raises:
        StarInputError: for a broken container or JSON, a version other than 2.x, or a
            buffer that cannot be read.
    """
    data = stream.read()
    binary = None
    try:
        if data[:4] == b"glTF":
            text, binary = _split_glb(data)
        else:
            text = data
        document = json.loads(text.decode("utf-8"))
        if not isinstance(document, dict):
            raise ValueError("the JSON is not an object")
    except (ValueError, struct.error, UnicodeDecodeError) as err:
        raise StarInputError(source, f"not a valid glTF 2.0 file: {err}") from err
    version = str((document.get("asset") or {}).get("version", ""))
    if not version.startswith("2"):
        raise StarInputError(source, f"not a glTF 2.0 file (asset.version {version!r})")
    for key in ("accessors", "animations", "bufferViews", "buffers", "meshes", "nodes", "skins"):
        document.setdefault(key, [])
    gltf = _wrap(document)
    buffers = []
    for i, buffer in enumerate(gltf.buffers):
        if buffer.uri is None:
            if binary is None:
                raise StarInputError(source, f"buffer {i} has no data (no GLB BIN chunk)")
            buffers.append(binary)
        elif buffer.uri.startswith("data:"):
            buffers.append(base64.b64decode(buffer.uri.split(",", 1)[1]))
        else:
            try:
                buffers.append((source.parent / buffer.uri).read_bytes())
            except OSError as err:
                raise StarInputError(source, f"buffer {i}: cannot read {buffer.uri!r}") from err
    return GltfFile(gltf, buffers, source)
