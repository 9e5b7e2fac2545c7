"""Rendered panels to files: MP4 (H.264), GIF, PNG (one frame or a contact sheet).

MP4 goes through the ffmpeg executable that the imageio-ffmpeg wheel ships, so nothing but
pip is needed. Every file is written atomically (``io._atomic``): an error or Ctrl-C leaves
no partial file.
"""

from __future__ import annotations

import math
import os
import shutil
import tempfile
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import BinaryIO

import numpy as np
from PIL import Image
from tqdm import tqdm

from ..errors import StarDependencyError, StarError, StarInputError
from ..io._atomic import atomic_write
from .raster import Camera, CameraMode, PanelRenderer
from .scene import Panel

__all__ = [
    "FPS_RANGE",
    "IMAGE_FORMATS",
    "MAX_PANEL_PIXELS",
    "check_fps",
    "check_panel_size",
    "image_format",
    "parse_frames",
    "render_file",
    "video_frames",
]

IMAGE_FORMATS = ("mp4", "gif", "png")
# The panels share one frame, which OpenGL caps per side (GL_MAX_RENDERBUFFER_SIZE: 16384
# on Mesa's llvmpipe here; ``PanelRenderer`` checks the context's own): 4096 leaves room for
# four panels side by side (a 20000-pixel panel failed inside OpenGL, issue 35).
MAX_PANEL_PIXELS = 4096
FPS_RANGE = (0.1, 240.0)  # a frame every 10 s to a 240 Hz screen; ffmpeg and GIF take both
_GIF_DEFAULT_FPS = 20.0  # GIF frame delays are in 10 ms steps; 60 fps GIFs play slowly


def image_format(path: str | os.PathLike) -> str:
    """The entry of ``IMAGE_FORMATS`` that ``path``'s suffix names.

    Raises:
        StarInputError: for any other suffix.
    """
    suffix = Path(path).suffix.lower().lstrip(".")
    if suffix not in IMAGE_FORMATS:
        expected = ", ".join(f".{fmt}" for fmt in IMAGE_FORMATS)
        raise StarInputError(path, f"unsupported output type; expected one of {expected}")
    return suffix


def check_panel_size(fmt: str, panel_size: tuple[int, int]) -> None:
    """Raise StarError unless (width, height) is from 16x16 to ``MAX_PANEL_PIXELS`` a side,
    and even for H.264 MP4."""
    width, height = panel_size
    low, high = 16, MAX_PANEL_PIXELS
    if not (low <= width <= high and low <= height <= high):
        raise StarError(f"--size {width}x{height}: each side must be from {low} to {high} pixels")
    if fmt == "mp4" and (width % 2 or height % 2):
        raise StarError(f"--size {width}x{height}: an MP4 needs an even width and height")


def check_fps(fps: float) -> None:
    """Raise StarError unless ``fps`` is a finite rate in ``FPS_RANGE``."""
    low, high = FPS_RANGE
    if not (math.isfinite(fps) and low <= fps <= high):
        raise StarError(f"--fps {fps:g}: expected a frame rate from {low:g} to {high:g}")


def parse_frames(spec: str, num_frames: int) -> list[int]:
    """Frame indices from "60", "0,30,60" or Python slices "0:120", "::2" (negatives count
    from the end).

    Raises:
        StarError: for a malformed spec, a frame outside 0..num_frames − 1 or no frame.
    """
    frames: list[int] = []
    for item in spec.split(","):
        try:
            if ":" in item:
                parts = [int(p) if p.strip() else None for p in item.split(":")]
                if len(parts) > 3:
                    raise ValueError(item)
                frames += range(num_frames)[slice(*parts)]
            else:
                frame = int(item)
                if not -num_frames <= frame < num_frames:
                    raise StarError(
                        f"--frames: frame {frame} is outside the clip's 0..{num_frames - 1}"
                    )
                frames.append(frame % num_frames)
        except ValueError as err:
            raise StarError(f"--frames {spec!r}: expected N, N,M,... or START:STOP[:STEP]") from err
    if not frames:
        raise StarError(f"--frames {spec!r} selects no frame of the clip's {num_frames}")
    return frames


