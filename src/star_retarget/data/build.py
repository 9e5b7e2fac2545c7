"""A character's build: an interpretable shape descriptor, and new bodies made from a mesh.

The descriptor (``build_descriptor``) is the explicit shape code of ``ModelConfig.shape_encoder
= "descriptor"``, measured once on the rest mesh (cm, Y up, T-pose) and divided by the
character's height h (Decision 2), so it describes proportions, not size:

- 3 girths: the mean skinning-weighted distance of the vertices from the bones of the torso
  (Hips, Spine, Spine1, Spine2), of the arms (upper arms and forearms) and of the legs
  (thighs and shins) (``part_radii_cm``; a joint that binds no vertex takes its parent's).
- 6 torso sections: the width (x extent) and depth (z extent) of the torso's vertices in a
  band at the height of the hips, the belly (Spine1) and the chest (Spine2).
- 2 clearances: the room an arm has beside the chest (the shoulder joints' half distance
  minus half the chest width) and the thighs' gap (the hip joints' distance minus the two
  thigh radii); negative where the mesh already fills that room.

It holds only what limb penetration depends on and what shape augmentation varies: the
training bodies come from seven characters, and a trained network read richer codes (every
part radius, the bone lengths) as those characters' identities
(docs/results/shape-code.md).

``augment_build`` makes a new body from a character's own mesh: each part moves its vertices
along their normals by a fraction of its own radius (``part_amounts``), blended by the skinning
weights, with the skeleton unchanged, so the same motion on the same skeleton needs another
correction (shape augmentation of the training targets). ``random_part_amounts`` draws those
fractions: one global amount for the whole body, one more for the torso, and a small
left-right symmetric jitter per part.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import numpy as np
import torch

from ..core import CANONICAL_JOINTS, CANONICAL_PARENTS, Character

__all__ = [
    "BUILD_FEATURES",
    "BuildRange",
    "augment_build",
    "build_descriptor",
    "build_index",
    "descriptor_index",
    "part_radii_cm",
    "random_part_amounts",
]

NUM_JOINTS = len(CANONICAL_JOINTS)
TORSO_PARTS: tuple[int, ...] = (0, 1, 2, 3)  # Hips, Spine, Spine1, Spine2
# Hips, Spine1, Spine2: where the torso's sections are measured.
SECTION_JOINTS: tuple[tuple[str, int], ...] = (("hips", 0), ("belly", 2), ("chest", 3))
# The girth of ``build_index``: torso and the limb bones that the arms pass by.
GIRTH_PARTS: tuple[int, ...] = (0, 1, 2, 3, 6, 7, 10, 11, 15, 16, 19, 20)
# A band of +-2 % of h around each section height (about 1.5 cm on a 75 cm h).
SECTION_BAND = 0.02

# The parts of each girth: torso, arms (upper arms, forearms), legs (thighs, shins).
GIRTHS: tuple[tuple[str, tuple[int, ...]], ...] = (
    ("torso", (0, 1, 2, 3)),
    ("arm", (15, 16, 19, 20)),
    ("leg", (6, 7, 10, 11)),
)
BUILD_FEATURES: tuple[str, ...] = (
    *(f"girth_{name}" for name, _ in GIRTHS),
    *(f"{axis}_{name}" for name, _ in SECTION_JOINTS for axis in ("width", "depth")),
    "arm_clearance",
    "thigh_gap",
)
ARMS = (15, 19)  # LeftArm, RightArm: where the arms leave the shoulders
THIGHS = (6, 10)  # LeftUpLeg, RightUpLeg


def _mirror(j: int) -> int:
    name = CANONICAL_JOINTS[j]
    for a, b in (("Left", "Right"), ("Right", "Left")):
        if name.startswith(a):
            return CANONICAL_JOINTS.index(b + name[len(a) :])
    return j


MIRROR: tuple[int, ...] = tuple(_mirror(j) for j in range(NUM_JOINTS))


def _bones(positions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(22, 3) start and end of each joint's bone: the segment to its first child."""
    ends = positions.copy()
    for j in reversed(range(1, NUM_JOINTS)):
        ends[CANONICAL_PARENTS[j]] = positions[j]  # the lowest child index wins
    return positions, ends


