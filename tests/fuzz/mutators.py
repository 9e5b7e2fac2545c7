"""Seeded mutators of real shared files, one per reader (BVH, .bvh.gz, glTF/GLB, FBX, npz),
and of the packaged joint maps and model file (``file_mutators``).

Every case is a pure function of (format, seed, case number): ``mutate(fmt, seeds, rng)``
draws a seed file and one to three mutations from ``rng``, so a failing case is replayed
exactly from the numbers the harness prints. Mutations are structure-aware where a format has
structure worth keeping (BVH tokens and lines, glTF JSON with a rebuilt GLB container, npz
arrays and raw npy headers), plus plain byte mutations everywhere (bit flips, interesting
integers, cut, duplicated and deleted spans) so container code is reached too.

Seeds are read from ``../shared/data`` and kept small so that a case takes milliseconds:
Mixamo and mocap BVH clips are cut to their first frames (``Frames:`` rewritten).
"""

from __future__ import annotations

import copy
import gzip
import io
import json
import struct
import zipfile
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .file_mutators import (
    load_file_seeds,
    mutate_config,
    mutate_joint_map,
    mutate_model,
    repeat_mutation,
)

__all__ = ["FORMATS", "Case", "build_glb", "fuzz_case", "load_seeds", "mutate", "split_glb"]

FORMATS = ("bvh", "bvh.gz", "glb", "gltf", "npz", "fbx", "jointmap", "model", "config")
# The file name suffix of a format's cases, where it is not ".FORMAT".
_SUFFIXES = {"jointmap": ".json", "model": ".safetensors", "config": ".yaml"}

_SEED_FRAMES = 12  # frames kept of each BVH seed
_INTERESTING_INTS = (0, 1, -1, 2, 255, 256, 65535, 2**31 - 1, -(2**31), 2**32 - 1, 2**63 - 1)
_INTERESTING_NUMBERS = (
    "0", "-0", "1", "-1", "nan", "inf", "-inf", "1e308", "-1e308", "1e-300", "1e400",
    "3.4e38", "99999999999999999999", "0x10", "1,5", "", "abc", "1e", "--1",
)  # fmt: skip
_INTERESTING_JSON: tuple[Any, ...] = (
    None, -1, 0, 1, 2, 3, 10**6, 2**31, 2**64, -(2**40), 0.5, 1e308, -1e308, float("nan"),
    float("inf"), "x", "", True, False, [], {}, [0], [1, 2, 3, 4], [0.0, 0.0, 0.0],
    [float("nan")] * 4, [1e308] * 3, [[0]], {"a": 1},
)  # fmt: skip


@dataclass(frozen=True)
class Case:
    """One mutated file to write: its name suffix and contents (and a sidecar, for .gltf)."""

    suffix: str
    data: bytes
    what: str  # the seed and mutations, for the report
    sidecar: tuple[str, bytes] | None = None  # (file name, bytes) written beside it


# ---------------------------------------------------------------------------------- seeds


def _cut_bvh(text: str, num_frames: int) -> str:
    """A BVH text cut to its first ``num_frames`` frames (its ``Frames:`` line rewritten)."""
    lines = text.splitlines()
    at = next(i for i, line in enumerate(lines) if line.strip().startswith("Frames:"))
    frames = lines[at + 2 : at + 2 + num_frames]
    return "\n".join([*lines[:at], f"Frames: {len(frames)}", lines[at + 1], *frames]) + "\n"


