"""The metrics on a character: per-frame Pen of a pose exactly as the benchmark, and clips'
Pen, Curv and MSE_lc (``score_motions``: the demo, ``--metrics`` and a batch's ``--pen``).

One implementation for everything that measures Pen on a ``Character``: the benchmark runner
(``bench.runner``), the guard of the test-time optimisation (``retarget.optimize``), which
must agree with the metric to the last vertex, and training's validation (``train``). The
metric itself is ``metrics.penetration_rate`` (Decision 5: all vertices, exact nearest
reference, phi > 0).
"""

from __future__ import annotations

import hashlib
import math
from collections.abc import Mapping
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import numpy as np
import torch
from threadpoolctl import threadpool_limits
from torch import Tensor

from ..core import CANONICAL_PARENTS, Character, Motion, Skeleton
from ..geometry import forward_kinematics, skin
from ..geometry.representation import encode_motion
from ..metrics import curvature, mse, penetration_rate

__all__ = [
    "CHUNK_FRAMES",
    "MotionScores",
    "PenetrationScorer",
    "PenetrationScorers",
    "clip_pen",
    "score_motion",
    "score_motions",
]


class PenetrationScorer:
    """Per-frame penetration rate of one target character posed by local rotations.

    The mesh is skinned in float32 from a float64 FK of the pose, with the root zeroed as in
    [C]'s LBS (a rigid move changes no penetration), on the LBS skeleton given per call
    (Decision 5: the target clip's skeleton when there is GT, else the npz skeleton).

    Args:
        character: a canonical target character.
        memo: keep the rate of every pose scored, so a pose scored again costs nothing: for
            one clip's run, where the guard scores Copy in Decision 2's frame and
            ``--metrics`` then scores Copy and the result in the world. The memo knows a
            pose by its 21 joint rotations and its skeleton, whichever way it faces (a rigid
            move changes no penetration), and answers with the rate it was first scored
            with; scored facing another way it would differ by float32 rounding only (a
            vertex in a few frames, tested). It grows with every distinct pose, so a
            long-lived scorer (a benchmark run) goes without.
    """

    def __init__(self, character: Character, memo: bool = False) -> None:
        hips = character.skeleton.offsets_cm[0]
        self.character = character
        self.rest_vertices = torch.tensor(character.rest_vertices_cm - hips, dtype=torch.float32)
        self.rest_normals = torch.tensor(character.rest_vertex_normals, dtype=torch.float32)
        self.weights = torch.tensor(character.skinning_weights, dtype=torch.float32)
        self.limb_groups = [
            (torch.from_numpy(q), torch.from_numpy(r))
            for q, r in character.limb_vertex_idx.values()
        ]
        self._memo: dict[bytes, float] | None = {} if memo else None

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
        """(F,) float64 penetration rate of each frame (a fraction, not percent).

        Args:
            rotations: (F, 22, 4) local rotations.
            offsets: (22, 3) LBS skeleton offsets, cm; the root row is ignored.
        """
        if self._memo is None:
            return self._rates(rotations, offsets)
        keys = _pose_keys(_unrooted(rotations), self.lbs_offsets(offsets))
        todo = {key: f for f, key in enumerate(keys) if key not in self._memo}
        if todo:
            rates = self._rates(rotations[list(todo.values())], offsets)
            self._memo.update(zip(todo, rates.tolist(), strict=True))
        return torch.tensor([self._memo[key] for key in keys], dtype=torch.float64)

    def _rates(self, rotations: Tensor, offsets: Tensor) -> Tensor:
        vertices, normals = self.skin(rotations, offsets)
        return penetration_rate(vertices, normals, self.limb_groups)


def _unrooted(rotations: Tensor) -> Tensor:
    """(F, J, 4) float64 copy of ``rotations`` with the root's set to the identity."""
    body = rotations.detach().to(torch.float64).clone()
    body[:, 0] = body.new_tensor([1.0, 0.0, 0.0, 0.0])
    return body


