"""Feet of a clip in the world: the source's contacts and the target's foot metrics.

The bridge from motions and characters to ``metrics.contacts`` and ``metrics.feet``: world
joint positions by FK, foot vertices by linear blend skinning on the character's own bind
skeleton (so the foot mesh follows its ankle whatever skeleton drives it), the floor at
y = 0 of the clip's world (the source's floor, where ``retarget`` puts its result).
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass

import torch
from torch import Tensor

from .. import rig
from ..core import CANONICAL_JOINTS, Character, Motion
from ..geometry import motion_fk, skin
from ..metrics import FootContacts, floor_float, floor_penetration, foot_contacts, foot_skate

__all__ = [
    "ANKLES",
    "TOES",
    "FootGeometry",
    "FootReport",
    "foot_report",
    "motion_contacts",
    "motion_foot_report",
    "positions_contacts",
]

# Per foot (left, right): the ankle ("heel") and toe joints, and the leg above them.
ANKLES = (CANONICAL_JOINTS.index("LeftFoot"), CANONICAL_JOINTS.index("RightFoot"))
TOES = (CANONICAL_JOINTS.index("LeftToeBase"), CANONICAL_JOINTS.index("RightToeBase"))
_SKATE_JOINTS = [*ANKLES, *TOES]  # the order of FootContacts' (heel, toe) columns
CHUNK_FRAMES = 512  # frames posed and skinned at once: memory does not grow with a clip


def _world_positions(motion: Motion) -> Iterator[tuple[Tensor, Tensor]]:
    """``motion_fk`` of ``CHUNK_FRAMES`` frames at a time (each frame is posed on its own)."""
    for start in range(0, motion.num_frames, CHUNK_FRAMES):
        yield motion_fk(motion.slice(start, min(start + CHUNK_FRAMES, motion.num_frames)))


def positions_contacts(positions_cm: Tensor, fps: float, size_cm: float) -> FootContacts:
    """Foot contacts from (T, 22, 3) world joint positions, cm; ``size_cm`` the clip's h."""
    return foot_contacts(positions_cm[:, list(ANKLES)], positions_cm[:, list(TOES)], fps, size_cm)


def motion_contacts(motion: Motion) -> FootContacts:
    """The foot contacts of a clip (any rig that folds onto the canonical 22 joints).

    Thresholds scale with the clip's Decision 2 height (``metrics.contacts``).

    Raises:
        StarInputError: if the rig lacks a canonical joint.
    """
    motion = rig.to_canonical(motion, motion.name or "<motion>")
    positions = torch.cat([p for _, p in _world_positions(motion)])
    return positions_contacts(positions, motion.fps, motion.skeleton.height_cm)


@dataclass(frozen=True, eq=False)
class FootGeometry:
    """The foot vertices of a character, per foot, ready to skin (float64 tensors).

    Attributes:
        vertices: per foot (left, right), (V_f, 3) bind-pose vertices whose part is that
            foot's ankle or toe joint, cm.
        weights: per foot, (V_f, 22) their skinning weights.
        bind_positions: (22, 3) the character's bind joint positions, cm.
    """

    vertices: tuple[Tensor, Tensor]
    weights: tuple[Tensor, Tensor]
    bind_positions: Tensor

    @classmethod
    def of(cls, character: Character) -> FootGeometry:
        """The foot geometry of a canonical character; a foot without vertices has none."""
        parts = [character.part_vertex_idx((a, t)) for a, t in zip(ANKLES, TOES, strict=True)]
        return cls(
            tuple(torch.tensor(character.rest_vertices_cm[idx]) for idx in parts),
            tuple(torch.tensor(character.skinning_weights[idx]) for idx in parts),
            torch.tensor(character.skeleton.rest_positions_cm),
        )

    def lowest_y(
        self, global_rotations: Tensor, positions: Tensor, chunk_frames: int = CHUNK_FRAMES
    ) -> Tensor:
        """(T, 2) height of each foot's lowest vertex, cm (+inf for a foot without vertices).

        Args:
            global_rotations: (T, 22, 4) posed world joint rotations.
            positions: (T, 22, 3) posed world joint positions, cm.
            chunk_frames: frames skinned at once, so that memory does not grow with T.
        """
        lowest = []
        for vertices, weights in zip(self.vertices, self.weights, strict=True):
            if len(vertices) == 0:
                lowest.append(positions.new_full(positions.shape[:1], math.inf))
                continue
            chunks = []
            for start in range(0, len(positions), chunk_frames):
                frames = slice(start, start + chunk_frames)
                posed, _ = skin(
                    vertices.to(positions.dtype),
                    weights.to(positions.dtype),
                    self.bind_positions.to(positions.dtype),
                    global_rotations[frames],
                    positions[frames],
                )
                chunks.append(posed[..., 1].amin(dim=-1))
            lowest.append(torch.cat(chunks))
        return torch.stack(lowest, dim=-1)


