"""The metrics on a character: per-frame Pen of a pose exactly as the benchmark, and a clip's
Pen, Curv and MSE_lc (``score_motion``: the demo, ``--metrics`` and a batch's ``--pen``).

One implementation for everything that measures Pen on a ``Character``: the benchmark runner
(``bench.runner``), the guard of the test-time optimisation (``retarget.optimize``), which
must agree with the metric to the last vertex, and training's validation (``train``). The
metric itself is ``metrics.penetration_rate`` (Decision 5: all vertices, exact nearest
reference, phi > 0).
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import Tensor

from ..core import CANONICAL_PARENTS, Character, Motion, Skeleton
from ..geometry import forward_kinematics, skin
from ..geometry.posing import motion_fk, skin_character
from ..geometry.representation import encode_motion
from ..metrics import curvature, mse, penetration_rate

__all__ = ["MotionScores", "PenetrationScorer", "PenetrationScorers", "score_motion"]


class PenetrationScorer:
    """Per-frame penetration rate of one target character posed by local rotations.

    The mesh is skinned in float32 from a float64 FK of the pose, with the root zeroed as in
    [C]'s LBS (a rigid move changes no penetration), on the LBS skeleton given per call
    (Decision 5: the target clip's skeleton when there is GT, else the npz skeleton).

    Args:
        character: a canonical target character.
    """

    def __init__(self, character: Character) -> None:
        hips = character.skeleton.offsets_cm[0]
        self.character = character
        self.rest_vertices = torch.tensor(character.rest_vertices_cm - hips, dtype=torch.float32)
        self.rest_normals = torch.tensor(character.rest_vertex_normals, dtype=torch.float32)
        self.weights = torch.tensor(character.skinning_weights, dtype=torch.float32)
        self.limb_groups = [
            (torch.from_numpy(q), torch.from_numpy(r))
            for q, r in character.limb_vertex_idx.values()
        ]

    def lbs_offsets(self, offsets: Tensor) -> Tensor:
        """(22, 3) float64 copy of ``offsets`` with the root row zeroed."""
        lbs = offsets.detach().to(torch.float64).clone()
        lbs[0] = 0.0
        return lbs

    def skin(self, rotations: Tensor, offsets: Tensor) -> tuple[Tensor, Tensor]:
        """(F, V, 3) float32 vertices and normals posed by (F, 22, 4) local rotations.

        Args:
            rotations: (F, 22, 4) local rotations.
            offsets: (22, 3) LBS skeleton offsets, cm; the root row is ignored.
        """
        lbs = self.lbs_offsets(offsets)
        bind = torch.tensor(Skeleton.canonical(lbs.numpy()).rest_positions_cm)
        global_rotations, positions = forward_kinematics(
            rotations.detach().to(torch.float64), lbs, CANONICAL_PARENTS
        )
        vertices, normals = skin(
            self.rest_vertices,
            self.weights,
            bind.to(torch.float32),
            global_rotations.to(torch.float32),
            positions.to(torch.float32),
            self.rest_normals,
        )
        assert normals is not None  # rest normals were given
        return vertices, normals

    def __call__(self, rotations: Tensor, offsets: Tensor) -> Tensor:
        """(F,) float64 penetration rate of each frame (a fraction, not percent)."""
        vertices, normals = self.skin(rotations, offsets)
        return penetration_rate(vertices, normals, self.limb_groups)


class PenetrationScorers:
    """A ``PenetrationScorer`` per character, built on first use: a built method's own cache
    (STYLE §8: no module-level caches)."""

    def __init__(self) -> None:
        # Keyed by identity; each scorer holds its character, so an id is never reused here.
        self._scorers: dict[int, PenetrationScorer] = {}

    def __call__(self, character: Character) -> PenetrationScorer:
        if id(character) not in self._scorers:
            self._scorers[id(character)] = PenetrationScorer(character)
        return self._scorers[id(character)]


@dataclass(frozen=True)
class MotionScores:
    """Decision 5 metrics of one clip on one character.

    Attributes:
        pen_pct: share of limb vertices inside another body part, mean over frames, %.
        curv: mean acceleration of the 12 limb joints' local trajectories, m/s².
        mse_lc: local MSE (L2 / h) against the copy result, or None (copy and source rows).
    """

    pen_pct: float
    curv: float
    mse_lc: float | None = None


def _local_positions(motion: Motion) -> torch.Tensor:
    """(T, 22, 3) local joint positions X of Decision 2 (facing +Z, no global motion), cm."""
    return encode_motion(motion).local_positions


def score_motion(
    motion: Motion, character: Character, reference: Motion | None = None
) -> MotionScores:
    """Pen, Curv and (given a reference clip) MSE_lc of a clip on its character.

    Args:
        motion: a canonical clip on ``character.skeleton``.
        character: its canonical skinned character.
        reference: optional clip on the same character to compare local positions with.
    Returns:
        the clip's ``MotionScores``.
    """
    global_rotations, positions = motion_fk(motion)
    vertices, normals = skin_character(character, global_rotations, positions, with_normals=True)
    groups = [(torch.tensor(q), torch.tensor(r)) for q, r in character.limb_vertex_idx.values()]
    pen = float(penetration_rate(vertices, normals, groups).mean()) * 100.0
    local = _local_positions(motion)
    curv = float(curvature(local, motion.fps))
    mse_lc = None
    if reference is not None:
        mse_lc = float(mse(local, _local_positions(reference), character.height_cm))
    return MotionScores(pen, curv, mse_lc)