def _pose_keys(rotations: Tensor, lbs: Tensor) -> list[bytes]:
    """A 16-byte digest per frame of (F, J, 4) float64 rotations on (J, 3) float64 ``lbs``
    offsets: equal keys are the same pose to the bit."""
    skeleton = lbs.detach().contiguous().numpy().tobytes()
    frames = rotations.detach().contiguous().numpy()
    return [hashlib.blake2b(skeleton + f.tobytes(), digest_size=16).digest() for f in frames]


class PenetrationScorers:
    """A ``PenetrationScorer`` per character, built on first use: a built method's own cache
    (STYLE §8: no module-level caches). With ``memo``, each scorer keeps its poses' rates:
    a caller that shares them with a method (``RetargetRequest.scorers``) scores a pose the
    method scored for free."""

    def __init__(self, memo: bool = False) -> None:
        self.memo = memo
        # Keyed by identity; each scorer holds its character, so an id is never reused here.
        self._scorers: dict[int, PenetrationScorer] = {}

    def __call__(self, character: Character) -> PenetrationScorer:
        if id(character) not in self._scorers:
            self._scorers[id(character)] = PenetrationScorer(character, self.memo)
        return self._scorers[id(character)]


# Clips: Pen of every frame (each distinct pose once, chunked, one thread per core), Curv and
# MSE_lc. Pen is the benchmark's own scorer above, so a clip's Pen here is the Pen
# ``star evaluate`` gives its frames; its cost is the k-d tree search of every frame:
# a pose repeated within a clip or between the clips scored together (Copy and a result that
# keeps Copy's pose, as the optimisation's guard does on a window) is searched once; frames
# go in chunks (memory stays bounded on a long clip); the chunks are scored by one Python
# thread per core, each with one OpenMP thread, since a chunk's time is its k-d trees' builds
# (serial) and searches (pykdtree releases the GIL), and torch's workers spinning between the
# small ops of the skinning took the cores from pykdtree's threads (measured on the Pen
# marking of ``render.scene``).

# Distinct poses skinned and searched at once: 256 frames of Ortiz (24,798 vertices) are
# 150 MB of float32 vertices and normals.
CHUNK_FRAMES = 256


@dataclass(frozen=True)
class MotionScores:
    """Decision 5 metrics of one clip on one character.

    Attributes:
        pen_pct: share of limb vertices inside another body part, mean over frames, %.
        curv: mean acceleration of the 12 limb joints' local trajectories, m/s²; NaN for
            a clip under 3 frames, which has no acceleration.
        mse_lc: local MSE (L2 / h) against a reference clip, or None without one.
        pen_per_frame: (T,) float64 the share of each frame (a fraction, not percent).
    """

    pen_pct: float
    curv: float
    mse_lc: float | None = None
    pen_per_frame: np.ndarray | None = None