def load_seeds(data: Path, fmt: str) -> list[tuple[str, bytes]]:
    """The seed files of format ``fmt``, as (label, bytes), read from the shared data folder."""
    if fmt in ("bvh", "bvh.gz"):
        mixamo = sorted((data / "mixamo/motions/r2et_demo/Ortiz").glob("*.bvh.gz"))[:2]
        mixamo += sorted((data / "mixamo/motions/san/Goblin_m").glob("*.bvh.gz"))[:1]
        cut = [
            (p.name, _cut_bvh(gzip.decompress(p.read_bytes()).decode(), _SEED_FRAMES).encode())
            for p in mixamo
        ]
        if fmt == "bvh.gz":
            return [(label, gzip.compress(b, mtime=0)) for label, b in cut]
        mocap = sorted((data / "mocap/bandai").glob("*.bvh"))[:1]
        mocap += sorted((data / "mocap/cmu").glob("*.bvh"))[:2]
        return cut + [(p.name, _cut_bvh(p.read_text(), _SEED_FRAMES).encode()) for p in mocap]
    if fmt in ("glb", "gltf"):
        return [(p.name, p.read_bytes()) for p in sorted((data / "gltf").glob("*.glb"))]
    if fmt in ("jointmap", "model", "config"):
        return load_file_seeds(fmt)
    if fmt == "npz":
        names = ("Castle_Guard", "XBot")
        return [(f"{n}.npz", (data / f"mixamo/characters/{n}.npz").read_bytes()) for n in names]
    paths = (data / "mixamo/fbx/clips/Ortiz/Situp To Idle.fbx", data / "fbx/x_bot.fbx")
    return [(p.name, p.read_bytes()) for p in paths]


# ---------------------------------------------------------------------------- byte level


def _bytes_mutation(data: bytes, rng: np.random.Generator) -> tuple[bytes, str]:
    """One byte-level mutation anywhere in ``data``."""
    buf = bytearray(data)
    n = len(buf)
    kind = int(rng.integers(6))
    at = int(rng.integers(max(n, 1)))
    if kind == 0:  # flip a few bits
        for _ in range(int(rng.integers(1, 9))):
            i = int(rng.integers(n))
            buf[i] ^= 1 << int(rng.integers(8))
        return bytes(buf), "bit flips"
    if kind == 1:  # an interesting little-endian integer
        value = _INTERESTING_INTS[int(rng.integers(len(_INTERESTING_INTS)))]
        width = (1, 2, 4, 8)[int(rng.integers(4))]
        packed = (value % (1 << (8 * width))).to_bytes(width, "little")
        buf[at : at + width] = packed
        return bytes(buf[:n]), f"int {value} x{width} at {at}"
    if kind == 2:  # truncate
        return bytes(buf[:at]), f"cut at {at}"
    if kind == 3:  # delete a span
        span = int(rng.integers(1, 64))
        del buf[at : at + span]
        return bytes(buf), f"delete {span} at {at}"
    if kind == 4:  # duplicate a span
        span = int(rng.integers(1, 256))
        buf[at:at] = buf[at : at + span]
        return bytes(buf), f"duplicate {span} at {at}"
    span = int(rng.integers(1, 16))  # random bytes
    buf[at : at + span] = rng.integers(0, 256, span, dtype=np.uint8).tobytes()
    return bytes(buf), f"random {span} at {at}"


# ----------------------------------------------------------------------------------- BVH


def _bvh_mutation(text: str, rng: np.random.Generator) -> tuple[str, str]:
    """One token- or line-level mutation of BVH text."""
    lines = text.split("\n")
    kind = int(rng.integers(7))
    # Half the mutations hit the MOTION section, which is only a few lines of a seed.
    motion = next((j for j, s in enumerate(lines) if s.startswith("MOTION")), 0)
    i = int(rng.integers(motion if rng.random() < 0.5 else 0, len(lines)))
    words = lines[i].split()
    if kind == 0 and words:  # a plausible number: the file often stays valid
        k = int(rng.integers(len(words)))
        words[k] = f"{float(rng.normal(0.0, 100.0)):.6f}"
        lines[i] = " ".join(words)
        return "\n".join(lines), f"line {i + 1} word {k} -> {words[k]}"
    if kind == 1 and words:  # a word becomes an interesting number or keyword
        k = int(rng.integers(len(words)))
        pool = _INTERESTING_NUMBERS + ("{", "}", "JOINT", "ROOT", "End", "MOTION", "CHANNELS")
        words[k] = pool[int(rng.integers(len(pool)))]
        lines[i] = " ".join(words)
        return "\n".join(lines), f"line {i + 1} word {k} -> {words[k]!r}"
    if kind == 2:
        del lines[i]
        return "\n".join(lines), f"delete line {i + 1}"
    if kind == 3:
        lines.insert(i, lines[int(rng.integers(len(lines)))])
        return "\n".join(lines), f"duplicate a line at {i + 1}"
    if kind == 4:  # header numbers: Frames, Frame Time, channel counts
        at = next((j for j, s in enumerate(lines) if s.startswith("Frame")), 0)
        j = at + int(rng.integers(2))
        label = "Frames:" if lines[j].startswith("Frames:") else "Frame Time:"
        value = _INTERESTING_NUMBERS[int(rng.integers(len(_INTERESTING_NUMBERS)))]
        lines[j] = f"{label} {value}"
        return "\n".join(lines), f"{label} {value}"
    if kind == 5 and words:  # drop or repeat a word
        k = int(rng.integers(len(words)))
        words[k : k + 1] = [] if rng.integers(2) else [words[k]] * 2
        lines[i] = " ".join(words)
        return "\n".join(lines), f"line {i + 1} word {k} dropped or repeated"
    j = int(rng.integers(len(lines)))
    lines[i], lines[j] = lines[j], lines[i]
    return "\n".join(lines), f"swap lines {i + 1}, {j + 1}"


