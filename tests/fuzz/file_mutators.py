"""Seeded mutators of the files a user hands besides motions and characters (issue 35):
joint maps (``--joint-map``), model files (``--checkpoint``) and train configs (``--config``).

Joint maps: the packaged ``rig/rig_maps/*.json``, mutated as JSON (any value replaced by an
interesting one, deleted, duplicated, nested deeper) or as bytes. Model files: the packaged
``star_v1`` model, mutated in its safetensors header (a tensor's dtype, shape or offsets),
in a metadata value (its JSON: the model config's sizes, the card), in a tensor's values (NaN,
inf, huge floats) or as bytes. Train configs: the packaged ``configs/train_*.yaml``, mutated
as their YAML values (as the joint maps' JSON), as YAML itself (a python tag, an alias that
expands a billion times, deep flow nesting) or as bytes. Each case is a pure function of its
numbers, as in ``mutators``.
"""

from __future__ import annotations

import copy
import json
import struct
from collections.abc import Callable
from importlib import resources
from typing import Any, TypeVar

import numpy as np
import yaml

__all__ = [
    "load_file_seeds",
    "mutate_config",
    "mutate_joint_map",
    "mutate_model",
    "repeat_mutation",
]

_VALUES: tuple[Any, ...] = (
    None, -1, 0, 1, 0.5, 1.0, 2**31, 2**63, 10**30, -(10**9), 1e-300, 1e300, float("nan"),
    float("inf"), "", "Hips", "x" * 300, True, False, [], {}, ["Hips", "Hips"], [7], {"a": []},
)  # fmt: skip
_DTYPES = ("F16", "F32", "F64", "BF16", "I8", "I32", "I64", "U8", "BOOL", "F8_E4M3", "XYZ")


def load_file_seeds(fmt: str) -> list[tuple[str, bytes]]:
    """The seeds of "jointmap", "model" or "config", as (label, bytes), from the package."""
    package = resources.files("star_retarget")
    if fmt in ("jointmap", "config"):
        folder = package / ("rig/rig_maps" if fmt == "jointmap" else "configs")
        wanted = (".json",) if fmt == "jointmap" else ("train_",)
        files = sorted((f for f in folder.iterdir() if any(w in f.name for w in wanted)), key=str)
        return [(f.name, f.read_bytes()) for f in files]
    model = package / "model" / "weights" / "star_v1.safetensors"
    return [(model.name, model.read_bytes())]


def _paths(value: Any, prefix: tuple = ()) -> list[tuple]:
    out = [prefix]
    if isinstance(value, dict):
        for key, v in value.items():
            out += _paths(v, (*prefix, key))
    elif isinstance(value, list):
        for k, v in enumerate(value[:6]):
            out += _paths(v, (*prefix, k))
    return out


def _json_mutation(document: Any, rng: np.random.Generator) -> tuple[Any, str]:
    """One mutation of any JSON value: (the value, what was done)."""
    paths = _paths(document)
    path = paths[int(rng.integers(len(paths)))]
    if not path:
        return copy.deepcopy(_VALUES[int(rng.integers(len(_VALUES)))]), "the whole document"
    parent = document
    for key in path[:-1]:
        parent = parent[key]
    last, kind = path[-1], int(rng.integers(4))
    if kind == 0 and isinstance(parent, dict):
        del parent[last]
        return document, f"delete {path}"
    if kind == 1:  # nested deeper than any real document
        parent[last] = json.loads("[" * 50 + json.dumps(parent[last]) + "]" * 50)
        return document, f"{path} nested 50 deep"
    if kind == 2 and isinstance(parent, dict):
        parent[f"{last}_copy"] = copy.deepcopy(parent[last])  # an unknown key
        return document, f"copy {path}"
    value = copy.deepcopy(_VALUES[int(rng.integers(len(_VALUES)))])
    parent[last] = value
    return document, f"{path} = {value!r}"


def _bytes_mutation(data: bytes, rng: np.random.Generator) -> tuple[bytes, str]:
    at = int(rng.integers(len(data)))
    if rng.random() < 0.5:
        return data[:at], f"cut at {at}"
    flipped = bytearray(data)
    flipped[at] ^= 1 << int(rng.integers(8))
    return bytes(flipped), f"bit flip at {at}"


T = TypeVar("T")


