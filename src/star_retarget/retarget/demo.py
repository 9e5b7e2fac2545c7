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

import os
from dataclasses import dataclass
from pathlib import Path

from ..core import Character
from ..data.humanoid import SLIM, STOUT, hand_contact_cm, make_humanoid
from ..data.procedural import walk_and_clap
from ..data.scoring import MotionScores, score_motion
from .api import retarget, save_result
from .methods import build_method

__all__ = ["DEMO_METHODS", "DemoResult", "run_demo"]

# Copy (the reference of MSE_lc) and the penetration-aware test-time optimisation.
DEMO_METHODS: tuple[str, ...] = ("copy", "optimize")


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