def _mutate_bvh(seed: bytes, rng: np.random.Generator) -> tuple[bytes, list[str]]:
    if rng.random() < 0.15:
        data, what = _bytes_mutation(seed, rng)
        return data, [what]
    text, whats = repeat_mutation(_bvh_mutation, seed.decode(), rng)
    return text.encode(), whats


def _mutate_bvh_gz(seed: bytes, rng: np.random.Generator) -> tuple[bytes, list[str]]:
    if rng.random() < 0.5:  # corrupt the deflate stream or the gzip header and trailer
        data, what = _bytes_mutation(seed, rng)
        return data, [f"gzip bytes: {what}"]
    data, whats = _mutate_bvh(gzip.decompress(seed), rng)
    return gzip.compress(data, mtime=0), whats


# ---------------------------------------------------------------------------------- glTF


def split_glb(data: bytes) -> tuple[dict[str, Any], bytes]:
    size = struct.unpack_from("<I", data, 12)[0]
    document = json.loads(data[20 : 20 + size])
    rest = data[20 + size :]
    return document, rest[8 : 8 + struct.unpack_from("<I", rest, 0)[0]] if rest else b""


def build_glb(document: dict[str, Any], binary: bytes) -> bytes:
    text = json.dumps(document, separators=(",", ":")).encode()
    text += b" " * (-len(text) % 4)
    binary += b"\0" * (-len(binary) % 4)
    body = struct.pack("<II", len(text), 0x4E4F534A) + text
    body += struct.pack("<II", len(binary), 0x004E4942) + binary
    return b"glTF" + struct.pack("<II", 2, 12 + len(body)) + body


def _paths(value: Any, prefix: tuple) -> list[tuple]:
    """Every path into a JSON value (animations: only their first few channels and samplers)."""
    out = [prefix]
    if isinstance(value, dict):
        for key, v in value.items():
            out += _paths(v, (*prefix, key))
    elif isinstance(value, list):
        for k, v in enumerate(value[:8] if len(prefix) >= 2 else value):
            out += _paths(v, (*prefix, k))
    return out


def _get(document: Any, path: tuple) -> Any:
    for key in path:
        document = document[key]
    return document


def _json_mutation(document: dict[str, Any], rng: np.random.Generator) -> str:
    """One structural mutation of a glTF document, in place; returns what it did."""
    nodes = document.get("nodes") or []
    kind = int(rng.integers(10))
    if kind == 0 and nodes:  # a cycle, a node that is its own child, or a second parent
        i = int(rng.integers(len(nodes)))
        j = int(rng.integers(len(nodes))) if rng.random() < 0.7 else i
        nodes[i].setdefault("children", []).append(j)
        return f"nodes[{i}].children += [{j}]"
    if kind == 1 and nodes:  # a TRS property of the wrong length or with a bad number
        i = int(rng.integers(len(nodes)))
        prop = ("translation", "rotation", "scale", "matrix")[int(rng.integers(4))]
        size = int(rng.integers(0, 17))
        fill = _INTERESTING_JSON[int(rng.integers(len(_INTERESTING_JSON)))]
        value = [
            copy.deepcopy(fill) if rng.random() < 0.3 else float(rng.normal()) for _ in range(size)
        ]
        nodes[i][prop] = value
        return f"nodes[{i}].{prop} = {value!r}"
    top = [k for k, v in document.items() if isinstance(v, list) and v]
    if not top:
        return "nothing to mutate"
    key = top[int(rng.integers(len(top)))]
    paths = [p for p in _paths(document[key], (key,)) if len(p) > 1]
    path = paths[int(rng.integers(len(paths)))]
    parent, last = _get(document, path[:-1]), path[-1]
    if kind == 2 and isinstance(parent, dict):
        del parent[last]
        return f"delete {path}"
    if kind == 3 and isinstance(parent, list):  # an element list changes length
        if rng.random() < 0.5:
            parent.append(copy.deepcopy(parent[last]))
            return f"append a copy of {path}"
        del parent[last]
        return f"delete {path}"
    if kind == 4 and isinstance(_get(document, path), int):  # an index or count off by a bit
        value = _get(document, path) + int(rng.choice((-1, 1, 2, 1000)))
        parent[last] = value
        return f"{path} = {value}"
    value = copy.deepcopy(_INTERESTING_JSON[int(rng.integers(len(_INTERESTING_JSON)))])
    parent[last] = value
    return f"{path} = {value!r}"


