"""What is drawn: one ``Panel`` per character, its posed mesh and penetration per frame.

A panel is a character driven by a motion on its own bind skeleton: the source clip on the
source character, or a retargeted clip on the target (Copy and each method), or the
character and clip of a GLB already written. Vertices are posed as the benchmark poses them
for Pen (``data.PenetrationScorer.skin``: linear blend skinning with every weight, root at
the origin), then moved by the root's position. Which vertices are red is the Pen metric's
own test, ``metrics.penetration_mask`` (phi > 0 against the nearest reference, Decision 5);
a frame's Pen is the share of limb vertices marked, the rate ``star evaluate`` reports for
the same pose on the same skeleton. Beside them, where the source's body parts touch
(``metrics.self_contacts``), a patch on each of the two parts says whether the panel keeps
that contact or loses it (``data.self_contacts.contact_marks``).
"""

from __future__ import annotations

import dataclasses
import os
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from .. import io, rig
from ..core import Character, Motion
from ..data import PenetrationScorer
from ..data.self_contacts import ContactBodies, clip_self_contacts, contact_marks
from ..errors import StarError, StarInputError
from ..geometry.posing import motion_fk
from ..metrics import penetration_mask
from ..metrics.self_contacts import CONTACT_FRACTION
from ..retarget import retarget
from ..retarget.threads import one_torch_thread

__all__ = [
    "PANEL_BUDGET_BYTES",
    "SOURCE_LABEL",
    "Panel",
    "check_panel_memory",
    "glb_panel",
    "pose_panel",
    "retarget_panels",
]

SOURCE_LABEL = "Source"

# Frames skinned and tested at once: 64 frames of Ortiz (24,798 vertices) in float32 is
# 38 MB of vertices and normals.
_FRAMES_PER_CHUNK = 64

# A panel keeps every posed frame: per frame and vertex, float32 xyz, the penetration bool and
# the contact mark, 14 bytes. A 100k-frame clip on Ortiz needs 32 GiB of it (issue 35), so a
# panel is capped at PANEL_BUDGET_BYTES: three panels (source, Copy, a method) stay within 2 GB.
PANEL_BUDGET_BYTES = 512 << 20
_BYTES_PER_VERTEX_FRAME = 14


@dataclass(frozen=True, eq=False)
class Panel:
    """One character to draw, posed in some or all frames of its clip.

    Attributes:
        label: what the panel shows ("Source", or the method: "copy", "optimize", ...).
        character: the skinned character (its faces are drawn).
        motion: the whole clip driving it, on ``character.skeleton``.
        frame_idx: (T,) int64 the frames of ``motion`` posed here, in drawing order.
        vertices_cm: (T, V, 3) float32 world vertices, cm.
        joints_cm: (T, J, 3) float32 world joint positions, cm.
        penetrating: (T, V) bool, phi > 0 (Decision 5); False on vertices of no limb.
        pen: (T,) float64 per-frame penetration rate, a fraction of the limb vertices.
        contacts: (T, V) uint8 the source's self-contacts this panel keeps
            (``data.self_contacts.KEPT``) or loses (``LOST``) around each vertex, else 0.
    """

    label: str
    character: Character
    motion: Motion
    frame_idx: np.ndarray
    vertices_cm: np.ndarray
    joints_cm: np.ndarray
    penetrating: np.ndarray
    pen: np.ndarray
    contacts: np.ndarray

    @property
    def num_frames(self) -> int:
        return int(self.vertices_cm.shape[0])

    def at(self, frames: Sequence[int]) -> Panel:
        """The same panel holding only some of its frames (indices into ``frame_idx``)."""
        idx = np.asarray(frames, dtype=np.int64)
        return dataclasses.replace(
            self,
            frame_idx=self.frame_idx[idx],
            vertices_cm=self.vertices_cm[idx],
            joints_cm=self.joints_cm[idx],
            penetrating=self.penetrating[idx],
            pen=self.pen[idx],
            contacts=self.contacts[idx],
        )