def _segment_distances(points: np.ndarray, starts: np.ndarray, ends: np.ndarray) -> np.ndarray:
    """(V, S) distance of each point from each segment."""
    axis = ends - starts  # (S, 3)
    length2 = np.maximum((axis**2).sum(-1), 1e-12)
    t = np.clip(((points[:, None] - starts) * axis).sum(-1) / length2, 0.0, 1.0)  # (V, S)
    closest = starts + t[..., None] * axis
    return np.linalg.norm(points[:, None] - closest, axis=-1)


def part_radii_cm(character: Character) -> np.ndarray:
    """(22,) float64 skinning-weighted mean distance of the vertices from each bone, cm.

    A joint that binds no vertex (XBot binds 15 of the 22) takes its parent's radius.
    """
    weights = character.skinning_weights
    distances = _segment_distances(
        character.rest_vertices_cm, *_bones(character.skeleton.rest_positions_cm)
    )
    mass = weights.sum(0)
    radii = np.divide((weights * distances).sum(0), mass, out=np.zeros(NUM_JOINTS),
                      where=mass > 1e-6)  # fmt: skip
    for j in range(1, NUM_JOINTS):
        if mass[j] <= 1e-6:
            radii[j] = radii[CANONICAL_PARENTS[j]]
    return radii


def _torso_sections(character: Character) -> np.ndarray:
    """(6,) width and depth of the torso at the hips, belly and chest, cm."""
    vertices = character.rest_vertices_cm
    torso = vertices[np.isin(character.vertex_part, TORSO_PARTS)]
    positions = character.skeleton.rest_positions_cm
    band = SECTION_BAND * character.height_cm
    sections = []
    for _, joint in SECTION_JOINTS:
        near = torso[np.abs(torso[:, 1] - positions[joint, 1]) < band]
        if len(near) < 2:  # a torso with no vertex at this height: its nearest ones
            near = torso[np.argsort(np.abs(torso[:, 1] - positions[joint, 1]))[:8]]
        sections += [np.ptp(near[:, 0]), np.ptp(near[:, 2])]
    return np.asarray(sections)


def _clearances(character: Character, radii: np.ndarray, sections: np.ndarray) -> np.ndarray:
    """(2,) arm clearance beside the chest and the thighs' gap, cm (module docstring)."""
    positions = character.skeleton.rest_positions_cm
    arms = 0.5 * abs(positions[ARMS[0], 0] - positions[ARMS[1], 0])
    chest_width = sections[2 * SECTION_JOINTS.index(("chest", 3))]
    thighs = abs(positions[THIGHS[0], 0] - positions[THIGHS[1], 0])
    return np.array([arms - 0.5 * chest_width, thighs - radii[list(THIGHS)].sum()])


def build_descriptor(character: Character, features: Sequence[str] = ()) -> np.ndarray:
    """(D,) float32 build of a canonical character, divided by its height h (module docstring).

    Args:
        character: on the canonical skeleton, with a mesh.
        features: the entries to keep, by name (``BUILD_FEATURES``), in that order; (): all 11.
    Raises:
        ValueError: if the character is not on the canonical skeleton, has no torso vertex, or
            a feature name is unknown.
    """
    index = descriptor_index(features)
    if not character.skeleton.is_canonical:
        raise ValueError("the build is defined on the canonical 22-joint skeleton only")
    if not np.isin(character.vertex_part, TORSO_PARTS).any():
        raise ValueError(f"{character.name} has no torso vertices to measure")
    radii, sections = part_radii_cm(character), _torso_sections(character)
    girths = [radii[list(parts)].mean() for _, parts in GIRTHS]
    values = np.concatenate((girths, sections, _clearances(character, radii, sections)))
    return (values / character.height_cm).astype(np.float32)[index]


