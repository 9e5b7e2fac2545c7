"""Self-contacts on a ``Character``: its part surfaces posed by a clip, and a proxy body for a
source without a mesh.

``ContactBody`` holds, for each pair of ``metrics.CONTACT_PAIRS``, the vertices of its two part
groups (argmax part, Decision 4), thinned to one vertex per cell of ``CELL_FRACTION`` x h in
the bind pose so that a 25k-vertex mesh and a 2k-vertex one cost alike; only those vertices are
skinned. The mesh is posed as the Pen metric poses it (``data.scoring.PenetrationScorer``):
float64 FK on the LBS skeleton given per call, root zeroed (a rigid move changes no contact).

``proxy_character`` builds the procedural humanoid (``data.humanoid``) with a skeleton's
proportions, for a source that has only bones (CMU, Bandai): its contacts are those of an
average body of that build (docs/contacts.md measures how well they agree with a real mesh).
"""

from __future__ import annotations

import numpy as np
import torch
from torch import Tensor

from ..core import CANONICAL_PARENTS, Character, Motion, Skeleton
from ..geometry import forward_kinematics, skin
from ..geometry.nearest import nearest_neighbor
from ..metrics.self_contacts import (
    CONTACT_FRACTION,
    CONTACT_PAIRS,
    PairSurfaces,
    SelfContactScore,
    pair_distances,
)
from ..metrics.self_contacts import score_self_contacts as _score
from .humanoid import HumanoidBuild, make_humanoid

__all__ = [
    "CELL_FRACTION",
    "COARSE_CELL_FRACTION",
    "ContactBody",
    "ContactBodies",
    "motion_self_contacts",
    "proxy_character",
    "score_motion_self_contacts",
]

# Of the character's size: 1.5 cm cells for h = 146 cm, so a thinned surface is within about
# 1.3 cm (the cell's half diagonal) of every vertex it drops, under half CONTACT_FRACTION.
CELL_FRACTION = 0.01
# Coarse cells for the first pass (4.4 cm for h = 146 cm): a pair is refined on the fine cells
# only in the frames where its coarse distance, less the slack, is within the threshold.
COARSE_CELL_FRACTION = 0.03
# The slack is the bind pose's spread times this: skinning stretches the surface near joints.
_SLACK_MARGIN = 1.5

# ``HumanoidBuild``'s fixed proportions (data.humanoid): its Head joint sits at 0.88 of stature
# (1 - 2 x 0.06 head radius) and its ankles at 0.045, so head to ankle is 0.835 of stature.
_HEAD_TO_ANKLE = 0.835
_ANKLE_HEIGHT = 0.045


def _thin(rest_cm: np.ndarray, idx: np.ndarray, cell_cm: float) -> np.ndarray:
    """The first vertex of ``idx`` in each cubic cell of ``cell_cm``, ascending."""
    cells = np.floor(rest_cm[idx] / cell_cm).astype(np.int64)
    _, first = np.unique(cells, axis=0, return_index=True)
    return np.sort(idx[first])


def _spread_cm(rest_cm: np.ndarray, fine: np.ndarray, coarse: np.ndarray) -> float:
    """Largest bind-pose distance from a vertex of ``fine`` to its nearest one of ``coarse``."""
    _, sq_dist = nearest_neighbor(
        torch.from_numpy(rest_cm[fine]), torch.from_numpy(rest_cm[coarse])
    )
    return float(sq_dist.max().sqrt())


