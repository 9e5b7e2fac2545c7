"""Offscreen rasterisation of panels side by side: moderngl on a headless EGL context.

No display is needed: EGL gives an OpenGL 3.3+ context on the CPU through Mesa's llvmpipe
(or on a GPU where there is one). Every panel is drawn with the same camera (orientation,
distance, height; it follows each panel's hips on the floor), a floor grid at y = 0 and flat
lighting: each face shaded by the angle between its normal and the view direction, so the
shape reads without a light rig. Penetrating vertices (``Panel.penetrating``) are red, and
also where the body hides them (a hand inside the belly is what penetration looks like): a
second pass draws the red faces without the depth test, at 70 % opacity. The source's
self-contacts (``Panel.contacts``) colour the skin around them: green where the panel keeps
the contact, orange where it loses it.
Labels are drawn on the read-back image by Pillow. Coordinates: cm, Y up, characters face
+Z, so the "front" camera stands on +Z looking towards −Z.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Literal

import numpy as np
from PIL import Image, ImageDraw, ImageFont

from ..errors import StarDependencyError, StarError
from .scene import Panel

if TYPE_CHECKING:
    import moderngl

__all__ = [
    "BASE_RGB",
    "KEPT_CONTACT_RGB",
    "LOST_CONTACT_RGB",
    "CAMERAS",
    "PENETRATION_RGB",
    "Camera",
    "PanelRenderer",
    "gl_unavailable",
    "is_contact_colour",
    "is_red",
]

CAMERAS = ("front", "side", "orbit")
CameraMode = Literal["front", "side", "orbit"]
BASE_RGB = (0.70, 0.73, 0.78)  # the skin: a light blue-grey
PENETRATION_RGB = (0.90, 0.08, 0.08)
# The source's self-contacts (``Panel.contacts``): kept green, lost orange, neither red.
KEPT_CONTACT_RGB = (0.16, 0.66, 0.27)
LOST_CONTACT_RGB = (0.98, 0.56, 0.05)
_BACKGROUND_RGB = (0.96, 0.96, 0.96)
_GRID_RGB = (0.62, 0.62, 0.62)
_GRID_STEP_CM = 50.0
_ORBIT_PERIOD_S = 8.0  # one turn around the character
_FOV_Y_DEG = 30.0
_XRAY_OPACITY = 0.7

_MESH_VERTEX = """
#version 330
uniform mat4 view_proj;
in vec3 in_position;
in float in_red;
in float in_mark;
out vec3 v_world;
out float v_red;
flat out float v_mark;
void main() {
    v_world = in_position;
    v_red = in_red;
    v_mark = in_mark;
    gl_Position = view_proj * vec4(in_position, 1.0);
}
"""
_MESH_FRAGMENT = """
#version 330
uniform vec3 eye;
uniform vec3 base_rgb;
uniform vec3 red_rgb;
uniform vec3 kept_rgb;
uniform vec3 lost_rgb;
uniform float xray;
in vec3 v_world;
in float v_red;
flat in float v_mark;
out vec4 colour;
void main() {
    // Flat lighting: the face normal from screen-space derivatives, lit from the eye.
    vec3 normal = normalize(cross(dFdx(v_world), dFdy(v_world)));
    float shade = 0.45 + 0.55 * abs(dot(normal, normalize(eye - v_world)));
    // Second pass (xray > 0): only the red, drawn over whatever hides it.
    if (xray > 0.0 && v_red < 0.5) discard;
    // A contact mark (data.self_contacts: 1 kept, 2 lost) colours the skin; red goes over it.
    vec3 skin = v_mark > 1.5 ? lost_rgb : (v_mark > 0.5 ? kept_rgb : base_rgb);
    colour = vec4(mix(skin, red_rgb, v_red) * shade, xray > 0.0 ? xray : 1.0);
}
"""
_LINE_VERTEX = """
#version 330
uniform mat4 view_proj;
in vec3 in_position;
void main() { gl_Position = view_proj * vec4(in_position, 1.0); }
"""
_LINE_FRAGMENT = """
#version 330
uniform vec3 rgb;
out vec4 colour;
void main() { colour = vec4(rgb, 1.0); }
"""


def is_red(image: np.ndarray) -> np.ndarray:
    """(H, W) bool: pixels of an (H, W, 3) uint8 image drawn in the penetration colour.

    Shading scales the colour by 0.45-1, so red stays at least twice green and blue, which
    neither the grey skin, the grid, the background nor the black labels reach.
    """
    rgb = image.astype(np.int32)
    r, g, b = rgb[..., 0], rgb[..., 1], rgb[..., 2]
    return (r > 80) & (r > 2 * g) & (r > 2 * b)


def is_contact_colour(image: np.ndarray, kind: str) -> np.ndarray:
    """(H, W) bool: pixels of an (H, W, 3) uint8 image drawn in a contact mark's colour,
    ``kind`` "kept" (green: green at least 1.8 x red and blue) or "lost" (orange: red over
    80, green 0.4-0.75 x red, blue under a quarter of red), at any shade."""
    rgb = image.astype(np.int32)
    r, g, b = rgb[..., 0], rgb[..., 1], rgb[..., 2]
    if kind == "kept":
        return (g > 60) & (10 * g > 18 * r) & (10 * g > 18 * b)
    if kind == "lost":
        return (r > 80) & (5 * g > 2 * r) & (4 * g < 3 * r) & (4 * b < r)
    raise ValueError(f"kind must be 'kept' or 'lost', got {kind!r}")


def _look_at(eye: np.ndarray, target: np.ndarray) -> np.ndarray:
    forward = target - eye
    forward /= np.linalg.norm(forward)
    right = np.cross(forward, (0.0, 1.0, 0.0))
    right /= np.linalg.norm(right)
    up = np.cross(right, forward)
    view = np.eye(4)
    view[0, :3], view[1, :3], view[2, :3] = right, up, -forward
    view[:3, 3] = -view[:3, :3] @ eye
    return view


def _perspective(aspect: float, near: float, far: float) -> np.ndarray:
    f = 1.0 / math.tan(math.radians(_FOV_Y_DEG) / 2)
    proj = np.zeros((4, 4))
    proj[0, 0], proj[1, 1] = f / aspect, f
    proj[2, 2], proj[2, 3] = (far + near) / (near - far), 2 * far * near / (near - far)
    proj[3, 2] = -1.0
    return proj


@dataclass(frozen=True)
class Camera:
    """One camera for every panel: a view direction, a distance and a height.

    Attributes:
        mode: "front" (from +Z), "side" (from +X) or "orbit" (around +Y, one turn per 8 s,
            starting at front).
        distance_cm: from the look-at point.
        target_height_cm: height of the look-at point above the floor.
        aspect: panel width / height.
    """

    mode: CameraMode
    distance_cm: float
    target_height_cm: float
    aspect: float

    @classmethod
    def framing(cls, panels: Sequence[Panel], mode: CameraMode, aspect: float) -> Camera:
        """The camera that fits every panel's character, in every frame, in its panel."""
        if mode not in CAMERAS:
            raise StarError(f"--camera must be one of {', '.join(CAMERAS)}, got {mode!r}")
        half_height, half_width = 1.0, 1.0
        for panel in panels:
            local = panel.vertices_cm - panel.joints_cm[:, :1]  # (T, V, 3) about the hips
            top, bottom = float(panel.vertices_cm[..., 1].max()), 0.0
            half_height = max(half_height, (top - bottom) / 2)
            half_width = max(half_width, float(np.abs(local[..., [0, 2]]).max()))
        tan_half = math.tan(math.radians(_FOV_Y_DEG) / 2)
        fit_cm = max(half_height, half_width / aspect)
        return cls(mode, 1.1 * fit_cm / tan_half + half_width, half_height, aspect)

    def eye_and_target(self, hips_cm: np.ndarray, time_s: float) -> tuple[np.ndarray, np.ndarray]:
        """Eye and look-at point (3,) cm for a panel whose hips are at ``hips_cm`` (3,)."""
        azimuth = {"front": 0.0, "side": math.pi / 2}.get(
            self.mode, 2 * math.pi * time_s / _ORBIT_PERIOD_S
        )
        target = np.array([hips_cm[0], self.target_height_cm, hips_cm[2]])
        direction = np.array([math.sin(azimuth), 0.2, math.cos(azimuth)])
        return target + self.distance_cm * direction / np.linalg.norm(direction), target

    def view_proj(self, eye: np.ndarray, target: np.ndarray) -> np.ndarray:
        """(4, 4) float32 projection @ view, column-major bytes ready for GL (transposed)."""
        far = 4 * self.distance_cm
        matrix = _perspective(self.aspect, self.distance_cm / 50, far) @ _look_at(eye, target)
        return matrix.T.astype(np.float32)