def descriptor_index(features: Sequence[str] = ()) -> list[int]:
    """Positions of ``features`` in ``BUILD_FEATURES`` (all of them for ()).

    Raises:
        ValueError: on an unknown or repeated name.
    """
    if not features:
        return list(range(len(BUILD_FEATURES)))
    unknown = [f for f in features if f not in BUILD_FEATURES]
    if unknown or len(set(features)) != len(features):
        raise ValueError(
            f"descriptor features must be distinct names of {', '.join(BUILD_FEATURES)}; "
            f"got {', '.join(features)}"
        )
    return [BUILD_FEATURES.index(f) for f in features]


def build_index(character: Character) -> float:
    """One number for a character's build: the mean radius of the torso and the limb bones
    the arms meet (thighs, shins, upper arms, forearms) over h; larger is broader."""
    return float(part_radii_cm(character)[list(GIRTH_PARTS)].mean() / character.height_cm)


def _welded_normals(character: Character) -> np.ndarray:
    """(V, 3) unit normals summed over vertices at one position (UV seams move together)."""
    _, index = np.unique(character.rest_vertices_cm, axis=0, return_inverse=True)
    index = index.reshape(-1)
    area_normals = character.rest_vertex_normals
    summed = np.zeros((index.max() + 1, 3))
    np.add.at(summed, index, area_normals)
    normals = summed[index]
    length = np.linalg.norm(normals, axis=1, keepdims=True)
    return np.divide(normals, length, out=np.zeros_like(normals), where=length > 0)


def augment_build(character: Character, part_amounts: np.ndarray, name: str) -> Character:
    """A new body on the same skeleton: each part's vertices move along their normals.

    Vertex v moves by sum_j w_vj * part_amounts[j] * radius_j along its (seam-welded) normal:
    an amount of 0.2 inflates a part by a fifth of its radius, -0.2 slims it as much.

    Args:
        character: a canonical character.
        part_amounts: (22,) fractions of each part's radius (``part_radii_cm``).
        name: of the new character.
    Returns:
        The character with new ``rest_vertices_cm``; skeleton, faces and weights are shared.
    """
    amounts = np.asarray(part_amounts, dtype=np.float64)
    if amounts.shape != (NUM_JOINTS,):
        raise ValueError(f"part_amounts must be ({NUM_JOINTS},), got {amounts.shape}")
    push_cm = character.skinning_weights @ (amounts * part_radii_cm(character))  # (V,)
    vertices = character.rest_vertices_cm + push_cm[:, None] * _welded_normals(character)
    return dataclasses.replace(character, name=name, rest_vertices_cm=vertices)


@dataclasses.dataclass(frozen=True)
class BuildRange:
    """The ranges of ``random_part_amounts`` (fractions of a part's radius)."""

    body: tuple[float, float] = (-0.35, 0.35)  # one amount for every part
    torso: tuple[float, float] = (-0.1, 0.2)  # added on Hips, Spine, Spine1, Spine2
    jitter: float = 0.1  # +- per part, the same on a part and its mirror

    def __post_init__(self) -> None:
        for name in ("body", "torso"):
            lo, hi = getattr(self, name)
            if not -0.9 <= lo <= hi <= 2.0:
                raise ValueError(f"{name} range must satisfy -0.9 <= lo <= hi <= 2, got {lo, hi}")
        if not 0.0 <= self.jitter <= 0.5:
            raise ValueError(f"jitter must be in [0, 0.5], got {self.jitter}")


def random_part_amounts(generator: torch.Generator, ranges: BuildRange) -> np.ndarray:
    """(22,) part amounts for ``augment_build``, drawn from ``generator`` (seeded)."""
    u = torch.rand(2 + NUM_JOINTS, generator=generator, dtype=torch.float64).numpy()
    body = ranges.body[0] + u[0] * (ranges.body[1] - ranges.body[0])
    torso = ranges.torso[0] + u[1] * (ranges.torso[1] - ranges.torso[0])
    jitter = (2.0 * u[2:] - 1.0) * ranges.jitter
    jitter = 0.5 * (jitter + jitter[list(MIRROR)])  # left and right parts alike
    amounts = body + jitter
    amounts[list(TORSO_PARTS)] += torso
    return np.maximum(amounts, -0.9)
