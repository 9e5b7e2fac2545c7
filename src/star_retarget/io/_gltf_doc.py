"""The glTF 2.0 document layer: GLB container, JSON, buffers and typed accessors.

Parsed with ``json`` itself: pygltflib's dataclass decoding took 1.6-5.1 s per three.js
file here (thousands of animation channels), this module 20-55 ms. ``JsonObject`` is
a read-only attribute view of the JSON in which an absent property reads as None, its
default in the spec.

Every property the readers use is validated before any of it is used (``_validate``): types,
index ranges, value counts, finite numbers, and a node hierarchy that is a forest (each node
has at most one parent and the ``children`` links have no cycle: a cycle would make every
tree walk endless). A file that breaks one is refused naming the property, e.g.
``nodes[3].children[0]: index 7 out of range (5 nodes)``.
"""

from __future__ import annotations

import base64
import binascii
import json
import math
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
_TRS_SIZES = {"translation": 3, "rotation": 4, "scale": 3, "matrix": 16}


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

    def accessor(self, index: int, types: tuple[str, ...] | None = None) -> np.ndarray:
        """(count, width) array of an accessor; normalised integers become floats in [0, 1].

        Args:
            index: the accessor's index (checked in range by ``load_document``).
            types: the accessor types this use accepts (e.g. ``("MAT4",)``), or None for any.
        Raises:
            StarInputError: for another type, a bufferView or range outside its buffer, a
                sparse accessor, or non-finite float values.
        """
        acc = self.gltf.accessors[index]
        if types is not None and acc.type not in types:
            raise self.error(f"accessors[{index}]: type {acc.type}, expected {' or '.join(types)}")
        if acc.sparse is not None:
            raise self.error(f"accessors[{index}]: sparse accessors are not supported")
        if acc.bufferView is None:
            raise self.error(f"accessors[{index}]: no bufferView (all-zero data is not supported)")
        view = self.gltf.bufferViews[acc.bufferView]
        dtype = np.dtype(_COMPONENTS[acc.componentType]).newbyteorder("<")
        width = _WIDTHS[acc.type]
        blob = self.buffers[view.buffer]
        item = dtype.itemsize * width
        stride = view.byteStride or item
        if stride < item:
            raise self.error(f"accessors[{index}]: byteStride {stride} < element size {item}")
        start = (view.byteOffset or 0) + (acc.byteOffset or 0)
        end = start + stride * (acc.count - 1) + item
        if end > (view.byteOffset or 0) + view.byteLength or end > len(blob):
            raise self.error(f"accessors[{index}]: reads past the end of its buffer")
        raw = np.frombuffer(blob, np.uint8, count=end - start, offset=start)
        rows = np.lib.stride_tricks.as_strided(raw, (acc.count, item), (stride, 1))
        values = np.ascontiguousarray(rows).view(dtype).reshape(acc.count, width)
        if acc.normalized and dtype.kind in "iu":
            return values.astype(np.float64) / np.iinfo(dtype).max
        if dtype.kind != "f":
            return values.astype(np.int64)
        if not np.isfinite(values).all():
            raise self.error(f"accessors[{index}]: non-finite values")
        return values.astype(np.float64)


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