def repeat_mutation(
    mutation: Callable[[T, np.random.Generator], tuple[T, str]],
    value: T,
    rng: np.random.Generator,
) -> tuple[T, list[str]]:
    """One to three ``mutation``s of ``value`` in turn, and what each did."""
    whats = []
    for _ in range(int(rng.integers(1, 4))):
        value, what = mutation(value, rng)
        whats.append(what)
    return value, whats


def mutate_joint_map(seed: bytes, rng: np.random.Generator) -> tuple[bytes, list[str]]:
    if rng.random() < 0.15:
        data, what = _bytes_mutation(seed, rng)
        return data, [what]
    document, whats = repeat_mutation(_json_mutation, json.loads(seed), rng)
    return json.dumps(document).encode(), whats


def _split(data: bytes) -> tuple[dict[str, Any], bytes]:
    (size,) = struct.unpack("<Q", data[:8])
    return json.loads(data[8 : 8 + size]), data[8 + size :]


def _join(header: dict[str, Any], body: bytes) -> bytes:
    text = json.dumps(header).encode()
    return struct.pack("<Q", len(text)) + text + body


def mutate_model(seed: bytes, rng: np.random.Generator) -> tuple[bytes, list[str]]:
    header, body = _split(seed)
    tensors = sorted(k for k in header if k != "__metadata__")
    name = tensors[int(rng.integers(len(tensors)))]
    entry, kind = header[name], int(rng.integers(6))
    if kind == 0:
        entry["dtype"] = _DTYPES[int(rng.integers(len(_DTYPES)))]
        return _join(header, body), [f"{name}.dtype = {entry['dtype']}"]
    if kind == 1:
        entry["shape"] = [int(rng.choice((0, 1, 3, 2**20, 2**40)))] + entry["shape"][1:]
        return _join(header, body), [f"{name}.shape = {entry['shape']}"]
    if kind == 2:
        start, stop = entry["data_offsets"]
        entry["data_offsets"] = [start, stop + int(rng.choice((-4, 4, 2**40)))]
        return _join(header, body), [f"{name}.data_offsets = {entry['data_offsets']}"]
    if kind == 3:  # a metadata value's JSON
        metadata = header["__metadata__"]
        key = sorted(metadata)[int(rng.integers(len(metadata)))]
        value, what = _json_mutation(json.loads(metadata[key]), rng)
        metadata[key] = json.dumps(value)
        return _join(header, body), [f"metadata {key}: {what}"]
    if kind == 4 and entry["dtype"] in ("F16", "F32"):  # a NaN, inf or huge weight
        start, stop = entry["data_offsets"]
        width = 2 if entry["dtype"] == "F16" else 4
        value = float(rng.choice((np.nan, np.inf, -np.inf, 6.5e4)))
        raw = np.array([value], dtype=np.float16 if width == 2 else np.float32).tobytes()
        at = start + width * int(rng.integers((stop - start) // width))
        body = body[:at] + raw + body[at + width :]
        return _join(header, body), [f"{name}: a weight = {value}"]
    data, what = _bytes_mutation(_join(header, body), rng)
    return data, [what]


# YAML the JSON mutations cannot make: each is a whole document or a line added to one.
_YAML_CASES: tuple[tuple[str, str], ...] = (
    ("a python tag", "epochs: !!python/object/apply:os.system ['true']\n"),
    ("a billion laughs", "a: &a [x, x, x, x, x, x, x, x, x]\n" + "".join(
        f"{n}: &{n} [{', '.join(['*' + p] * 9)}]\n"
        for p, n in zip("abcdefgh", "bcdefghi", strict=True)
    ) + "lr_milestones: *i\n"),
    ("flow nesting 10,000 deep", "model: " + "[" * 10_000 + "]" * 10_000 + "\n"),
    ("an anchor merged into model", "base: &m {dropout: 2}\nmodel:\n  <<: *m\n"),
    ("a duplicate key", "epochs: 1\nepochs: 2\n"),
    ("a tab indent", "model:\n\tdropout: 0.1\n"),
)  # fmt: skip


def mutate_config(seed: bytes, rng: np.random.Generator) -> tuple[bytes, list[str]]:
    roll = rng.random()
    if roll < 0.15:
        data, what = _bytes_mutation(seed, rng)
        return data, [what]
    if roll < 0.3:
        what, text = _YAML_CASES[int(rng.integers(len(_YAML_CASES)))]
        return (text if rng.random() < 0.5 else seed.decode() + text).encode(), [what]
    document, whats = repeat_mutation(_json_mutation, yaml.safe_load(seed), rng)
    return yaml.safe_dump(document).encode(), whats