@dataclass(frozen=True)
class FootReport:
    """Foot metrics of one clip (``metrics.feet``); NaN where undefined (no contact).

    Attributes:
        skate_cm_s: mean horizontal speed of the joints the source has in contact, cm/s.
        floor_pen_cm: mean depth of the lowest foot vertex below the floor, cm.
        floor_pen_max_cm: its maximum, cm.
        floor_float_cm: mean height of a contact foot's lowest vertex above the floor, cm.
        contact_frames: frames in which the source has at least one foot in contact.
    """

    skate_cm_s: float
    floor_pen_cm: float
    floor_pen_max_cm: float
    floor_float_cm: float
    contact_frames: int

    def summary(self) -> str:
        """One line for the command line: skate, floor penetration mean/max, float."""

        def text(value: float, unit: str) -> str:
            return "-" if math.isnan(value) else f"{value:.1f} {unit}"

        return (
            f"foot skate {text(self.skate_cm_s, 'cm/s')}, floor penetration"
            f" {text(self.floor_pen_cm, 'cm')} mean / {text(self.floor_pen_max_cm, 'cm')} max,"
            f" float {text(self.floor_float_cm, 'cm')}"
        )


def foot_report(
    global_rotations: Tensor,
    positions: Tensor,
    geometry: FootGeometry,
    contacts: FootContacts,
    fps: float,
) -> FootReport:
    """The foot metrics of a posed clip against the source's contacts; floor at y = 0.

    Args:
        global_rotations: (T, 22, 4) world joint rotations of the result.
        positions: (T, 22, 3) world joint positions, cm.
        geometry: the result character's ``FootGeometry``.
        contacts: the source's contacts, T frames.
        fps: frames per second.
    """
    lowest = geometry.lowest_y(global_rotations, positions)  # (T, 2)
    return _foot_report(lowest, positions[:, _SKATE_JOINTS], contacts, fps)


def _foot_report(lowest: Tensor, feet: Tensor, contacts: FootContacts, fps: float) -> FootReport:
    """``foot_report`` from each foot's lowest vertex (T, 2) and the ankle and toe joints'
    positions (T, 4, 3), cm."""
    held = torch.cat((contacts.heel, contacts.toe), dim=1)  # (T, 4), the order of joints
    pen_mean, pen_max = floor_penetration(lowest.amin(dim=1))
    return FootReport(
        skate_cm_s=float(foot_skate(feet, held, fps)),
        floor_pen_cm=float(pen_mean),
        floor_pen_max_cm=float(pen_max),
        floor_float_cm=float(floor_float(lowest, contacts.foot)),
        contact_frames=int(contacts.foot.any(dim=1).sum()),
    )


def motion_foot_report(motion: Motion, character: Character, contacts: FootContacts) -> FootReport:
    """``foot_report`` of a clip on a character's canonical skeleton (``retarget``'s result),
    posed ``CHUNK_FRAMES`` frames at a time."""
    geometry = FootGeometry.of(character)
    lowest, feet = [], []
    for global_rotations, positions in _world_positions(motion):
        lowest.append(geometry.lowest_y(global_rotations, positions))
        feet.append(positions[:, _SKATE_JOINTS])
    return _foot_report(torch.cat(lowest), torch.cat(feet), contacts, motion.fps)
