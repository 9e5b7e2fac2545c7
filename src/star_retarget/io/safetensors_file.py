"""The container of our model files: a safetensors table with JSON metadata, written atomically.

Tensors live in the safetensors table; every metadata value is JSON in its string table
(safetensors keeps only strings there). Readers get one ``StarInputError`` line for a file
that is unreadable, truncated, not safetensors, or whose metadata is not JSON. What the
tensors and keys mean is the caller's business (``model.file``, ``model.pct``,
``train.checkpoint``).
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from safetensors import SafetensorError, safe_open
from safetensors.torch import load_file, save
from torch import Tensor

from ..errors import StarInputError
from ._atomic import atomic_write

__all__ = ["read_tensors", "tensors_to_bytes", "write_tensors"]


def tensors_to_bytes(tensors: Mapping[str, Tensor], metadata: Mapping[str, Any]) -> bytes:
    """The file's bytes: contiguous CPU copies of ``tensors``, each metadata value as JSON."""
    text = {key: json.dumps(value) for key, value in metadata.items()}
    return save({k: v.detach().contiguous().cpu() for k, v in tensors.items()}, metadata=text)


def write_tensors(
    path: str | os.PathLike, tensors: Mapping[str, Tensor], metadata: Mapping[str, Any]
) -> None:
    """Write ``tensors_to_bytes`` atomically (a temporary file renamed into place)."""
    blob = tensors_to_bytes(tensors, metadata)
    with atomic_write(Path(path), "wb") as stream:
        stream.write(blob)


def read_tensors(path: str | os.PathLike) -> tuple[dict[str, Tensor], dict[str, Any]]:
    """Read a ``write_tensors`` file.

    Returns:
        (tensors by name, metadata with each value decoded from JSON).
    Raises:
        StarInputError: for an unreadable or non-safetensors file, or non-JSON metadata.
    """
    path = Path(path)
    try:
        with safe_open(str(path), framework="pt") as f:
            raw = dict(f.metadata() or {})
        tensors = load_file(str(path))
    except (OSError, SafetensorError) as err:
        raise StarInputError(path, f"not a readable safetensors file ({err})") from err
    try:
        metadata = {key: json.loads(value) for key, value in raw.items()}
    except json.JSONDecodeError as err:
        raise StarInputError(path, f"metadata is not JSON ({err})") from err
    return tensors, metadata