def _mutate_gltf(seed: bytes, rng: np.random.Generator, suffix: str) -> Case:
    document, binary = split_glb(seed)
    whats = []
    mode = rng.random()
    if mode < 0.75:
        for _ in range(int(rng.integers(1, 4))):
            whats.append(_json_mutation(document, rng))
    elif mode < 0.9:
        binary, what = _bytes_mutation(binary, rng)
        whats.append(f"BIN chunk: {what}")
    if suffix == ".gltf":  # the same document with its buffer in a sidecar file
        for buffer in document.get("buffers") or []:
            if isinstance(buffer, dict):
                buffer["uri"] = "fuzz.bin"
        text = json.dumps(document).encode()
        if mode >= 0.9:
            text, what = _bytes_mutation(text, rng)
            whats.append(f"JSON text: {what}")
        return Case(suffix, text, "; ".join(whats), ("fuzz.bin", binary))
    data = build_glb(document, binary)
    if mode >= 0.9:
        data, what = _bytes_mutation(data, rng)
        whats.append(f"GLB bytes: {what}")
    return Case(suffix, data, "; ".join(whats))


# ----------------------------------------------------------------------------------- npz


def _npz_field_mutation(fields: dict[str, np.ndarray], rng: np.random.Generator) -> str:
    """One mutation of one npz array, in place; returns what it did."""
    key = sorted(fields)[int(rng.integers(len(fields)))]
    a = fields[key]
    kind = int(rng.integers(9))
    if kind == 0:
        del fields[key]
        return f"delete {key}"
    if kind == 1:
        fields[key] = a.reshape(-1)[:1].reshape(()) if a.size else np.array(0)
        return f"{key} 0-d"
    if kind == 2 and a.dtype.kind in "fiu" and a.size:  # a bad value somewhere
        out = a.astype(np.float64)
        value = (np.nan, np.inf, -np.inf, 1e308, -1e30, 1e30, 0.0, -1.0, 2**40)[
            int(rng.integers(9))
        ]
        out.reshape(-1)[rng.integers(out.size, size=int(rng.integers(1, 4)))] = value
        fields[key] = out.astype(a.dtype) if rng.random() < 0.3 else out
        return f"{key} gets {value}"
    if kind == 3:
        fields[key] = a.T if a.ndim == 2 else a.reshape(1, -1)
        return f"{key} transposed"
    if kind == 4:
        fields[key] = a[: int(rng.integers(max(len(a), 1)))] if a.ndim else a
        return f"{key} cut"
    if kind == 5:
        dtype = (np.float16, np.int8, np.uint64, np.bool_, np.complex64, "U3", "S2")[
            int(rng.integers(7))
        ]
        try:
            fields[key] = a.astype(dtype)
        except (ValueError, TypeError):
            fields[key] = np.zeros(a.shape, dtype)
        return f"{key} as {np.dtype(dtype)}"
    if kind == 6:
        fields[key] = np.array(["x"] * max(a.size, 1))
        return f"{key} strings"
    if kind == 7 and a.ndim >= 1:
        fields[key] = np.concatenate([a, a[:1]]) if len(a) else a
        return f"{key} one more row"
    fields[key] = np.empty((0,) + a.shape[1:], a.dtype)
    return f"{key} empty"