def _grid(panels: Sequence[Panel]) -> np.ndarray:
    """(L·2, 3) float32 endpoints of floor lines every 50 cm under all panels' paths."""
    hips = np.concatenate([p.joints_cm[:, 0] for p in panels])
    reach = 300.0
    lo = np.floor((hips[:, [0, 2]].min(axis=0) - reach) / _GRID_STEP_CM) * _GRID_STEP_CM
    hi = np.ceil((hips[:, [0, 2]].max(axis=0) + reach) / _GRID_STEP_CM) * _GRID_STEP_CM
    lines = []
    for x in np.arange(lo[0], hi[0] + 1, _GRID_STEP_CM):
        lines += [(x, 0.0, lo[1]), (x, 0.0, hi[1])]
    for z in np.arange(lo[1], hi[1] + 1, _GRID_STEP_CM):
        lines += [(lo[0], 0.0, z), (hi[0], 0.0, z)]
    return np.asarray(lines, dtype=np.float32)


def gl_unavailable() -> str | None:
    """Why no headless OpenGL context can be made here, or None when one can."""
    try:
        _create_context().release()
    except StarError as err:
        return str(err)
    return None


def _create_context():  # -> moderngl.Context
    try:
        import moderngl
    except ImportError as err:
        raise StarDependencyError("moderngl", "render") from err
    try:
        return moderngl.create_standalone_context(backend="egl")
    # glcontext raises a bare Exception ("libEGL.so not loaded", "eglInitialize failed").
    except Exception as err:
        raise StarError(
            f"cannot create a headless OpenGL context (EGL): {err}; install Mesa's EGL"
            " (Debian: libegl1 libegl-mesa0 libgl1-mesa-dri)"
        ) from err


