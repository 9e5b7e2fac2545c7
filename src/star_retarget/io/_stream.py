"""Opening input files: plain or gzip (found by magic bytes, not by the name)."""

from __future__ import annotations

import gzip
import io
import os
import zlib
from pathlib import Path

from ..errors import StarInputError

_GZIP_MAGIC = b"\x1f\x8b"


def read_bytes(path: str | os.PathLike) -> bytes:
    """The file's bytes, gunzipped when it starts with the gzip magic.

    Raises:
        StarInputError: if the file cannot be read or its gzip stream is broken.
    """
    path = Path(path)
    try:
        data = path.read_bytes()
    except OSError as err:
        raise StarInputError(path, f"cannot read file: {err.strerror or err}") from err
    if data[:2] == _GZIP_MAGIC:
        try:
            data = gzip.decompress(data)
        except (OSError, EOFError, zlib.error) as err:  # zlib.error: corrupt deflate data
            raise StarInputError(path, f"broken gzip stream: {err}") from err
    return data


def open_binary(path: str | os.PathLike) -> io.BytesIO:
    """A binary stream over the (gunzipped) file contents."""
    return io.BytesIO(read_bytes(path))