def default_fps(fmt: str, clip_fps: float) -> float:
    """The playback rate of a video without ``--fps``: the clip's for MP4, 20 for GIF."""
    return _GIF_DEFAULT_FPS if fmt == "gif" else clip_fps


def video_frames(frames: Sequence[int], clip_fps: float, fps: float) -> list[int]:
    """Every (clip_fps / fps)-th of ``frames``, so a video at ``fps`` plays in real time.

    At ``fps`` >= ``clip_fps`` every frame is kept (the video then plays faster).
    """
    if fps <= 0:
        raise StarError(f"--fps must be > 0, got {fps:g}")
    step = max(clip_fps / fps, 1.0)
    return [frames[round(k * step)] for k in range(int((len(frames) - 1) / step) + 1)]


def _write_mp4(
    images: Iterator[np.ndarray], size: tuple[int, int], stream: BinaryIO, fps: float
) -> None:
    """Stream (H, W, 3) images into ffmpeg (a temporary file), then copy it to ``stream``."""
    try:
        import imageio_ffmpeg
    except ImportError as err:
        raise StarDependencyError("imageio-ffmpeg", "render") from err
    width, height = size
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "video.mp4"
        writer = imageio_ffmpeg.write_frames(
            str(path), (width, height), fps=fps, codec="libx264", macro_block_size=1,
            quality=None, output_params=["-crf", "20", "-preset", "veryfast"],
        )  # fmt: skip
        writer.send(None)  # start ffmpeg
        for image in images:
            writer.send(np.ascontiguousarray(image))
        writer.close()
        with path.open("rb") as video:
            shutil.copyfileobj(video, stream)


def render_file(
    panels: Sequence[Panel],
    path: str | os.PathLike,
    *,
    fps: float | None = None,
    panel_size: tuple[int, int] = (640, 360),
    camera: CameraMode = "front",
    progress: bool = False,
) -> Path:
    """Draw every frame the panels hold and write them to ``path`` (the suffix picks the format).

    Args:
        panels: side-by-side panels, all holding the same frames (``Panel.frame_idx``); pose
            only the frames wanted (``video_frames``, ``parse_frames``).
        path: ``.mp4``, ``.gif`` or ``.png`` (a PNG of several frames is a contact sheet,
            one row per frame).
        fps: playback rate of a video; None: the clip's for MP4, 20 for GIF.
        panel_size: (width, height) pixels of each panel; even, for H.264.
        camera: "front", "side" or "orbit" (``raster.Camera``).
        progress: a tqdm bar on stderr (when it is a terminal).
    Returns:
        ``path`` as a ``Path``.
    Raises:
        StarInputError: for an unsupported suffix or a folder that cannot be written.
        StarError: for an odd MP4 size or no OpenGL context.
        StarDependencyError: without moderngl or imageio-ffmpeg (the ``render`` extra).
    """
    path = Path(path)
    fmt = image_format(path)
    check_panel_size(fmt, panel_size)
    width, height = panel_size
    if fps is None:
        fps = default_fps(fmt, panels[0].motion.fps)
    renderer = PanelRenderer(panels, Camera.framing(panels, camera, width / height), panel_size)
    bar = tqdm(range(renderer.num_frames), desc="render", unit="frame",
               disable=None if progress else True)  # fmt: skip
    images = (renderer.draw(frame) for frame in bar)  # drawn while the file is written
    try:
        with atomic_write(path, "wb") as stream:
            if fmt == "mp4":
                _write_mp4(images, (width * len(panels), height), stream, fps)
            elif fmt == "gif":
                pictures = [Image.fromarray(image) for image in images]
                pictures[0].save(stream, format="GIF", save_all=True, append_images=pictures[1:],
                                 duration=round(1000 / fps), loop=0)  # fmt: skip
            else:
                Image.fromarray(np.concatenate(list(images), axis=0)).save(stream, format="PNG")
    except OSError as err:
        raise StarInputError(path, f"cannot write: {err.strerror or err}") from err
    finally:
        bar.close()
        renderer.close()
    return path
