"""A self-contained browser viewer of panels: a folder of static files, and a local server.

The folder holds ``index.html`` and ``viewer.js`` (ours, from ``viewer_assets/``), three.js
under ``three/`` (vendored in ``_vendor/three/`` with its MIT licence and version), and per
panel a skinned GLB (``retarget.save_result``) and its penetration masks; ``scene.json``
lists them with each frame's Pen. The masks are one row of ceil(V / 8) bytes per frame, the
(T, V) bool of ``Panel.penetrating`` packed by ``numpy.packbits(..., bitorder="little")``:
vertex v of frame t is bit v % 8 of byte t · ceil(V / 8) + v // 8. The contact marks
(``Panel.contacts``) are two such masks per frame, kept then lost: frame t's row of
2 · ceil(V / 8) bytes holds ``contacts == KEPT`` packed, then ``contacts == LOST``. Vertex
order is the GLB's, which is the character's. The folder's
marker (``io.output_guard``) lists the files ``star view`` wrote there: a folder without it
must be empty, and no other file in it is ever replaced or removed.

The page needs HTTP (browsers refuse ``fetch`` of ``file://``): ``serve`` binds 127.0.0.1
only.
"""

from __future__ import annotations

import contextlib
import errno
import functools
import json
import os
from collections.abc import Iterable, Sequence
from http.server import SimpleHTTPRequestHandler, ThreadingHTTPServer
from importlib import resources
from pathlib import Path

import numpy as np

from ..data.self_contacts import KEPT, LOST
from ..errors import StarError
from ..io._atomic import atomic_write
from ..io.gltf import CM_PER_METRE
from ..io.output_guard import Inputs, OwnedFolder
from ..retarget import save_result
from .scene import Panel

__all__ = ["VIEW_COMMAND", "serve", "viewer_folder", "write_viewer"]

VIEW_COMMAND = "star view"  # the owner named in the folder's marker (io.output_guard)
_SCENE = "scene.json"
_PANEL_FILES = ("glb", "mask", "contacts")  # the files of each panel, by extension


def _safe_name(label: str) -> str:
    return "".join(c if c.isalnum() or c in "-_" else "_" for c in label)


def _asset_files() -> dict[str, bytes]:
    """The page's own files: relative path ("/") -> bytes. The page's import map loads
    three.js from ./three/ (viewer_assets/index.html), vendored in ``_vendor/three``."""
    package = resources.files(__package__)
    files = {}
    pending = [(package / "viewer_assets", ""), (package / "_vendor" / "three", "three/")]
    while pending:
        node, prefix = pending.pop()
        for child in node.iterdir():
            if child.is_dir():
                pending.append((child, f"{prefix}{child.name}/"))
            elif not child.name.startswith("."):
                files[f"{prefix}{child.name}"] = child.read_bytes()
    return files


def _panel_stems(panels: Sequence[Panel]) -> list[str]:
    return [f"panels/{k:02d}_{_safe_name(panel.label)}" for k, panel in enumerate(panels)]


def _write_panels(panels: Sequence[Panel], folder: Path) -> dict:
    entries = []
    for panel, stem in zip(panels, _panel_stems(panels), strict=True):
        if len(panel.frame_idx) != panel.motion.num_frames:
            raise StarError(f"panel {panel.label!r}: the viewer needs every frame posed")
        save_result(panel.motion, panel.character, folder / f"{stem}.glb")
        packed = np.packbits(panel.penetrating, axis=1, bitorder="little")  # (T, ceil(V/8))
        with atomic_write(folder / f"{stem}.mask", "wb") as stream:
            stream.write(packed.tobytes())
        marks = np.concatenate(
            [
                np.packbits(panel.contacts == kind, axis=1, bitorder="little")
                for kind in (KEPT, LOST)
            ],
            axis=1,
        )  # (T, 2 ceil(V/8))
        with atomic_write(folder / f"{stem}.contacts", "wb") as stream:
            stream.write(marks.tobytes())
        entries.append(
            {
                "label": panel.label,
                "glb": f"{stem}.glb",
                "mask": f"{stem}.mask",
                "contacts": f"{stem}.contacts",
                "num_vertices": panel.character.num_vertices,
                "pen": [round(float(p), 6) for p in panel.pen],
                # Every vertex of every frame, metres (the GLB's unit): the camera's framing.
                "bounds_m": [
                    (panel.vertices_cm.min(axis=(0, 1)) / CM_PER_METRE).tolist(),
                    (panel.vertices_cm.max(axis=(0, 1)) / CM_PER_METRE).tolist(),
                ],
            }
        )
    return {"fps": panels[0].motion.fps, "num_frames": panels[0].num_frames, "panels": entries}