def _npz_bytes(fields: dict[str, np.ndarray]) -> bytes:
    out = io.BytesIO()
    np.savez(out, **fields)
    return out.getvalue()


def _npy_header_mutation(data: bytes, rng: np.random.Generator) -> tuple[bytes, str]:
    """Rewrite one member's npy header: a huge or odd shape, another dtype, bad order."""
    source = zipfile.ZipFile(io.BytesIO(data))
    names = source.namelist()
    victim = names[int(rng.integers(len(names)))]
    shapes = ("(100000000000, 3)", "(-1, 3)", "()", "(3,)", "(2**70,)", "(0, 0)", "(1, 2, 3, 4)")
    descrs = ("'<f4'", "'<f8'", "'|O'", "'<U99999999'", "'<c16'", "'>i8'", "'foo'")
    shape = shapes[int(rng.integers(len(shapes)))]
    descr = descrs[int(rng.integers(len(descrs)))] if rng.random() < 0.4 else None
    out = io.BytesIO()
    with zipfile.ZipFile(out, "w") as target:
        for name in names:
            member = source.read(name)
            if name == victim:
                size = struct.unpack_from("<H", member, 8)[0]
                header = member[10 : 10 + size].decode("latin1")
                start = header.index("'shape':")
                header = header[:start] + f"'shape': {shape}, }}"
                if descr is not None:
                    at = header.index("'descr':")
                    end = header.index(",", at)
                    header = header[:at] + f"'descr': {descr}" + header[end:]
                header = header.ljust(size - 1) + "\n"
                if len(header) > size:
                    header = header[: size - 1] + "\n"
                member = member[:8] + struct.pack("<H", len(header)) + header.encode("latin1")
                member += source.read(name)[10 + size :]
            target.writestr(name, member)
    return out.getvalue(), f"{victim} header shape {shape} descr {descr}"


def _mutate_npz(seed: bytes, rng: np.random.Generator) -> tuple[bytes, list[str]]:
    mode = rng.random()
    if mode < 0.15:
        data, what = _bytes_mutation(seed, rng)
        return data, [what]
    if mode < 0.3:
        data, what = _npy_header_mutation(seed, rng)
        return data, [what]
    with np.load(io.BytesIO(seed)) as archive:
        fields = {key: archive[key] for key in archive.files}
    with np.errstate(invalid="ignore"):  # casting NaN to an integer dtype is a wanted mutation
        whats = [_npz_field_mutation(fields, rng) for _ in range(int(rng.integers(1, 4)))]
    return _npz_bytes(fields), whats


# ------------------------------------------------------------------------------------ all


def _mutate_bytes_only(seed: bytes, rng: np.random.Generator) -> tuple[bytes, list[str]]:
    return repeat_mutation(_bytes_mutation, seed, rng)


_BYTE_MUTATORS: dict[str, Callable[[bytes, np.random.Generator], tuple[bytes, list[str]]]] = {
    "bvh": _mutate_bvh,
    "bvh.gz": _mutate_bvh_gz,
    "npz": _mutate_npz,
    "fbx": _mutate_bytes_only,
    "jointmap": mutate_joint_map,
    "model": mutate_model,
    "config": mutate_config,
}


def mutate(fmt: str, seeds: list[tuple[str, bytes]], rng: np.random.Generator) -> Case:
    """One mutated file of format ``fmt`` (see ``FORMATS``) from its ``seeds``, drawn by ``rng``."""
    label, seed = seeds[int(rng.integers(len(seeds)))]
    if fmt in ("glb", "gltf"):
        case = _mutate_gltf(seed, rng, f".{fmt}")
        return Case(case.suffix, case.data, f"{label}: {case.what}", case.sidecar)
    data, whats = _BYTE_MUTATORS[fmt](seed, rng)
    return Case(_SUFFIXES.get(fmt, f".{fmt}"), data, f"{label}: {'; '.join(whats)}")


def fuzz_case(fmt: str, seeds: list[tuple[str, bytes]], seed: int, case: int) -> Case:
    """Case number ``case`` of a run of format ``fmt`` with ``seed``: what the harness runs and
    a regression test replays."""
    return mutate(fmt, seeds, np.random.default_rng([seed, FORMATS.index(fmt), case]))
