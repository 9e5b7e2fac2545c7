"""Seeing a retarget: panels of posed characters with their penetrating vertices in red.

``scene`` poses the characters and marks penetration with the Pen metric's own test
(Decision 5); ``raster`` draws them offscreen (moderngl on EGL, no display needed);
``video`` writes MP4, GIF and PNG; ``viewer`` writes and serves a three.js page. moderngl
and imageio-ffmpeg (the ``render`` extra) are imported only when drawing and encoding.
"""

from .raster import Camera, PanelRenderer, gl_unavailable
from .scene import Panel, glb_panel, pose_panel, retarget_panels
from .video import render_file
from .viewer import serve, write_viewer

__all__ = [
    "Camera",
    "Panel",
    "PanelRenderer",
    "gl_unavailable",
    "glb_panel",
    "pose_panel",
    "render_file",
    "retarget_panels",
    "serve",
    "write_viewer",
]
