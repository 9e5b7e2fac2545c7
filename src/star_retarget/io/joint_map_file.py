"""Reading a user's joint-map file (``--joint-map FILE.json``): a regular file, at most
``MAX_MAP_BYTES``, bounded JSON; ``rig.joint_maps.name_map_from_document`` checks the rest."""

from __future__ import annotations

import os
from pathlib import Path

from ..errors import StarInputError, check_regular
from ..rig.joint_maps import NameMap, name_map_from_document
from ._documents import loads_json

__all__ = ["MAX_MAP_BYTES", "read_name_map"]

MAX_MAP_BYTES = 1 << 20  # the packaged maps are under 4 KiB


def read_name_map(path: str | os.PathLike) -> NameMap:
    """A ``NameMap`` from a JSON file (``rig.joint_maps.name_map_from_document``'s form).

    Raises:
        StarInputError: for a special file (a FIFO, ``/dev/zero``: refused before it is
            opened), an unreadable or oversized file, bad or too deep JSON, an unknown key
            or a bad value; one line naming the file and the key.
    """
    path = Path(path)
    check_regular(path)
    try:
        with path.open("rb") as stream:
            data = stream.read(MAX_MAP_BYTES + 1)
    except OSError as err:
        raise StarInputError(path, f"cannot read the joint map: {err.strerror or err}") from err
    document = loads_json(data, path, "joint map", max_bytes=MAX_MAP_BYTES)
    return name_map_from_document(document, path)