def check_panel_memory(num_frames: int, character: Character) -> None:
    """Refuse, before any work, a panel whose posed frames would pass ``PANEL_BUDGET_BYTES``.

    Raises:
        StarError: naming the frames, the memory they need and the most that fit.
    """
    per_frame = _BYTES_PER_VERTEX_FRAME * character.num_vertices
    if num_frames * per_frame > PANEL_BUDGET_BYTES:
        raise StarError(
            f"{num_frames:,} frames of {character.name!r} ({character.num_vertices:,} vertices) "
            f"need {num_frames * per_frame / 2**30:.1f} GiB per panel; at most "
            f"{PANEL_BUDGET_BYTES // per_frame:,} frames fit in {PANEL_BUDGET_BYTES >> 20} MiB: "
            "choose a part with --frames"
        )


def _chunks(num_frames: int) -> Iterator[slice]:
    for start in range(0, num_frames, _FRAMES_PER_CHUNK):
        yield slice(start, min(start + _FRAMES_PER_CHUNK, num_frames))


def _frame_index(motion: Motion, frames: Sequence[int] | None) -> np.ndarray:
    """(T,) int64 the frames to pose, all when None; a StarError names the clip's range."""
    frame_idx = np.arange(motion.num_frames) if frames is None else np.asarray(frames, np.int64)
    if frame_idx.size and (frame_idx.min() < 0 or frame_idx.max() >= motion.num_frames):
        raise StarError(f"frames must be in 0..{motion.num_frames - 1} for clip {motion.name!r}")
    return frame_idx


def pose_panel(
    label: str,
    character: Character,
    motion: Motion,
    frames: Sequence[int] | None = None,
    progress: bool = False,
    source_touching: torch.Tensor | None = None,
    bodies: ContactBodies | None = None,
) -> Panel:
    """Skin ``character`` by ``motion`` and mark its penetrating vertices in each frame.

    Args:
        label: the panel's name.
        character: a canonical character (Pen's limbs are defined on the 22 joints).
        motion: a canonical clip; it is played on ``character.skeleton`` (the mesh's own
            bind skeleton), keeping its rotations and root positions.
        frames: the frames to pose (Pen costs about 20-250 ms a frame, so only those drawn
            are posed); None: all.
        progress: a tqdm bar on stderr (when it is a terminal).
        source_touching: optional (T_clip, P) bool, the source's self-contacts in every
            frame of the clip (``data.self_contacts.clip_self_contacts``), to mark where the
            panel keeps and loses them; None marks none.
        bodies: the contact surfaces' cache for those marks (``contact_marks``).
    Returns:
        The panel.
    Raises:
        StarError: if the character is not on the canonical skeleton, a frame is outside
            the clip, or the frames would not fit in memory (``check_panel_memory``).
    """
    if not character.skeleton.is_canonical:
        raise StarError(f"character {character.name!r} is not on the canonical 22-joint skeleton")
    motion = dataclasses.replace(motion, skeleton=character.skeleton)
    scorer = PenetrationScorer(character)  # the benchmark's skinning for Pen
    num_queries = sum(len(q) for q, _ in scorer.limb_groups)
    frame_idx = _frame_index(motion, frames)
    check_panel_memory(len(frame_idx), character)
    _, joints = motion_fk(motion, torch.float32)
    joints = joints[frame_idx]  # (T, J, 3) world
    clip = motion.to_tensors()
    rotations, offsets = clip.rotations[frame_idx], clip.offsets_cm  # (T, J, 4) local, (J, 3)
    num_frames = len(frame_idx)
    vertices = np.empty((num_frames, character.num_vertices, 3), dtype=np.float32)
    penetrating = np.empty((num_frames, character.num_vertices), dtype=bool)
    bar = tqdm(total=num_frames, desc=f"pose {label}", unit="frame",
               disable=None if progress else True)  # fmt: skip
    # The Pen test's time is pykdtree's (its own OpenMP threads, a second libgomp beside torch's);
    # torch's workers, spinning after each small op between the queries, took the cores from
    # them: 23-48 ms a frame for XBot's marking on one torch thread against 47-77 ms on two,
    # alternated in one process on the 2-core machine under load (render_speed.py's pose).
    with one_torch_thread():
        for frames in _chunks(num_frames):
            bar.update(frames.stop - frames.start)
            # Skinned about the root at the origin (as the metric is); then moved to the world.
            posed, normals = scorer.skin(rotations[frames], offsets)
            penetrating[frames] = penetration_mask(posed, normals, scorer.limb_groups).numpy()
            vertices[frames] = (posed + joints[frames, :1]).numpy()
    bar.close()
    counts = penetrating.sum(axis=1)
    marks = np.zeros(penetrating.shape, dtype=np.uint8)
    if source_touching is not None:
        marks = contact_marks(character, rotations, character.skeleton, vertices,
                              source_touching[torch.from_numpy(frame_idx)], bodies)  # fmt: skip
    return Panel(
        label=label,
        character=character,
        motion=motion,
        frame_idx=frame_idx,
        vertices_cm=vertices,
        joints_cm=joints.numpy(),
        penetrating=penetrating,
        pen=counts / max(num_queries, 1),
        contacts=marks,
    )


