"""Self-contacts: which pairs of body parts touch in each frame, and whether a target keeps them.

A contact pair is two sets of canonical parts (``CONTACT_PAIRS``: hand-hand, hand-head,
hand-torso, hand-thigh, forearm-torso, and the limb pairs of ``LIMBS``). A pair is in contact
in a frame when the closest two vertices of its two surfaces are within a threshold:
``CONTACT_FRACTION`` x the character's size (its Decision 2 height h), 2.9 cm for Mixamo's
Kaya (h = 146 cm). The threshold scales with each character's own size, so a contact on the
source and on the target are judged alike on bodies of any size.

The score of a target against its source counts (frame, pair) events: precision = kept / the
target's contacts, recall = kept / the source's contacts, gap = mean distance between the two
surfaces on the target where a source contact is missed, cm. Pairs a character cannot measure
(a part group with no vertex: XBot binds nothing to Spine1, Spine2 or Head) are left out on
both sides. Tensors in, tensors out.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import NamedTuple

import torch
from torch import Tensor

from ..core import LIMBS
from ..geometry._checks import check_last_dims
from ..geometry.nearest import Search, nearest_neighbor

__all__ = [
    "CONTACT_FRACTION",
    "CONTACT_PAIRS",
    "ContactPair",
    "PairSurfaces",
    "SelfContactScore",
    "pair_distances",
    "score_self_contacts",
]

# Of the character's size: 2.9 cm for h = 146 cm. Below the distance of a hand resting on a
# hip through clothing on Mixamo meshes (about 1-2 cm between vertex sets) with room for the
# subsampling of ``data.self_contacts`` (one vertex per 0.01 h cell), and well under the
# distance of a hand that merely passes near the body (arm swing: 8-15 cm from the thigh).
CONTACT_FRACTION = 0.02


@dataclass(frozen=True)
class ContactPair:
    """Two groups of canonical parts whose surfaces may touch.

    Attributes:
        name: e.g. "left_hand-head".
        parts_a, parts_b: canonical joints whose vertices (argmax part, Decision 4) form the
            two surfaces.
    """

    name: str
    parts_a: tuple[int, ...]
    parts_b: tuple[int, ...]


_LEFT_HAND, _RIGHT_HAND = (17,), (21,)
_HEAD = (4, 5)  # neck and head: XBot binds its head to the neck alone
_TORSO = (0, 1, 2, 3)  # hips and spine
_LEFT_FOREARM, _RIGHT_FOREARM = (16,), (20,)
_LEFT_THIGH, _RIGHT_THIGH = (6,), (10,)


def _limb_pairs() -> tuple[ContactPair, ...]:
    pairs = []
    for i, a in enumerate(LIMBS):
        for b in LIMBS[i + 1 :]:
            pairs.append(ContactPair(f"{a.name}-{b.name}", a.query_parts, b.query_parts))
    return tuple(pairs)


CONTACT_PAIRS: tuple[ContactPair, ...] = (
    ContactPair("left_hand-right_hand", _LEFT_HAND, _RIGHT_HAND),
    ContactPair("left_hand-head", _LEFT_HAND, _HEAD),
    ContactPair("right_hand-head", _RIGHT_HAND, _HEAD),
    ContactPair("left_hand-torso", _LEFT_HAND, _TORSO),
    ContactPair("right_hand-torso", _RIGHT_HAND, _TORSO),
    ContactPair("left_hand-left_thigh", _LEFT_HAND, _LEFT_THIGH),
    ContactPair("left_hand-right_thigh", _LEFT_HAND, _RIGHT_THIGH),
    ContactPair("right_hand-left_thigh", _RIGHT_HAND, _LEFT_THIGH),
    ContactPair("right_hand-right_thigh", _RIGHT_HAND, _RIGHT_THIGH),
    ContactPair("left_forearm-torso", _LEFT_FOREARM, _TORSO),
    ContactPair("right_forearm-torso", _RIGHT_FOREARM, _TORSO),
) + _limb_pairs()


class PairSurfaces(NamedTuple):
    """The two vertex sets of one pair, fine and coarse (``pair_distances``).

    Attributes:
        fine_a, fine_b: (Na,), (Nb,) int64 vertex indices of the two surfaces.
        coarse_a, coarse_b: subsets of them.
        slack_cm: an upper bound on how much closer the fine sets can come than the coarse
            ones (the sum of both sides' largest fine-to-coarse distance, with a margin).
    """

    fine_a: Tensor
    fine_b: Tensor
    coarse_a: Tensor
    coarse_b: Tensor
    slack_cm: float


def _closest(vertices: Tensor, idx_a: Tensor, idx_b: Tensor, search: Search) -> Tensor:
    """(T,) closest distance between vertices[:, idx_a] and vertices[:, idx_b]."""
    if idx_a.numel() > idx_b.numel():  # the tree on the larger set: fewer, deeper queries
        idx_a, idx_b = idx_b, idx_a
    _, sq_dist = nearest_neighbor(vertices[:, idx_a], vertices[:, idx_b], search=search)
    return sq_dist.min(dim=-1).values.sqrt()


def pair_distances(
    vertices_cm: Tensor, surfaces: Sequence[PairSurfaces | None], exact_below_cm: float
) -> Tensor:
    """Closest distance between the two surfaces of each pair, per frame, coarse to fine.

    The coarse sets are subsets of the fine ones, so their distance d_c is an upper bound;
    where d_c - slack <= ``exact_below_cm`` the fine distance is computed, elsewhere d_c is
    kept (within ``slack_cm`` of the fine one, and above ``exact_below_cm`` as the fine one
    is). So every distance up to ``exact_below_cm`` is exact on the fine sets.

    Args:
        vertices_cm: (T, V, 3) posed vertices, cm.
        surfaces: per pair, its ``PairSurfaces``, or None where the pair cannot be measured.
        exact_below_cm: the distance up to which the result must be exact, cm (the contact
            threshold).
    Returns:
        (T, P) float64 distances, cm; NaN for a pair given as None. No gradient.
    """
    check_last_dims("vertices_cm", vertices_cm, (3,))
    if vertices_cm.ndim != 3:
        raise ValueError(f"vertices_cm must have shape (T, V, 3), got {tuple(vertices_cm.shape)}")
    num_frames = vertices_cm.shape[0]
    out = torch.full((num_frames, len(surfaces)), math.nan, dtype=torch.float64)
    if num_frames == 0:
        return out
    vertices = vertices_cm.detach().to(torch.float64).cpu()
    for p, pair in enumerate(surfaces):
        if pair is None:
            continue
        # Brute force on the small coarse sets, a k-d tree per frame on the fine ones
        # (measured 10x faster than brute force for a 500 x 4500 pair on the CPU).
        coarse = _closest(vertices, pair.coarse_a, pair.coarse_b, "brute")
        near = torch.nonzero(coarse - pair.slack_cm <= exact_below_cm).flatten()
        if near.numel():
            coarse[near] = _closest(vertices[near], pair.fine_a, pair.fine_b, "kdtree")
        out[:, p] = coarse
    return out


@dataclass(frozen=True)
class SelfContactScore:
    """How many (frame, pair) self-contacts a target keeps of its source's.

    Attributes:
        source: contacts on the source.
        target: contacts on the target.
        kept: contacts on both.
        missed_gap_cm: sum over the source's contacts the target misses of the target's
            distance between the two surfaces, cm.
    """

    source: int = 0
    target: int = 0
    kept: int = 0
    missed_gap_cm: float = 0.0

    def __add__(self, other: SelfContactScore) -> SelfContactScore:
        return SelfContactScore(
            self.source + other.source,
            self.target + other.target,
            self.kept + other.kept,
            self.missed_gap_cm + other.missed_gap_cm,
        )

    @property
    def precision(self) -> float | None:
        """kept / target contacts, None without a target contact."""
        return self.kept / self.target if self.target else None

    @property
    def recall(self) -> float | None:
        """kept / source contacts, None without a source contact."""
        return self.kept / self.source if self.source else None

    @property
    def gap_cm(self) -> float | None:
        """Mean target distance on the missed source contacts, cm; None if none is missed."""
        missed = self.source - self.kept
        return self.missed_gap_cm / missed if missed else None


def score_self_contacts(
    source_cm: Tensor, target_cm: Tensor, source_size_cm: float, target_size_cm: float
) -> SelfContactScore:
    """Score a target's self-contacts against its source's, frame by frame and pair by pair.

    Args:
        source_cm: (T, P) source distances from ``pair_distances``, cm (NaN: not measurable).
        target_cm: (T, P) target distances, same pairs and frames.
        source_size_cm, target_size_cm: the characters' Decision 2 heights h, cm; each side's
            threshold is ``CONTACT_FRACTION`` x its own h.
    Returns:
        the counts; a pair NaN on either side counts nowhere.
    Raises:
        ValueError: if the shapes differ or a size is not positive.
    """
    if source_cm.shape != target_cm.shape or source_cm.ndim != 2:
        raise ValueError(
            f"source_cm and target_cm must both be (T, P), got {tuple(source_cm.shape)} and"
            f" {tuple(target_cm.shape)}"
        )
    if not source_size_cm > 0 or not target_size_cm > 0:
        raise ValueError(f"sizes must be positive, got {source_size_cm} and {target_size_cm}")
    valid = ~(source_cm.isnan() | target_cm.isnan())
    on_source = valid & (source_cm <= CONTACT_FRACTION * source_size_cm)
    on_target = valid & (target_cm <= CONTACT_FRACTION * target_size_cm)
    kept = on_source & on_target
    missed = on_source & ~on_target
    return SelfContactScore(
        int(on_source.sum()),
        int(on_target.sum()),
        int(kept.sum()),
        float(target_cm[missed].sum()),
    )
