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

from collections.abc import Sequence

import numpy as np
import torch
from torch import Tensor

from ..core import CANONICAL_PARENTS, Character, Motion, Skeleton
from ..geometry import forward_kinematics, skin
from ..geometry.nearest import nearest_neighbor
from ..losses.contact import contact_events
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
    "KEPT",
    "LOST",
    "MARK_FRACTION",
    "ContactBody",
    "ContactBodies",
    "clip_self_contacts",
    "contact_marks",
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

# Marks of ``contact_marks``: a source contact the clip keeps, and one it loses.
KEPT, LOST = 1, 2
# Of the character's size: the radius of a mark around the closest point of each surface,
# 6 cm for h = 146 cm, a palm-sized patch.
MARK_FRACTION = 0.04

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
        self.vertex_idx = torch.from_numpy(used)  # (V_c,) the posed vertices, in the mesh
        self.rest_vertices = torch.tensor(rest[used] - hips, dtype=torch.float64)
        self.weights = torch.tensor(character.skinning_weights[used], dtype=torch.float64)

    @property
    def measurable(self) -> tuple[bool, ...]:
        """Per pair of ``CONTACT_PAIRS``: both part groups have vertices."""
        return tuple(s is not None for s in self.surfaces)

    def distances(
        self,
        rotations: Tensor,
        offsets: Tensor,
        size_cm: float | None = None,
        pairs: Sequence[int] | None = None,
    ) -> Tensor:
        """(T, P) float64 closest distance of each pair's two surfaces, cm (NaN: not measurable).

        Exact on the thinned surfaces up to the contact threshold of ``size_cm``; farther,
        within each pair's slack above the exact value (``metrics.pair_distances``).

        Args:
            rotations: (T, 22, 4) local rotations.
            offsets: (22, 3) LBS skeleton offsets, cm; the root row is ignored.
            size_cm: the size the contacts will be judged at; default h of ``offsets``.
            pairs: only these indices of ``CONTACT_PAIRS`` (the others NaN); default all.
        """
        if size_cm is None:
            size_cm = Skeleton.canonical(offsets.detach().to(torch.float64).numpy()).height_cm
        surfaces = self.surfaces
        if pairs is not None:
            surfaces = [s if p in pairs else None for p, s in enumerate(surfaces)]
        vertices = self.pose(rotations.detach().to(torch.float64), offsets)
        return pair_distances(vertices, surfaces, CONTACT_FRACTION * size_cm)

    def pose(self, rotations: Tensor, offsets: Tensor, vertices: Tensor | None = None) -> Tensor:
        """(T, V_c, 3) the contact vertices posed by ``rotations``, in their dtype, with their
        gradient (the contact term of ``retarget.optimize``); V_c indexes ``surfaces``.

        Args:
            rotations: (T, 22, 4) local rotations.
            offsets: (22, 3) LBS skeleton offsets, cm; the root row is ignored.
            vertices: optional (U,) int64 of those vertices to pose alone: (T, U, 3).
        """
        dtype = rotations.dtype
        rest, weights = self.rest_vertices, self.weights
        if vertices is not None:
            rest, weights = rest[vertices], weights[vertices]
        lbs = offsets.detach().to(torch.float64).clone()
        lbs[0] = 0.0
        bind = torch.tensor(Skeleton.canonical(lbs.numpy()).rest_positions_cm, dtype=dtype)
        global_rotations, positions = forward_kinematics(
            rotations, lbs.to(dtype), CANONICAL_PARENTS
        )
        posed, _ = skin(rest.to(dtype), weights.to(dtype), bind, global_rotations, positions)
        return posed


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
    return clip_self_contacts(torch.tensor(motion.rotations), motion.skeleton, character)


def clip_self_contacts(
    rotations: Tensor,
    skeleton: Skeleton,
    character: Character | None = None,
    bodies: ContactBodies | None = None,
    pairs: Sequence[int] | None = None,
) -> Tensor:
    """(T, P) pair distances of local rotations on a clip's skeleton, judged at its size.

    Args:
        rotations: (T, 22, 4) local rotations of the clip.
        skeleton: the clip's canonical skeleton (its size sets the contact threshold).
        character: the skinned character posed on ``skeleton``, or None for
            ``proxy_character(skeleton)``, posed on its own bind skeleton.
        bodies: a cache of ``ContactBody`` to use for ``character``.
        pairs: only these indices of ``CONTACT_PAIRS`` (the others NaN); default all.
    """
    if character is None:
        character = proxy_character(skeleton)
        offsets = character.skeleton.offsets_cm
    else:
        offsets = skeleton.offsets_cm
    body = ContactBody(character) if bodies is None else bodies(character)
    return body.distances(rotations, torch.tensor(offsets), skeleton.height_cm, pairs)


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


def contact_marks(
    character: Character,
    rotations: Tensor,
    skeleton: Skeleton,
    vertices_cm: np.ndarray,
    source_touching: Tensor,
    bodies: ContactBodies | None = None,
) -> np.ndarray:
    """Where the source's self-contacts are kept and lost on a posed character, per vertex.

    For each frame and pair the source touches in (``source_touching``), the vertices of
    the pair's two part groups within ``MARK_FRACTION`` x h of the closest two vertices of
    the character's surfaces are marked ``KEPT`` if the character touches there too (the
    metric's test), else ``LOST``; a vertex in both kinds of mark is ``LOST``.

    Args:
        character: the canonical character posed by the clip.
        rotations: (T, 22, 4) its local rotations.
        skeleton: the clip's skeleton, posing the character and setting its size h.
        vertices_cm: (T, V, 3) the same frames' posed vertices (any root position), cm.
        source_touching: (T, P) bool, which ``CONTACT_PAIRS`` touch on the source.
        bodies: a cache of contact surfaces, for a caller that marks one character in
            several panels; None builds the character's here.
    Returns:
        (T, V) uint8: 0, ``KEPT`` or ``LOST``.
    """
    marks = np.zeros(vertices_cm.shape[:2], dtype=np.uint8)
    if not bool(source_touching.any()):
        return marks
    body = (bodies or ContactBodies())(character)
    offsets = torch.tensor(skeleton.offsets_cm)
    rotations = rotations.detach().to(torch.float64)
    size_cm = skeleton.height_cm
    thin = body.pose(rotations, offsets)
    threshold_cm = CONTACT_FRACTION * size_cm
    touching = pair_distances(thin, body.surfaces, threshold_cm) <= threshold_cm
    posed = torch.from_numpy(np.ascontiguousarray(vertices_cm))
    radius_cm = MARK_FRACTION * size_cm
    for kind in (KEPT, LOST):  # LOST last: it wins where marks overlap
        for p, (pair, surfaces) in enumerate(zip(CONTACT_PAIRS, body.surfaces, strict=True)):
            frames = torch.nonzero(source_touching[:, p] & (touching[:, p] == (kind == KEPT)))
            if surfaces is None or frames.numel() == 0:
                continue
            frames = frames.flatten()
            events = contact_events(thin, [(frames, surfaces.fine_a, surfaces.fine_b)])
            for parts, ends in ((pair.parts_a, events.vertex_a), (pair.parts_b, events.vertex_b)):
                part = torch.from_numpy(character.part_vertex_idx(parts))
                closest = body.vertex_idx[events.vertices[ends]]  # (F,) into the whole mesh
                centre = posed[frames, closest][:, None]  # (F, 1, 3)
                near = ((posed[frames][:, part] - centre) ** 2).sum(-1) <= radius_cm**2
                rows, cols = torch.nonzero(near, as_tuple=True)
                marks[frames[rows].numpy(), part[cols].numpy()] = kind
    return marks
