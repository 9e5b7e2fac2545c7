"""A self-contained browser viewer of panels: a folder of static files, and a local server.

The folder holds ``index.html`` and ``viewer.js`` (ours, from ``viewer_assets/``), three.js
under ``three/`` (vendored in ``_vendor/three/`` with its MIT licence and version), and per
panel a skinned GLB (``retarget.save_result``) and its penetration masks; ``scene.json``
lists them with each frame's Pen. The masks are one row of ceil(V / 8) bytes per frame, the
(T, V) bool of ``Panel.penetrating`` packed by ``numpy.packbits(..., bitorder="little")``:
vertex v of frame t is bit v % 8 of byte t · ceil(V / 8) + v // 8. Vertex order is the
GLB's, which is the character's.

The page needs HTTP (browsers refuse ``fetch`` of ``file://``): ``serve`` binds 127.0.0.1
only.
"""

from __future__ import annotations

import errno
import functools
import json
import os
import shutil
import tempfile
from collections.abc import Sequence
from http.server import SimpleHTTPRequestHandler, ThreadingHTTPServer
from importlib import resources
from pathlib import Path

import numpy as np

from ..errors import StarError, StarInputError
from ..io._atomic import atomic_write
from ..io.gltf import CM_PER_METRE
from ..retarget import save_result
from .scene import Panel

__all__ = ["serve", "write_viewer"]

_MARKER = "scene.json"  # what makes a folder one that write_viewer may replace


def _safe_name(label: str) -> str:
    return "".join(c if c.isalnum() or c in "-_" else "_" for c in label)


def _copy_assets(folder: Path) -> None:
    package = resources.files(__package__)
    # The page's import map loads three.js from ./three/ (viewer_assets/index.html).
    vendored = package / "_vendor" / "three"
    for assets, into in ((package / "viewer_assets", folder), (vendored, folder / "three")):
        with resources.as_file(assets) as source:
            shutil.copytree(source, into, dirs_exist_ok=True)


def _write_panels(panels: Sequence[Panel], folder: Path) -> dict:
    (folder / "panels").mkdir()
    entries = []
    for k, panel in enumerate(panels):
        if len(panel.frame_idx) != panel.motion.num_frames:
            raise StarError(f"panel {panel.label!r}: the viewer needs every frame posed")
        stem = f"panels/{k:02d}_{_safe_name(panel.label)}"
        save_result(panel.motion, panel.character, folder / f"{stem}.glb")
        packed = np.packbits(panel.penetrating, axis=1, bitorder="little")  # (T, ceil(V/8))
        with atomic_write(folder / f"{stem}.mask", "wb") as stream:
            stream.write(packed.tobytes())
        entries.append(
            {
                "label": panel.label,
                "glb": f"{stem}.glb",
                "mask": f"{stem}.mask",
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


def write_viewer(panels: Sequence[Panel], folder: str | os.PathLike) -> Path:
    """Write the viewer of ``panels`` to ``folder`` (made whole, then moved into place).

    Args:
        panels: panels posed in every frame of the same clip length.
        folder: the output folder; an earlier viewer folder there is replaced, any other
            non-empty folder is refused.
    Returns:
        ``folder/index.html``.
    Raises:
        StarInputError: if ``folder`` is a file, a non-empty folder that is no viewer, or
            cannot be written.
        StarError: if the panels do not cover the same whole clip length.
    """
    folder = Path(folder)
    if len({p.num_frames for p in panels}) != 1:
        raise StarError("every panel must have the same number of frames")
    if folder.exists() and not folder.is_dir():
        raise StarInputError(folder, "exists and is not a folder")
    if folder.is_dir() and any(folder.iterdir()) and not (folder / _MARKER).is_file():
        raise StarInputError(folder, f"is a non-empty folder without {_MARKER}; not replacing it")
    try:
        folder.parent.mkdir(parents=True, exist_ok=True)
        work = Path(tempfile.mkdtemp(dir=folder.parent, prefix=f".{folder.name}."))
        umask = os.umask(0)
        os.umask(umask)
        work.chmod(0o777 & ~umask)  # mkdtemp makes 0700; the folder gets mkdir's permissions
    except OSError as err:
        raise StarInputError(folder, f"cannot write: {err.strerror or err}") from err
    try:
        _copy_assets(work)
        scene = _write_panels(panels, work)
        with atomic_write(work / _MARKER, "w") as stream:
            json.dump(scene, stream)
        if folder.exists():
            shutil.rmtree(folder)
        os.replace(work, folder)
    except BaseException:
        shutil.rmtree(work, ignore_errors=True)
        raise
    return folder / "index.html"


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