def viewer_folder(folder: str | os.PathLike) -> OwnedFolder:
    """The viewer folder as ours to write: empty, new, or written by ``star view``.

    Raises:
        StarInputError: for a file, or a folder of files that ``star view`` did not write.
    """
    return OwnedFolder.open(folder, VIEW_COMMAND, exclusive=True)


def write_viewer(
    panels: Sequence[Panel],
    folder: str | os.PathLike,
    inputs: Iterable[str | os.PathLike | None] = (),
) -> Path:
    """Write the viewer of ``panels`` to ``folder`` (``io.output_guard``'s rule).

    The folder must be new, empty or written by ``star view`` (its marker file). Only the
    viewer's own files are replaced, each atomically, ``scene.json`` last (and removed
    first, so that a page is never half old, half new); the files of an earlier viewer that
    this one does not write (panels no longer shown) are removed, and no other file ever is.

    Args:
        panels: panels posed in every frame of the same clip length.
        folder: the output folder (a link to a folder writes into that folder).
        inputs: the files the panels were read from, which are never replaced nor removed.
    Returns:
        ``folder/index.html``.
    Raises:
        StarInputError: if ``folder`` is a file, a folder that is no viewer, a planned file
            is an input, or it cannot be written.
        StarError: if the panels do not cover the same whole clip length.
    """
    if len({p.num_frames for p in panels}) != 1:
        raise StarError("every panel must have the same number of frames")
    owned = viewer_folder(folder)
    sources = Inputs(inputs)
    assets = _asset_files()
    panel_files = [f"{stem}.{ext}" for stem in _panel_stems(panels) for ext in _PANEL_FILES]
    planned = [*assets, *panel_files, _SCENE]
    for relative in planned:  # every file checked before the first is written
        owned.check(relative, sources)
    stale = sorted(owned.owned - set(planned))
    owned.record(planned)
    root = owned.folder
    with contextlib.suppress(FileNotFoundError):
        (root / _SCENE).unlink()  # ours (checked): no page of old panels and new files
    for relative, data in assets.items():
        with atomic_write(root / relative, "wb") as stream:
            stream.write(data)
    scene = _write_panels(panels, root)
    with atomic_write(root / _SCENE, "w") as stream:
        json.dump(scene, stream)
    for relative in stale:
        path = root / relative
        if sources.find(path) is None and not path.is_symlink():
            with contextlib.suppress(FileNotFoundError, IsADirectoryError):
                path.unlink()
    owned.rewrite(planned)
    return Path(folder) / "index.html"


class _QuietHandler(SimpleHTTPRequestHandler):
    def log_message(self, format: str, *args: object) -> None:
        """No access log on stderr."""


def serve(folder: str | os.PathLike, port: int = 8000) -> ThreadingHTTPServer:
    """An HTTP server of ``folder`` on 127.0.0.1 (call ``serve_forever`` on it).

    Args:
        folder: a folder written by ``write_viewer``.
        port: the TCP port; 0 picks a free one (``server.server_address[1]``).
    Raises:
        StarError: if the port is in use or cannot be bound.
    """
    handler = functools.partial(_QuietHandler, directory=str(folder))
    try:
        return ThreadingHTTPServer(("127.0.0.1", port), handler)
    except OSError as err:
        if err.errno == errno.EADDRINUSE:
            raise StarError(
                f"port {port} on 127.0.0.1 is in use; pick another with --port"
            ) from err
        raise StarError(f"cannot serve on 127.0.0.1:{port}: {err.strerror or err}") from err