def retarget_panels(
    motion: Motion,
    source: Character,
    target: Character,
    methods: Sequence[str],
    checkpoint: str | os.PathLike | None = None,
    options: dict[str, object] | None = None,
    frames: Sequence[int] | None = None,
    progress: bool = False,
) -> list[Panel]:
    """The source on its own character, then one panel per method on the target.

    Args:
        motion: the source clip (canonical or a full rig, folded by ``retarget``).
        source: the source character.
        target: the target character.
        methods: registered method names, in panel order ("copy" is not added: name it).
        checkpoint, options: as ``retarget``; "copy" takes no options and gets none.
        frames, progress: as ``pose_panel`` (the methods see the whole clip).
    Returns:
        ``1 + len(methods)`` panels, all with the same frames.
    Raises:
        StarError: as ``retarget``.
    """
    motion = rig.to_canonical(motion, motion.name or "<motion>")
    # The source's contacts in the frames drawn only: a still of a long clip measures one.
    drawn = torch.from_numpy(_frame_index(motion, frames))
    distances = clip_self_contacts(torch.tensor(motion.rotations)[drawn], motion.skeleton, source)
    touching = torch.zeros((motion.num_frames, distances.shape[1]), dtype=torch.bool)
    touching[drawn] = distances <= CONTACT_FRACTION * motion.skeleton.height_cm
    bodies = ContactBodies()  # the target's contact surfaces, built once for every panel
    panels = [pose_panel(SOURCE_LABEL, source, motion, frames, progress, touching, bodies)]
    for method in methods:
        # --option is for the methods named with --method; the Copy baseline takes none.
        chosen = None if method == "copy" else options
        result = retarget(motion, source, target, method, checkpoint, chosen)
        panels.append(pose_panel(method, target, result, frames, progress, touching, bodies))
    return panels


def glb_panel(
    path: str | os.PathLike,
    frames: Sequence[int] | None = None,
    progress: bool = False,
    span: tuple[int, int] | None = None,
) -> Panel:
    """The character of a GLB (e.g. one ``star retarget -o out.glb`` wrote) played by its clip.

    The label is the file stem; ``frames`` and ``progress`` as ``pose_panel``; ``span``
    keeps the clip's frames [start, stop) only (``retarget.selection.frame_range``).

    Raises:
        StarInputError: if the file cannot be read, holds no clip, or its character is not
            on the canonical 22 joints.
    """
    path = Path(path)
    if path.suffix.lower() not in (".glb", ".gltf"):
        raise StarInputError(path, "expected a .glb or .gltf file with a character and a clip")
    character = io.load_character(path)
    if not character.skeleton.is_canonical:
        raise StarInputError(path, "the character is not on the canonical 22 joints")
    motion = io.load_motion(path)
    if span is not None:
        motion = motion.slice(*span)
    return pose_panel(path.stem, character, motion, frames, progress)
