"""An on-disk cache of characters' shape codes, so each process need not encode them again.

A shape code depends on three things, and its key hashes all three (BLAKE2b):

- the character's mesh data: rest vertices, faces, skinning weights and skeleton offsets
  (``mesh_digest``; dtype and shape included, so a reinterpreted array is another key);
- the identity of the model's shape encoder: the model file's bytes (``file_digest``, read
  once per built method), which covers the frozen PCT tensors it carries;
- the code kind (``"pct:42"``: the PCT feature of the seed-42 point draw, ``"descriptor"``)
  and ``FORMAT_VERSION``.

A code is one file ``<key>.code`` in the cache folder: 8 magic bytes, the 32-byte BLAKE2b
digest of the payload, then the (D,) code as little-endian float32. A file that is missing,
truncated, of another length or whose digest does not match is a miss (never an error): the
caller encodes again and the file is rewritten. Writes go through ``io.atomic_write`` (a
temporary file in the same folder, then ``os.replace``), so concurrent writers of one key
leave one whole file and a reader never sees half of one.

The folder (``cache_folder``): ``$STAR_CACHE_DIR`` if set, else ``$XDG_CACHE_HOME/star-retarget``
(an absolute XDG_CACHE_HOME only, as the XDG spec says), else ``~/.cache/star-retarget``; then
``shape_codes/`` under it. ``STAR_NO_CACHE`` set to anything but ``""`` or ``"0"`` turns the
cache off. The cache is a speed-up only: a folder that cannot be written is logged and
skipped.
"""

from __future__ import annotations

import hashlib
import logging
import os
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from torch import Tensor

from ..core import Character
from ..errors import StarInputError
from ..io import atomic_write

__all__ = [
    "CACHE_DIR_ENV",
    "FORMAT_VERSION",
    "NO_CACHE_ENV",
    "ShapeCodeCache",
    "cache_folder",
    "file_digest",
    "mesh_digest",
]

log = logging.getLogger(__name__)

CACHE_DIR_ENV = "STAR_CACHE_DIR"
NO_CACHE_ENV = "STAR_NO_CACHE"
FORMAT_VERSION = 1  # bump when a code's meaning or the file layout changes
_MAGIC = b"STARSC1\n"
_DIGEST_BYTES = 32
_CHUNK_BYTES = 1 << 20


def _hasher() -> hashlib.blake2b:
    return hashlib.blake2b(digest_size=_DIGEST_BYTES)


def cache_folder(environ: Mapping[str, str] | None = None) -> Path | None:
    """The folder of cached shape codes, or None when the cache is off (module docstring).

    Args:
        environ: the environment to read; ``os.environ`` by default.
    """
    environ = os.environ if environ is None else environ
    if environ.get(NO_CACHE_ENV, "") not in ("", "0"):
        return None
    if override := environ.get(CACHE_DIR_ENV):
        return Path(override) / "shape_codes"
    xdg = environ.get("XDG_CACHE_HOME", "")
    if xdg and Path(xdg).is_absolute():
        return Path(xdg) / "star-retarget" / "shape_codes"
    try:
        home = Path.home()
    except RuntimeError:  # no HOME and no passwd entry: nowhere to cache
        return None
    return home / ".cache" / "star-retarget" / "shape_codes"


def mesh_digest(character: Character) -> str:
    """Hex digest of the mesh data a shape code is computed from.

    Covers ``rest_vertices_cm``, ``faces``, ``skinning_weights`` and the skeleton's
    ``offsets_cm``, each with its dtype and shape.
    """
    digest = _hasher()
    arrays = (
        character.rest_vertices_cm,
        character.faces,
        character.skinning_weights,
        character.skeleton.offsets_cm,
    )
    for array in arrays:
        array = np.ascontiguousarray(array)
        digest.update(f"{array.dtype.str}{array.shape};".encode())
        digest.update(array.data)  # C-contiguous, so hashed in place without a copy
    return digest.hexdigest()


def file_digest(path: str | os.PathLike) -> str:
    """Hex digest of a file's bytes.

    Raises:
        StarInputError: if the file cannot be read.
    """
    digest = _hasher()
    try:
        with open(path, "rb") as stream:
            while chunk := stream.read(_CHUNK_BYTES):
                digest.update(chunk)
    except OSError as err:
        raise StarInputError(path, f"cannot read: {err.strerror or err}") from err
    return digest.hexdigest()


def _payload_digest(payload: bytes) -> bytes:
    digest = _hasher()
    digest.update(payload)
    return digest.digest()


@dataclass(frozen=True)
class ShapeCodeCache:
    """Shape codes stored as one file each in ``folder`` (module docstring).

    Attributes:
        folder: where the ``<key>.code`` files live; made on the first write.
    """

    folder: Path

    @classmethod
    def from_environment(cls, environ: Mapping[str, str] | None = None) -> ShapeCodeCache | None:
        """The cache in ``cache_folder(environ)``, or None when the cache is off."""
        folder = cache_folder(environ)
        return None if folder is None else cls(folder)

    @staticmethod
    def key(model_digest: str, mesh: str, kind: str) -> str:
        """The key of a code: a hex digest of the encoder's identity, the mesh and the kind.

        Args:
            model_digest: ``file_digest`` of the model file.
            mesh: ``mesh_digest`` of the character.
            kind: what the code is and how it was drawn, e.g. ``"pct:42"`` or ``"descriptor"``.
        """
        digest = _hasher()
        digest.update(f"{FORMAT_VERSION}|{kind}|{model_digest}|{mesh}".encode())
        return digest.hexdigest()

    def path(self, key: str) -> Path:
        """The file that holds the code of ``key``."""
        return self.folder / f"{key}.code"

    def load(self, key: str, dim: int) -> Tensor | None:
        """The (dim,) float32 CPU code stored under ``key``, or None if there is no whole one."""
        path = self.path(key)
        try:
            data = path.read_bytes()
        except FileNotFoundError:
            return None
        except OSError as err:  # unreadable (a folder, no permission): as if absent
            log.debug("shape cache: cannot read %s (%s)", path, err)
            return None
        header = len(_MAGIC) + _DIGEST_BYTES
        payload = data[header:]
        if (
            len(data) != header + 4 * dim
            or not data.startswith(_MAGIC)
            or data[len(_MAGIC) : header] != _payload_digest(payload)
        ):
            log.debug("shape cache: ignoring the corrupt or stale %s", path)
            return None
        return torch.from_numpy(np.frombuffer(payload, dtype="<f4").astype(np.float32))

    def store(self, key: str, code: Tensor) -> None:
        """Write ``code`` ((D,), any device) under ``key``, atomically; a failure is logged."""
        payload = np.ascontiguousarray(code.detach().cpu().numpy(), dtype="<f4").tobytes()
        path = self.path(key)
        try:
            with atomic_write(path, "wb") as stream:
                stream.write(_MAGIC + _payload_digest(payload) + payload)
        except StarInputError as err:  # a read-only or full cache costs speed, not the run
            log.warning("shape cache: not written (%s); set %s=1 to turn it off", err, NO_CACHE_ENV)