class ContactBody:
    """The contact surfaces of one canonical character, ready to pose.

    Args:
        character: a canonical skinned character.
    Raises:
        ValueError: if the character is not on the canonical 22 joints.
    """

    def __init__(self, character: Character) -> None:
        if not character.skeleton.is_canonical:
            raise ValueError("contact parts are defined on the canonical 22-joint skeleton")
        self.character = character
        fine_cell = CELL_FRACTION * character.height_cm
        coarse_cell = COARSE_CELL_FRACTION * character.height_cm
        rest = character.rest_vertices_cm
        sets: list[tuple[np.ndarray, ...] | None] = []
        slacks: list[float] = []
        for pair in CONTACT_PAIRS:
            a = character.part_vertex_idx(pair.parts_a)
            b = character.part_vertex_idx(pair.parts_b)
            if not (a.size and b.size):
                sets.append(None)
                slacks.append(0.0)
                continue
            fine_a, fine_b = _thin(rest, a, fine_cell), _thin(rest, b, fine_cell)
            coarse_a, coarse_b = _thin(rest, fine_a, coarse_cell), _thin(rest, fine_b, coarse_cell)
            sets.append((fine_a, fine_b, coarse_a, coarse_b))
            spread = _spread_cm(rest, fine_a, coarse_a) + _spread_cm(rest, fine_b, coarse_b)
            slacks.append(_SLACK_MARGIN * spread)
        used = np.unique(
            np.concatenate([np.zeros(0, np.int64)] + [np.concatenate(s) for s in sets if s])
        )
        position = np.full(character.num_vertices, -1, dtype=np.int64)
        position[used] = np.arange(used.size)
        self.surfaces = [
            None
            if s is None
            else PairSurfaces(*(torch.from_numpy(position[idx]) for idx in s), slack)
            for s, slack in zip(sets, slacks, strict=True)
        ]
        hips = character.skeleton.offsets_cm[0]
        self.rest_vertices = torch.tensor(rest[used] - hips, dtype=torch.float64)
        self.weights = torch.tensor(character.skinning_weights[used], dtype=torch.float64)

    @property
    def measurable(self) -> tuple[bool, ...]:
        """Per pair of ``CONTACT_PAIRS``: both part groups have vertices."""
        return tuple(s is not None for s in self.surfaces)

    def distances(self, rotations: Tensor, offsets: Tensor, size_cm: float | None = None) -> Tensor:
        """(T, P) float64 closest distance of each pair's two surfaces, cm (NaN: not measurable).

        Exact on the thinned surfaces up to the contact threshold of ``size_cm``; farther,
        within each pair's slack above the exact value (``metrics.pair_distances``).

        Args:
            rotations: (T, 22, 4) local rotations.
            offsets: (22, 3) LBS skeleton offsets, cm; the root row is ignored.
            size_cm: the size the contacts will be judged at; default h of ``offsets``.
        """
        lbs = offsets.detach().to(torch.float64).clone()
        lbs[0] = 0.0
        skeleton = Skeleton.canonical(lbs.numpy())
        size_cm = skeleton.height_cm if size_cm is None else size_cm
        bind = torch.tensor(skeleton.rest_positions_cm)
        global_rotations, positions = forward_kinematics(
            rotations.detach().to(torch.float64), lbs, CANONICAL_PARENTS
        )
        vertices, _ = skin(self.rest_vertices, self.weights, bind, global_rotations, positions)
        return pair_distances(vertices, self.surfaces, CONTACT_FRACTION * size_cm)


class ContactBodies:
    """A ``ContactBody`` per character, built on first use: a runner's own cache (STYLE §8)."""

    def __init__(self) -> None:
        # Keyed by identity; each body holds its character, so an id is never reused here.
        self._bodies: dict[int, ContactBody] = {}

    def __call__(self, character: Character) -> ContactBody:
        if id(character) not in self._bodies:
            self._bodies[id(character)] = ContactBody(character)
        return self._bodies[id(character)]


def proxy_character(skeleton: Skeleton, name: str = "proxy") -> Character:
    """The procedural humanoid with a canonical skeleton's proportions, average girth.

    Stature comes from the head-to-ankle height, leg and arm from the UpLeg-to-ankle and
    Arm-to-hand lengths, shoulder and hip widths from the Arm and UpLeg joints' spans; the
    proxy has its own bind skeleton, with those lengths, on which it is posed.

    Args:
        skeleton: a canonical 22-joint skeleton in T-pose.
        name: the proxy's name.
    Raises:
        ValueError: if the skeleton is not canonical or its proportions leave no torso.
    """
    if not skeleton.is_canonical:
        raise ValueError("a proxy body needs a canonical 22-joint skeleton")
    p = skeleton.rest_positions_cm
    ankle_y = 0.5 * (p[8, 1] + p[12, 1])
    stature = (p[5, 1] - ankle_y) / _HEAD_TO_ANKLE
    if not stature > 0:
        raise ValueError("the skeleton's head is not above its ankles")
    leg = 0.5 * (p[6, 1] + p[10, 1]) - ankle_y
    arm = 0.5 * (np.linalg.norm(p[17] - p[15]) + np.linalg.norm(p[21] - p[19]))
    build = HumanoidBuild(
        name,
        stature_cm=float(stature),
        leg=float(leg / stature),
        arm=float(arm / stature),
        shoulder_width=float(abs(p[15, 0] - p[19, 0]) / stature),
        hip_width=float(abs(p[6, 0] - p[10, 0]) / stature),
    )
    return make_humanoid(build)


def motion_self_contacts(motion: Motion, character: Character | None = None) -> Tensor:
    """(T, P) pair distances of a canonical clip on its character, or on a proxy without one.

    Args:
        motion: a canonical clip.
        character: its skinned character, or None for ``proxy_character(motion.skeleton)``,
            posed on the proxy's own bind skeleton.
    """
    if character is None:
        character = proxy_character(motion.skeleton)
        offsets = character.skeleton.offsets_cm
    else:
        offsets = motion.skeleton.offsets_cm
    body = ContactBody(character)
    rotations = torch.tensor(motion.rotations)
    return body.distances(rotations, torch.tensor(offsets), motion.skeleton.height_cm)


def score_motion_self_contacts(
    source: Motion,
    result: Motion,
    target: Character,
    source_character: Character | None = None,
) -> SelfContactScore:
    """Self-contacts of a retargeted clip against its source's (``--metrics``).

    Args:
        source: the canonical source clip.
        result: the retargeted clip on ``target.skeleton``, same frames.
        target: the target character.
        source_character: the source's mesh, or None for a proxy body.
    """
    return _score(
        motion_self_contacts(source, source_character),
        motion_self_contacts(result, target),
        source.skeleton.height_cm,
        result.skeleton.height_cm,
    )
