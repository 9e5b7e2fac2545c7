"""A still of posed panels side by side, drawn by matplotlib: no OpenGL, the default install.

For ``star demo`` (the moderngl renderer, ``star render``, is the optional extra
``render``). Each panel's mesh is seen from the front and a little to its left (turned
``TURN_DEG`` about +Y), orthographic, its triangles painted far to near, each shaded by the
angle between its normal and the view (flat lighting), red where a vertex penetrates
(``Panel.penetrating``: the Pen metric's own test, Decision 5), green and orange where a
self-contact of the source is kept and lost (``Panel.contacts``). Every panel has the same
scale; the label gives the method and the frame's Pen.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from ..data.self_contacts import KEPT, LOST
from ..io import atomic_write
from .raster import BASE_RGB, KEPT_CONTACT_RGB, LOST_CONTACT_RGB, PENETRATION_RGB
from .scene import Panel

__all__ = ["TURN_DEG", "draw_still"]

TURN_DEG = 30.0
_PANEL_HEIGHT_INCHES = 4.0


def _view(vertices_cm: np.ndarray) -> np.ndarray:
    """(V, 3) vertices turned by TURN_DEG about +Y: x right, y up, z towards the viewer."""
    angle = np.radians(TURN_DEG)
    turn = np.array(
        [[np.cos(angle), 0.0, np.sin(angle)], [0.0, 1.0, 0.0], [-np.sin(angle), 0.0, np.cos(angle)]]
    )
    return vertices_cm @ turn.T


def _faces(panel: Panel, frame: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(F, 3, 2) projected triangles far to near, their (F, 3) RGB colours and (F,) which
    are red."""
    view = _view(panel.vertices_cm[frame].astype(np.float64))
    faces = panel.character.faces
    triangles = view[faces]  # (F, 3, 3)
    normals = np.cross(triangles[:, 1] - triangles[:, 0], triangles[:, 2] - triangles[:, 0])
    length = np.linalg.norm(normals, axis=1)
    facing = np.abs(normals[:, 2]) / np.where(length > 0, length, 1.0)
    shade = 0.35 + 0.65 * facing  # flat lighting: the view direction is the light's
    red = panel.penetrating[frame][faces].any(axis=1)
    marks = panel.contacts[frame][faces]
    skin = np.select(
        [(marks == LOST).any(axis=1)[:, None], (marks == KEPT).any(axis=1)[:, None]],
        [LOST_CONTACT_RGB, KEPT_CONTACT_RGB],
        BASE_RGB,
    )
    colours = np.where(red[:, None], PENETRATION_RGB, skin) * shade[:, None]
    order = np.argsort(triangles[..., 2].mean(axis=1), kind="stable")  # far (small z) first
    return triangles[order, :, :2], colours[order], red[order]


def draw_still(panels: Sequence[Panel], path: str | os.PathLike, frame: int = 0) -> Path:
    """Write a PNG of the panels side by side at one of their posed frames.

    Red faces are drawn a second time over the body at 70 % opacity (as ``star render``
    does): a hand inside the belly is what penetration looks like, and the belly hides it.

    Args:
        panels: the panels (``scene.pose_panel``), each posed at ``frame`` at least.
        path: the .png to write (atomically).
        frame: index into each panel's posed frames.
    Returns:
        ``path`` as a ``Path``.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.collections import PolyCollection
    from matplotlib.figure import Figure

    drawn = [_faces(panel, frame) for panel in panels]
    spans = [np.ptp(t.reshape(-1, 2), axis=0) for t, _, _ in drawn]
    half_x = max(span[0] for span in spans) / 2 * 1.1
    half_y = max(span[1] for span in spans) / 2 * 1.1
    height = _PANEL_HEIGHT_INCHES
    figure = Figure(figsize=(len(panels) * height * half_x / half_y, height + 0.6))
    FigureCanvasAgg(figure)
    for k, (panel, (triangles, colours, red)) in enumerate(zip(panels, drawn, strict=True)):
        axes = figure.add_axes((k / len(panels), 0.0, 1 / len(panels), height / (height + 0.6)))
        own = triangles.reshape(-1, 2)
        middle = (own.max(axis=0) + own.min(axis=0)) / 2  # each panel centred on its mesh
        axes.add_collection(PolyCollection(triangles, facecolors=colours, edgecolors="none"))
        axes.add_collection(
            PolyCollection(triangles[red], facecolors=PENETRATION_RGB, edgecolors="none",
                           alpha=0.7)
        )  # fmt: skip
        axes.set_xlim(middle[0] - half_x, middle[0] + half_x)
        axes.set_ylim(middle[1] - half_y, middle[1] + half_y)
        axes.set_aspect("equal")
        axes.set_axis_off()
        axes.set_title(f"{panel.label}: Pen {100 * panel.pen[frame]:.1f} %", fontsize=11)
    figure.suptitle(
        f"frame {int(panels[0].frame_idx[frame])}; red: limb vertices inside the body",
        fontsize=9,
    )
    path = Path(path)
    with atomic_write(path, "wb") as stream:
        figure.savefig(stream, format="png", dpi=100)
    return path
