"""Opening input files: plain or gzip (found by magic bytes, not by the name).

Every reader first checks that its path is a regular file (``errors.check_regular``): a
FIFO would block the read forever and a device (``/dev/zero``, ``/dev/urandom``) never ends.
"""

from __future__ import annotations

import gzip
import io
import os
import zlib
from pathlib import Path
from typing import BinaryIO

from ..errors import StarInputError, check_regular

__all__ = ["open_binary", "read_bytes"]

_GZIP_MAGIC = b"\x1f\x8b"


def read_bytes(path: str | os.PathLike) -> bytes:
    """The file's bytes, gunzipped when it starts with the gzip magic.

    Raises:
        StarInputError: if the file cannot be read or its gzip stream is broken.
    """
    path = Path(path)
    check_regular(path)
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


def open_binary(path: str | os.PathLike) -> BinaryIO:
    """A binary stream over the file's contents, gunzipped when it starts with the gzip magic.

    A plain file is returned open, so that a reader may stream it (a long BVH clip is never
    held whole in memory); a gzip file is decompressed into memory first, so that a broken
    stream is found here. Use it as a context manager.

    Raises:
        StarInputError: if the file cannot be opened or its gzip stream is broken.
    """
    path = Path(path)
    check_regular(path)
    try:
        stream = path.open("rb")
        magic = stream.read(2)
        stream.seek(0)
    except OSError as err:
        raise StarInputError(path, f"cannot read file: {err.strerror or err}") from err
    if magic != _GZIP_MAGIC:
        return stream
    stream.close()
    return io.BytesIO(read_bytes(path))
