"""R2ET's npz characters (``mixamo/characters/NAME.npz``): a skinned mesh on the canonical 22.

Fields used: ``rest_vertices`` (V, 3) hips-relative bind-pose vertices, cm; ``rest_faces``
(F, 3); ``skinning_weights`` (V, 22); ``skeleton`` (22, 3) local rest offsets, row 0 the hips'
rest position; ``joint_names`` (22,), which must be the canonical names in order;
``subject`` (optional) the name. Other fields (R2ET's own shape features) are ignored.

The file's vertices are relative to the hips; ``core.Character`` holds world bind-pose
vertices, so the reader adds ``skeleton[0]``. Weight rows sum to 1 only to 0.3 % on some
shared meshes; the reader renormalises them so that the rest pose skins to the rest mesh.
"""

from __future__ import annotations

import math
import os
import zipfile
import zlib
from pathlib import Path
from tokenize import TokenError
from typing import BinaryIO

import numpy as np

from ..core import CANONICAL_JOINTS, Character, Skeleton
from ..errors import StarInputError
from ._limits import check_finite_cm

__all__ = ["read_character"]

_REQUIRED = ("rest_vertices", "rest_faces", "skinning_weights", "skeleton", "joint_names")


def _checked_field(archive: np.lib.npyio.NpzFile, key: str, source: Path) -> np.ndarray:
    """One array of the archive, its npy header checked against the member's size first.

    A header may declare any shape: (1e11, 3) would make numpy allocate 2.4 TB before
    finding the data missing, so the declared size must fit in the member's bytes.
    """
    member = f"{key}.npy"
    info = archive.zip.getinfo(member)
    with archive.zip.open(member) as stream:
        version = np.lib.format.read_magic(stream)
        read_header = (
            np.lib.format.read_array_header_1_0
            if version == (1, 0)
            else np.lib.format.read_array_header_2_0
        )
        shape, _, dtype = read_header(stream)
        available = info.file_size - stream.tell()
    if dtype.hasobject:
        raise StarInputError(source, f"{key}: object arrays are not supported")
    declared = math.prod(shape) * dtype.itemsize
    if declared > available:
        raise StarInputError(
            source, f"{key}: header declares shape {shape} ({declared} bytes), data has {available}"
        )
    return archive[key]


def _numbers(source: Path, key: str, array: np.ndarray) -> np.ndarray:
    """``array`` as float64 if it holds real numbers (float or integer), all finite."""
    if array.dtype.kind not in "fiu":
        raise StarInputError(source, f"{key}: dtype {array.dtype} is not a real number type")
    values = np.asarray(array, dtype=np.float64)
    if not np.isfinite(values).all():
        raise StarInputError(source, f"{key}: non-finite values")
    return values


def read_character(stream: BinaryIO, source: str | os.PathLike = "<stream>") -> Character:
    """Read an npz character.

    Args:
        stream: binary stream of the npz (zip) file.
        source: the file's path, for the default name and error messages.
    Returns:
        The character: canonical skeleton, world bind-pose vertices (V, 3) cm, faces (F, 3),
        weights (V, 22) with rows renormalised to 1; name from ``subject`` or the file stem.
    Raises:
        StarInputError: if the file is not a readable npz, a field is missing, malformed,
            non-finite or larger than its data, or the joints are not the canonical 22.
    """
    source = Path(source)
    try:
        archive = np.load(stream, allow_pickle=False)
        if not isinstance(archive, np.lib.npyio.NpzFile):  # a bare .npy array
            raise StarInputError(source, "not an npz archive (a single .npy array)")
        with archive as data:
            missing = [key for key in _REQUIRED if key not in data.files]
            if missing:
                raise StarInputError(source, f"missing npz field {', '.join(map(repr, missing))}")
            fields = {key: _checked_field(data, key, source) for key in _REQUIRED}
            subject = _checked_field(data, "subject", source) if "subject" in data.files else None
    # tokenize.TokenError: numpy's npy header parser on an unclosed bracket (not a ValueError)
    except (zipfile.BadZipFile, zlib.error, EOFError, OSError, ValueError, TokenError) as err:
        raise StarInputError(source, f"not a readable npz file ({err})") from err

    names = fields["joint_names"]
    if names.ndim != 1 or names.dtype.kind not in "US":
        raise StarInputError(source, f"joint_names: expected (22,) strings, got {names.dtype}")
    names = tuple(str(name) for name in names)
    if names != CANONICAL_JOINTS:
        shown = ", ".join(names) if len(names) <= 64 else f"{len(names)} names"
        raise StarInputError(source, f"joint_names are not the canonical 22: {shown}")
    if subject is not None and (subject.ndim != 0 or subject.dtype.kind not in "US"):
        raise StarInputError(source, f"subject: expected a string, got {subject.dtype}")
    weights = _numbers(source, "skinning_weights", fields["skinning_weights"])
    skeleton_cm = _numbers(source, "skeleton", fields["skeleton"])
    vertices = _numbers(source, "rest_vertices", fields["rest_vertices"])
    faces = fields["rest_faces"]
    if faces.dtype.kind not in "iu":
        raise StarInputError(source, f"rest_faces: dtype {faces.dtype} is not an integer type")
    check_finite_cm(source, "skeleton", skeleton_cm)
    check_finite_cm(source, "rest_vertices", vertices)
    if weights.ndim != 2 or (weights < 0).any() or not (weights.sum(axis=1) > 0).all():
        raise StarInputError(source, "skinning_weights: need (V, 22) rows >= 0 with a positive sum")
    try:
        skeleton = Skeleton.canonical(skeleton_cm)
        return Character(
            name=source.stem if subject is None else str(subject),
            skeleton=skeleton,
            # core.Character holds world vertices; the npz stores them relative to the hips.
            rest_vertices_cm=vertices + skeleton.offsets_cm[0],
            faces=faces,
            skinning_weights=weights / weights.sum(axis=1, keepdims=True),
        )
    except ValueError as err:
        raise StarInputError(source, f"malformed character: {err}") from err