def _is_index(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def _is_number(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)


class _Checker:
    """Checks one property path at a time; ``fail`` raises naming the path."""

    def __init__(self, document: dict[str, Any], source: Path) -> None:
        self.document, self.source = document, source

    def fail(self, where: str, cause: str) -> StarInputError:
        return StarInputError(self.source, f"{where}: {cause}")

    def objects(self, key: str) -> list[dict[str, Any]]:
        items = self.document[key]
        if not isinstance(items, list):
            raise self.fail(key, f"expected a list, got {type(items).__name__}")
        for i, item in enumerate(items):
            if not isinstance(item, dict):
                raise self.fail(f"{key}[{i}]", f"expected an object, got {type(item).__name__}")
        return items

    def index(self, where: str, value: Any, key: str, optional: bool = True) -> None:
        """``value`` is an index into the top-level list ``key`` (or absent, if optional)."""
        if value is None and optional:
            return
        size = len(self.document[key])
        if not _is_index(value):
            raise self.fail(where, f"expected an index into {key}, got {value!r}")
        if not 0 <= value < size:
            raise self.fail(where, f"index {value} out of range ({size} {key})")

    def count(self, where: str, value: Any, minimum: int, optional: bool = True) -> None:
        if value is None and optional:
            return
        if not _is_index(value) or value < minimum:
            raise self.fail(where, f"expected an integer >= {minimum}, got {value!r}")

    def indices(self, where: str, value: Any, key: str) -> list[int]:
        if not isinstance(value, list):
            raise self.fail(where, f"expected a list of indices, got {value!r}")
        for k, item in enumerate(value):
            self.index(f"{where}[{k}]", item, key, optional=False)
        if len(set(value)) != len(value):
            raise self.fail(where, "lists an index twice")
        return value

    def string(self, where: str, value: Any) -> None:
        if value is not None and not isinstance(value, str):
            raise self.fail(where, f"expected a string, got {value!r}")


def _validate(document: dict[str, Any], source: Path) -> None:
    """Refuse a document whose used properties have the wrong type, range or structure."""
    check = _Checker(document, source)
    buffers, views = check.objects("buffers"), check.objects("bufferViews")
    for i, buffer in enumerate(buffers):
        check.string(f"buffers[{i}].uri", buffer.get("uri"))
    for i, view in enumerate(views):
        where = f"bufferViews[{i}]"
        check.index(f"{where}.buffer", view.get("buffer"), "buffers", optional=False)
        check.count(f"{where}.byteOffset", view.get("byteOffset"), 0)
        check.count(f"{where}.byteLength", view.get("byteLength"), 1, optional=False)
        check.count(f"{where}.byteStride", view.get("byteStride"), 1)
    for i, acc in enumerate(check.objects("accessors")):
        where = f"accessors[{i}]"
        check.index(f"{where}.bufferView", acc.get("bufferView"), "bufferViews")
        check.count(f"{where}.byteOffset", acc.get("byteOffset"), 0)
        check.count(f"{where}.count", acc.get("count"), 1, optional=False)
        if not _is_index(acc.get("componentType")) or acc["componentType"] not in _COMPONENTS:
            raise check.fail(f"{where}.componentType", f"unknown {acc.get('componentType')!r}")
        if not isinstance(acc.get("type"), str) or acc["type"] not in _WIDTHS:
            raise check.fail(f"{where}.type", f"unknown {acc.get('type')!r}")
    nodes = check.objects("nodes")
    parent_of: dict[int, int] = {}
    for i, node in enumerate(nodes):
        where = f"nodes[{i}]"
        check.string(f"{where}.name", node.get("name"))
        check.index(f"{where}.mesh", node.get("mesh"), "meshes")
        check.index(f"{where}.skin", node.get("skin"), "skins")
        for child in check.indices(f"{where}.children", node.get("children", []), "nodes"):
            if child in parent_of:
                raise check.fail(
                    f"{where}.children", f"node {child} already has parent {parent_of[child]}"
                )
            parent_of[child] = i
        for prop, size in _TRS_SIZES.items():
            value = node.get(prop)
            if value is not None and not (
                isinstance(value, list) and len(value) == size and all(map(_is_number, value))
            ):
                raise check.fail(
                    f"{where}.{prop}", f"expected {size} finite numbers, got {value!r}"
                )
    # With one parent at most, a cycle is a set of nodes that no root reaches.
    if unreached := set(range(len(nodes))) - _reachable(nodes, parent_of):
        raise check.fail(f"nodes[{min(unreached)}].children", "the node hierarchy has a cycle")
    for s, skin in enumerate(check.objects("skins")):
        joints = check.indices(f"skins[{s}].joints", skin.get("joints"), "nodes")
        if not joints:
            raise check.fail(f"skins[{s}].joints", "no joints")
        check.index(f"skins[{s}].inverseBindMatrices", skin.get("inverseBindMatrices"), "accessors")
    for m, mesh in enumerate(check.objects("meshes")):
        primitives = mesh.get("primitives")
        if not isinstance(primitives, list) or not all(isinstance(p, dict) for p in primitives):
            raise check.fail(f"meshes[{m}].primitives", "expected a list of objects")
        for k, prim in enumerate(primitives):
            where = f"meshes[{m}].primitives[{k}]"
            attributes = prim.get("attributes")
            if not isinstance(attributes, dict):
                raise check.fail(f"{where}.attributes", f"expected an object, got {attributes!r}")
            for name, value in attributes.items():
                check.index(f"{where}.attributes.{name}", value, "accessors", optional=False)
            check.index(f"{where}.indices", prim.get("indices"), "accessors")
            check.count(f"{where}.mode", prim.get("mode"), 0)
    for a, animation in enumerate(check.objects("animations")):
        where = f"animations[{a}]"
        check.string(f"{where}.name", animation.get("name"))
        samplers, channels = animation.get("samplers"), animation.get("channels")
        for key, items in (("samplers", samplers), ("channels", channels)):
            if not isinstance(items, list) or not all(isinstance(x, dict) for x in items):
                raise check.fail(f"{where}.{key}", "expected a list of objects")
        for k, sampler in enumerate(samplers):
            for key in ("input", "output"):
                check.index(f"{where}.samplers[{k}].{key}", sampler.get(key), "accessors", False)
            check.string(f"{where}.samplers[{k}].interpolation", sampler.get("interpolation"))
        for k, channel in enumerate(channels):
            sampler = channel.get("sampler")
            if not _is_index(sampler) or not 0 <= sampler < len(samplers):
                raise check.fail(f"{where}.channels[{k}].sampler", f"no sampler {sampler!r}")
            target = channel.get("target")
            if not isinstance(target, dict):
                raise check.fail(f"{where}.channels[{k}].target", f"expected an object: {target!r}")
            check.index(f"{where}.channels[{k}].target.node", target.get("node"), "nodes")
            check.string(f"{where}.channels[{k}].target.path", target.get("path"))


def _reachable(nodes: list[dict[str, Any]], parent_of: dict[int, int]) -> set[int]:
    """The nodes reached from the roots (nodes with no parent) through ``children``."""
    seen, stack = set(), [i for i in range(len(nodes)) if i not in parent_of]
    while stack:
        seen.add(node := stack.pop())
        stack.extend(nodes[node].get("children", []))
    return seen


# The last document parsed: (source, its bytes, (path, mtime_ns, size) of each external
# buffer, the document). ``star inspect`` reads a file once per clip and once per use (11
# parses of Xbot.glb's 7 clips, 0.1-0.2 s each); the same bytes parse once. GltfFile is
# never modified by its users (JsonObject is read-only), so sharing it is safe.
_last: tuple[Path, bytes, list[tuple[Path, int, int]], GltfFile] | None = None


def _stat(path: Path) -> tuple[Path, int, int]:
    info = path.stat()
    return path, info.st_mtime_ns, info.st_size


def _unchanged(external: list[tuple[Path, int, int]]) -> bool:
    try:
        return all(_stat(stat[0]) == stat for stat in external)
    except OSError:
        return False


def load_document(stream: BinaryIO, source: Path) -> GltfFile:
    """Parse a .glb or .gltf stream and fetch its buffers (external ones beside ``source``).

    The last document is kept: the same bytes from the same path (and unchanged external
    buffers) return it again without parsing.

    Raises:
        StarInputError: for a broken container or JSON, a version other than 2.x, or a
            buffer that cannot be read.
    """
    global _last
    data = stream.read()
    if _last is not None and _last[:2] == (source, data) and _unchanged(_last[2]):
        return _last[3]
    file, external = _parse_document(data, source)
    _last = (source, data, external, file)
    return file


def _parse_document(data: bytes, source: Path) -> tuple[GltfFile, list[tuple[Path, int, int]]]:
    """``load_document``'s parse: the document and the stat of each external buffer file."""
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
    _validate(document, source)
    gltf = _wrap(document)
    buffers, external = [], []
    for i, buffer in enumerate(gltf.buffers):
        if buffer.uri is None:
            if binary is None:
                raise StarInputError(source, f"buffer {i} has no data (no GLB BIN chunk)")
            buffers.append(binary)
        elif buffer.uri.startswith("data:"):
            try:
                buffers.append(base64.b64decode(buffer.uri.split(",", 1)[1], validate=True))
            except (IndexError, binascii.Error) as err:
                raise StarInputError(source, f"buffers[{i}].uri: bad data URI ({err})") from err
        else:
            path = source.parent / buffer.uri
            if not path.is_file():  # a device (/dev/zero) or a FIFO would never end
                raise StarInputError(source, f"buffers[{i}].uri: {buffer.uri!r} is not a file")
            try:
                external.append(_stat(path))
                buffers.append(path.read_bytes())
            except OSError as err:
                raise StarInputError(source, f"buffer {i}: cannot read {buffer.uri!r}") from err
    return GltfFile(gltf, buffers, source), external