def clip_pen(
    character: Character,
    motions: Mapping[str, Motion],
    workers: int | None = None,
    scorer: PenetrationScorer | None = None,
) -> dict[str, np.ndarray]:
    """(T,) float64 per-frame Pen of each clip on ``character``, each distinct pose once.

    Args:
        character: a canonical character.
        motions: name -> a canonical clip; each is skinned on its own skeleton's offsets
            (the LBS skeleton of Decision 5; a retargeted clip's is the target's).
        workers: threads that score chunks of frames at once, each with one OpenMP thread
            (the k-d tree builds are serial, so one thread per core keeps every core busy);
            default torch's thread count (the cores). Frames are independent: the result is
            the same for any number.
        scorer: ``character``'s scorer to use, e.g. one whose memo a method filled; default
            a new one.
    Returns:
        name -> the share of limb vertices inside another part in each frame.
    Raises:
        ValueError: if ``scorer`` is another character's.
    """
    workers = max(1, workers or torch.get_num_threads())
    if scorer is None:
        scorer = PenetrationScorer(character)
    elif scorer.character is not character:
        raise ValueError("the scorer is another character's")
    names = list(motions)
    # A pose is its local rotations and its skeleton's offsets (the root's row is ignored).
    rows = np.concatenate([
        np.concatenate((m.rotations.reshape(m.num_frames, -1),
                        np.broadcast_to(m.skeleton.offsets_cm[1:].reshape(1, -1),
                                        (m.num_frames, 3 * (m.skeleton.num_joints - 1)))), axis=1)
        for m in motions.values()
    ])  # fmt: skip
    poses, first, inverse = np.unique(rows, axis=0, return_index=True, return_inverse=True)
    sizes = [m.num_frames for m in motions.values()]
    owner = np.repeat(np.arange(len(names)), sizes)[first]  # a clip each distinct pose is of
    num_joints = character.skeleton.num_joints
    # Chunks of poses that share a skeleton (in practice one or two per call), small enough
    # that every worker gets a few.
    jobs = []
    for clip in np.unique(owner):
        idx = np.flatnonzero(owner == clip)
        size = max(16, min(CHUNK_FRAMES, math.ceil(len(idx) / (2 * workers))))
        offsets = torch.tensor(motions[names[clip]].skeleton.offsets_cm)
        jobs += [(idx[k : k + size], offsets) for k in range(0, len(idx), size)]

    def score(job: tuple[np.ndarray, torch.Tensor]) -> np.ndarray:
        chunk, offsets = job
        rotations = torch.tensor(poses[chunk, : num_joints * 4].reshape(-1, num_joints, 4))
        # One OpenMP thread in this thread's parallel regions, torch's and pykdtree's alike.
        with threadpool_limits(1, user_api="openmp"):
            return scorer(rotations, offsets).numpy()

    pen = np.empty(len(poses))
    if workers == 1:
        rates = [score(job) for job in jobs]
    else:
        with ThreadPoolExecutor(workers) as pool:  # the searches release the GIL
            rates = list(pool.map(score, jobs))
    for (chunk, _), rate in zip(jobs, rates, strict=True):
        pen[chunk] = rate
    frame_pen = pen[inverse.reshape(-1)]
    bounds = np.cumsum([0, *sizes])
    return {name: frame_pen[bounds[k] : bounds[k + 1]] for k, name in enumerate(names)}


def _local_positions(motion: Motion) -> torch.Tensor:
    """(T, 22, 3) local joint positions X of Decision 2 (facing +Z, no global motion), cm."""
    return encode_motion(motion).local_positions


def _scores(
    character: Character, motion: Motion, pen: np.ndarray, reference: torch.Tensor | None
) -> MotionScores:
    local = _local_positions(motion)
    mse_lc = None if reference is None else float(mse(local, reference, character.height_cm))
    # A second difference needs 3 frames; a shorter clip has Pen but no Curv.
    curv = float(curvature(local, motion.fps)) if motion.num_frames >= 3 else math.nan
    return MotionScores(float(pen.mean()) * 100.0, curv, mse_lc, pen)


def score_motions(
    character: Character,
    motions: Mapping[str, Motion],
    reference: str | None = None,
    scorer: PenetrationScorer | None = None,
) -> dict[str, MotionScores]:
    """Pen, Curv and MSE_lc against the clip named ``reference`` of each clip on ``character``.

    Args:
        character: the canonical skinned character the clips animate.
        motions: name -> a canonical clip on the character's skeleton.
        reference: the name of the clip that MSE_lc is measured against (its own is None).
        scorer: ``character``'s scorer for Pen (``clip_pen``); default a new one.
    Returns:
        name -> its ``MotionScores``.
    """
    pens = clip_pen(character, motions, scorer=scorer)
    local_reference = None if reference is None else _local_positions(motions[reference])
    return {
        name: _scores(character, motion, pens[name], None if name == reference else local_reference)
        for name, motion in motions.items()
    }


def score_motion(
    motion: Motion, character: Character, reference: Motion | None = None
) -> MotionScores:
    """Pen, Curv and (given a reference clip) MSE_lc of one clip on its character.

    Args:
        motion: a canonical clip on ``character.skeleton``.
        character: its canonical skinned character.
        reference: optional clip on the same character to compare local positions with.
    Returns:
        the clip's ``MotionScores``.
    """
    local_reference = None if reference is None else _local_positions(reference)
    return _scores(character, motion, clip_pen(character, {"": motion})[""], local_reference)
