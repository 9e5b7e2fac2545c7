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

from ..errors import StarInputError, check_regular
from ._atomic import atomic_write
from ._documents import loads_json

__all__ = ["MAX_METADATA_BYTES", "read_tensors", "tensors_to_bytes", "write_tensors"]

MAX_METADATA_BYTES = 16 << 20  # a model card is a few KiB; safetensors caps its header at 100 MB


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
        StarInputError: for a special file, an unreadable or non-safetensors file, or
            metadata that is not JSON, is nested too deep or is too long.
    """
    path = Path(path)
    check_regular(path)  # a FIFO or a device is refused before safetensors opens it
    try:
        with safe_open(str(path), framework="pt") as f:
            raw = dict(f.metadata() or {})
        tensors = load_file(str(path))
    except (OSError, SafetensorError) as err:
        raise StarInputError(path, f"not a readable safetensors file ({err})") from err
    metadata = {
        key: loads_json(value, path, f"metadata {key!r}", max_bytes=MAX_METADATA_BYTES)
        for key, value in raw.items()
    }
    return tensors, metadata