@dataclass(frozen=True, eq=False)
class _PanelBuffers:
    """One panel's GL objects: vertices and red flags rewritten each frame, the mesh drawn
    whole (its faces (F, 3) uint32, uploaded once) and the x-ray pass over the red faces."""

    faces: np.ndarray
    positions: moderngl.Buffer  # (V, 3) float32
    red: moderngl.Buffer  # (V,) float32, 1 = penetrating
    mark: moderngl.Buffer  # (V,) float32, the contact mark: 0, 1 kept, 2 lost
    red_faces: moderngl.Buffer  # (F, 3) uint32, the first R rows used
    mesh: moderngl.VertexArray  # every face
    red_mesh: moderngl.VertexArray  # the red faces


class PanelRenderer:
    """Draws panels side by side into an offscreen framebuffer, one frame at a time.

    Args:
        panels: the panels, left to right, all with the same number of frames.
        camera: the shared camera (``Camera.framing``).
        panel_size: (width, height) pixels of each panel.
        samples: multisample anti-aliasing samples (1: none).
    Raises:
        StarError: if no OpenGL context can be created, the panels disagree on T, or their
            frame is wider or taller than the context can draw.
        StarDependencyError: without moderngl (the ``render`` extra).
    """

    def __init__(
        self,
        panels: Sequence[Panel],
        camera: Camera,
        panel_size: tuple[int, int] = (640, 360),
        samples: int = 4,
    ) -> None:
        if len({p.num_frames for p in panels}) != 1:
            raise StarError("every panel must have the same number of frames")
        self.panels, self.camera, self.panel_size = list(panels), camera, panel_size
        width, height = panel_size
        self.ctx = _create_context()
        ctx = self.ctx
        size = (width * len(self.panels), height)
        if max(size) > (limit := ctx.info["GL_MAX_RENDERBUFFER_SIZE"]):
            raise StarError(
                f"{len(self.panels)} panels of {width}x{height} make a {size[0]}x{size[1]} frame;"
                f" this OpenGL draws at most {limit} pixels a side: give a smaller --size"
            )
        self._fbo = ctx.framebuffer(
            ctx.renderbuffer(size, samples=samples), ctx.depth_renderbuffer(size, samples=samples)
        )
        self._resolved = ctx.simple_framebuffer(size) if samples > 1 else self._fbo
        self._mesh = ctx.program(vertex_shader=_MESH_VERTEX, fragment_shader=_MESH_FRAGMENT)
        self._mesh["base_rgb"].value = BASE_RGB
        self._mesh["red_rgb"].value = PENETRATION_RGB
        self._mesh["kept_rgb"].value = KEPT_CONTACT_RGB
        self._mesh["lost_rgb"].value = LOST_CONTACT_RGB
        self._line = ctx.program(vertex_shader=_LINE_VERTEX, fragment_shader=_LINE_FRAGMENT)
        self._line["rgb"].value = _GRID_RGB
        self._grid = ctx.vertex_array(
            self._line, [(ctx.buffer(_grid(self.panels)), "3f", "in_position")]
        )
        self._buffers = []
        for panel in self.panels:
            faces = panel.character.faces.astype(np.uint32)
            positions = ctx.buffer(reserve=panel.vertices_cm[0].nbytes, dynamic=True)
            red = ctx.buffer(reserve=panel.character.num_vertices * 4, dynamic=True)
            mark = ctx.buffer(reserve=panel.character.num_vertices * 4, dynamic=True)
            red_faces = ctx.buffer(reserve=faces.nbytes, dynamic=True)
            content = [(positions, "3f", "in_position"), (red, "1f", "in_red"),
                       (mark, "1f", "in_mark")]  # fmt: skip
            self._buffers.append(
                _PanelBuffers(
                    faces,
                    positions,
                    red,
                    mark,
                    red_faces,
                    ctx.vertex_array(self._mesh, content, ctx.buffer(faces.tobytes())),
                    ctx.vertex_array(self._mesh, content, red_faces),
                )
            )
        self._pixels = bytearray(size[0] * size[1] * 3)  # the read-back, reused every frame
        self._font = ImageFont.load_default(max(12, height // 22))

    @property
    def num_frames(self) -> int:
        return self.panels[0].num_frames

    def draw(
        self, frame: int, show_penetration: bool = True, show_contacts: bool = True
    ) -> np.ndarray:
        """(H, W·P, 3) uint8 RGB image of one frame, labels included.

        Args:
            frame: index into the panels' frames (``Panel.frame_idx``), 0 <= frame < T.
            show_penetration: draw penetrating vertices red.
            show_contacts: draw the source's self-contacts kept green and lost orange.
        """
        import moderngl

        width, height = self.panel_size
        time_s = self.panels[0].frame_idx[frame] / self.panels[0].motion.fps
        self._fbo.use()
        self.ctx.enable(moderngl.DEPTH_TEST)
        self._fbo.clear(*_BACKGROUND_RGB, 1.0)
        for k, (panel, gpu) in enumerate(zip(self.panels, self._buffers, strict=True)):
            self.ctx.viewport = (k * width, 0, width, height)
            eye, target = self.camera.eye_and_target(panel.joints_cm[frame, 0], time_s)
            view_proj = self.camera.view_proj(eye, target).tobytes()
            self._line["view_proj"].write(view_proj)
            self._grid.render(moderngl.LINES)
            self._mesh["view_proj"].write(view_proj)
            self._mesh["eye"].value = tuple(eye)
            gpu.positions.write(panel.vertices_cm[frame])
            red = panel.penetrating[frame] & show_penetration
            gpu.red.write(red.astype(np.float32))
            gpu.mark.write((panel.contacts[frame] * show_contacts).astype(np.float32))
            self._mesh["xray"].value = 0.0
            gpu.mesh.render(moderngl.TRIANGLES)
            # The x-ray pass discards every fragment with v_red < 0.5, so a face with no red
            # vertex (v_red = 0 all over it) draws nothing: only the faces touching a red
            # vertex are sent, in mesh order, which draws the same pixels in a fraction of
            # the time (llvmpipe's cost here is per triangle, not per pixel).
            red_faces = gpu.faces[red[gpu.faces].any(axis=1)]
            if len(red_faces):
                gpu.red_faces.write(red_faces)
                self.ctx.disable(moderngl.DEPTH_TEST)
                self.ctx.enable(moderngl.BLEND)
                self._mesh["xray"].value = _XRAY_OPACITY
                gpu.red_mesh.render(moderngl.TRIANGLES, vertices=red_faces.size)
                self.ctx.disable(moderngl.BLEND)
                self.ctx.enable(moderngl.DEPTH_TEST)
        if self._resolved is not self._fbo:
            self.ctx.copy_framebuffer(self._resolved, self._fbo)
        self._resolved.read_into(self._pixels, components=3, alignment=1)
        image = np.frombuffer(self._pixels, dtype=np.uint8).reshape(height, -1, 3)[::-1].copy()
        self._label(image, frame)
        return image

    def _label(self, image: np.ndarray, frame: int) -> None:
        """Write each panel's label box into ``image`` (H, W·P, 3) uint8, in place.

        Each box is drawn on a white tile of its own size and copied in: the same pixels as
        drawing on the whole image, without converting the whole image to and from Pillow.
        """
        pad = max(4, self.panel_size[1] // 60)
        for k, panel in enumerate(self.panels):
            text = f"{panel.label}  Pen {100 * panel.pen[frame]:.1f} %"
            if k == 0:
                text = f"frame {panel.frame_idx[frame]}  {text}"
            _, _, right, bottom = self._font.getbbox(text)
            tile = Image.new("RGB", (right + 2 * pad + 1, bottom + 2 * pad + 1), (255, 255, 255))
            ImageDraw.Draw(tile).text((pad, pad), text, fill=(0, 0, 0), font=self._font)
            x = k * self.panel_size[0] + pad
            window = image[pad : pad + tile.height, x : x + tile.width]  # clipped at the edges
            window[:] = np.asarray(tile)[: window.shape[0], : window.shape[1]]

    def close(self) -> None:
        """Release the OpenGL context."""
        self.ctx.release()
