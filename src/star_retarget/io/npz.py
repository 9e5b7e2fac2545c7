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

import os
import zipfile
from pathlib import Path
from typing import BinaryIO

import numpy as np

from ..core import CANONICAL_JOINTS, Character, Skeleton
from ..errors import StarInputError

__all__ = ["read_character"]

_REQUIRED = ("rest_vertices", "rest_faces", "skinning_weights", "skeleton", "joint_names")


def read_character(stream: BinaryIO, source: str | os.PathLike = "<stream>") -> Character:
    """Read an npz character.

    Args:
        stream: binary stream of the npz (zip) file.
        source: the file's path, for the default name and error messages.
    Returns:
        The character: canonical skeleton, world bind-pose vertices (V, 3) cm, faces (F, 3),
        weights (V, 22) with rows renormalised to 1; name from ``subject`` or the file stem.
    Raises:
        StarInputError: if the file is not a readable npz, a field is missing or malformed,
            or the joints are not the canonical 22.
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
            fields = {key: data[key] for key in _REQUIRED}
            subject = str(data["subject"]) if "subject" in data.files else source.stem
    except (zipfile.BadZipFile, EOFError, OSError, ValueError) as err:
        raise StarInputError(source, f"not a readable npz file ({err})") from err

    names = tuple(str(name) for name in fields["joint_names"])
    if names != CANONICAL_JOINTS:
        raise StarInputError(source, f"joint_names are not the canonical 22: {', '.join(names)}")
    weights = np.asarray(fields["skinning_weights"], dtype=np.float64)
    sums = weights.sum(axis=1, keepdims=True) if weights.ndim == 2 else None
    if sums is not None and not (sums > 0).all():
        raise StarInputError(source, "a vertex has skinning weights summing to 0")
    try:
        skeleton = Skeleton.canonical(np.asarray(fields["skeleton"], dtype=np.float64))
        vertices = np.asarray(fields["rest_vertices"], dtype=np.float64)
        return Character(
            name=subject,
            skeleton=skeleton,
            # core.Character holds world vertices; the npz stores them relative to the hips.
            rest_vertices_cm=vertices + skeleton.offsets_cm[0],
            faces=fields["rest_faces"],
            skinning_weights=weights / sums if sums is not None else weights,
        )
    except ValueError as err:
        raise StarInputError(source, f"malformed character: {err}") from err
