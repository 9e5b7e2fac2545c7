"""``star demo``: retarget a procedural clip between two generated characters, no data needed.

A tall slim humanoid (``humanoid.SLIM``) walks, turns and claps (``procedural.walk_and_clap``,
solved so that its own hands just touch); the clip is retargeted onto a short, round humanoid
with long arms (``humanoid.STOUT``) by each requested method (default copy and optimize).
Every result is written as BVH and GLB, the source too, and scored with the metrics of
Decision 5: Pen (% of limb vertices inside another part), Curv (12 limb joints, m/s²) and,
for each method other than copy, MSE_lc against the copy result (generated characters have
no ground truth).

Nothing here reads a file: the characters and the motion are made by our own code.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path

import torch

from ..core import Character, Motion
from ..geometry.posing import motion_fk, skin_character
from ..geometry.representation import encode_motion
from ..metrics import curvature, mse, penetration_rate
from .api import retarget, save_result
from .humanoid import SLIM, STOUT, hand_contact_cm, make_humanoid
from .methods import build_method
from .procedural import walk_and_clap

__all__ = ["DEMO_METHODS", "DemoResult", "MotionScores", "run_demo", "score_motion"]

# Copy (the reference of MSE_lc) and the penetration-aware test-time optimisation.
DEMO_METHODS: tuple[str, ...] = ("copy", "optimize")


# Frames skinned at once for Pen: 64 frames of Ortiz (24,798 vertices), vertices and normals
# in float64, are 76 MB, where a 100k-frame clip skinned whole needed 39 GB (issue 35).
_FRAMES_PER_CHUNK = 64


@dataclass(frozen=True)
class MotionScores:
    """Decision 5 metrics of one clip on one character.

    Attributes:
        pen_pct: share of limb vertices inside another body part, mean over frames, %.
        curv: mean acceleration of the 12 limb joints' local trajectories, m/s²; NaN for
            a clip under 3 frames, which has no acceleration.
        mse_lc: local MSE (L2 / h) against the copy result, or None (copy and source rows).
    """

    pen_pct: float
    curv: float
    mse_lc: float | None = None


@dataclass(frozen=True)
class DemoResult:
    """What ``run_demo`` made.

    Attributes:
        files: every file written, in order.
        scores: row name ("source", then each method) -> its scores.
        num_frames: frames of the clip.
        fps: its frame rate.
        source: the source character.
        target: the target character.
    """

    files: tuple[Path, ...]
    scores: dict[str, MotionScores]
    num_frames: int
    fps: float
    source: Character
    target: Character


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
    groups = [(torch.tensor(q), torch.tensor(r)) for q, r in character.limb_vertex_idx.values()]
    rates = []
    for start in range(0, motion.num_frames, _FRAMES_PER_CHUNK):  # a long clip, a chunk at once
        frames = slice(start, start + _FRAMES_PER_CHUNK)
        vertices, normals = skin_character(
            character, global_rotations[frames], positions[frames], with_normals=True
        )
        rates.append(penetration_rate(vertices, normals, groups))
    pen = float(torch.cat(rates).mean()) * 100.0
    local = _local_positions(motion)
    # A second difference needs 3 frames; a shorter clip has Pen but no Curv.
    curv = float(curvature(local, motion.fps)) if motion.num_frames >= 3 else math.nan
    mse_lc = None
    if reference is not None:
        mse_lc = float(mse(local, _local_positions(reference), character.height_cm))
    return MotionScores(pen, curv, mse_lc)


def run_demo(
    out_dir: str | os.PathLike = "star-demo",
    methods: tuple[str, ...] = DEMO_METHODS,
    fps: float = 60.0,
    checkpoint: str | os.PathLike | None = None,
) -> DemoResult:
    """Generate two characters and a clip, retarget it, write BVH + GLB, and score it.

    Every method runs before any file is written, so a method that cannot run (``star``
    without a usable checkpoint) leaves no files behind.

    Args:
        out_dir: the output folder, created if needed.
        methods: registered method names; "copy" is always run first (the reference of
            MSE_lc) and added if missing.
        fps: frame rate of the generated clip.
        checkpoint: a trained model file, for methods that need one.
    Returns:
        the files written and the scores.
    Raises:
        StarError: for an unknown method or a method that cannot run.
    """
    methods = ("copy", *(m for m in methods if m != "copy"))
    # A bad method, or one that cannot run, fails before any work.
    built = {name: build_method(name, checkpoint=checkpoint) for name in methods}
    out_dir = Path(out_dir)
    source, target = make_humanoid(SLIM), make_humanoid(STOUT)
    reach_cm, half_thickness_cm = hand_contact_cm(SLIM)
    motion = walk_and_clap(
        source.skeleton, fps, hand_reach_cm=reach_cm, hand_half_thickness_cm=half_thickness_cm
    )
    results = {name: retarget(motion, source, target, method=built[name]) for name in methods}
    files = [
        save_result(motion, source, out_dir / f"{source.name}_{motion.name}.{suffix}")
        for suffix in ("bvh", "glb")
    ]
    scores = {"source": score_motion(motion, source)}
    for name, result in results.items():
        files += [
            save_result(result, target, out_dir / f"{target.name}_{motion.name}_{name}.{suffix}")
            for suffix in ("bvh", "glb")
        ]
        reference = None if name == "copy" else results["copy"]
        scores[name] = score_motion(result, target, reference)
    return DemoResult(tuple(files), scores, motion.num_frames, fps, source, target)
