"""``star demo``: Copy against the STaR network on the packaged sample characters.

A tall slim humanoid (``Slim.glb``, ``data.humanoid.SLIM``) walks, turns and claps
(``data.procedural.walk_and_clap``, solved so that its own hands just touch); the clip is
retargeted onto a short, round humanoid with long arms (``Stout.glb``, ``data.humanoid.STOUT``) by
each requested method (default copy and star). Every result is written as BVH and GLB, the
source too, and scored with the metrics of Decision 5 (``data.scoring``): Pen (% of limb
vertices inside another part), Curv (12 limb joints, m/s²) and, for each method other than
copy, MSE_lc against the copy result (generated characters have no ground truth).

The inputs are written beside the results, so that the user can try their own commands on
them: the two characters, the clip, and a packaged walk (``SAMPLE_FILES``). The samples are
packaged files (``samples/``), made by our own code (``write_samples``); nothing is read from
outside the package.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numpy as np

from .. import io
from ..core import Character, Motion
from ..data.humanoid import SLIM, STOUT, hand_contact_cm, make_humanoid
from ..data.procedural import walk_and_clap
from ..data.scoring import MotionScores, score_motion, score_motions
from ..io import gltf_write
from .api import retarget, save_result
from .methods import build_method

__all__ = [
    "DEMO_METHODS",
    "SAMPLE_FILES",
    "DemoResult",
    "demo_stages",
    "run_demo",
    "sample_path",
    "write_samples",
]

# Copy (the reference of MSE_lc) and the network of the paper.
DEMO_METHODS: tuple[str, ...] = ("copy", "star")
# The package's sample files (src/star_retarget/samples/, licences in its SOURCES.md).
SAMPLE_FILES: tuple[str, ...] = ("Slim.glb", "Stout.glb", "walk.bvh.gz")


@dataclass(frozen=True)
class DemoResult:
    """What ``run_demo`` made.

    Attributes:
        files: every file written, in order: the inputs, then the source clip and results.
        scores: row name ("source", then each method) -> its scores.
        results: method -> its retargeted clip on the target.
        num_frames: frames of the clip.
        fps: its frame rate.
        source: the source character.
        target: the target character.
    """

    files: tuple[Path, ...]
    scores: dict[str, MotionScores]
    results: dict[str, Motion]
    num_frames: int
    fps: float
    source: Character
    target: Character


def sample_path(name: str) -> Path:
    """The path of a packaged sample file (one of ``SAMPLE_FILES``)."""
    if name not in SAMPLE_FILES:
        raise ValueError(f"no sample file {name!r}; the package has {', '.join(SAMPLE_FILES)}")
    return Path(str(resources.files("star_retarget").joinpath("samples", name)))


def write_samples(folder: str | os.PathLike) -> list[Path]:
    """Write the sample files: ``Slim.glb`` and ``Stout.glb``, made by ``data.humanoid``, and
    ``walk.bvh.gz``, Slim's walk and clap at 30 fps (``data.procedural``).

    Each character is the skinned mesh in its bind T-pose with a one-frame clip of that pose
    (a GLB character needs no clip, but a file with one opens in every viewer posed).
    """
    paths = []
    for build in (SLIM, STOUT):
        character = make_humanoid(build)
        skeleton = character.skeleton
        rest = np.tile([1.0, 0.0, 0.0, 0.0], (1, skeleton.num_joints, 1))
        pose = Motion(skeleton, rest, skeleton.offsets_cm[:1].copy(), 30.0, "bind pose")
        paths.append(Path(folder) / f"{build.name}.glb")
        gltf_write.write_glb(character, pose, paths[-1])
    paths.append(Path(folder) / "walk.bvh.gz")
    io.save_motion(walk_and_clap(make_humanoid(SLIM).skeleton, fps=30.0, name="walk"), paths[-1])
    return paths


def demo_stages(methods: tuple[str, ...]) -> list[str]:
    """The stages ``run_demo`` reports, in order (for a progress bar's length)."""
    methods = ("copy", *(m for m in methods if m != "copy"))
    return [
        f"building {', '.join(methods)}",
        "reading the sample characters, making the clip",
        *(f"retargeting by {name}" for name in methods),
        "scoring Pen and Curv",
        "writing the files",
    ]


def run_demo(
    out_dir: str | os.PathLike = "star-demo",
    methods: tuple[str, ...] = DEMO_METHODS,
    fps: float = 60.0,
    checkpoint: str | os.PathLike | None = None,
    on_stage: Callable[[str], None] | None = None,
) -> DemoResult:
    """Retarget a generated clip between the sample characters, write BVH + GLB, score it.

    Every method runs before any file is written, so a method that cannot run (``star``
    with a missing checkpoint) leaves no files behind.

    Args:
        out_dir: the output folder, created if needed.
        methods: registered method names; "copy" is always run first (the reference of
            MSE_lc) and added if missing.
        fps: frame rate of the generated clip.
        checkpoint: a model file for the methods that use one (default: the packaged one).
        on_stage: called with each stage's name as it starts (``demo_stages``).
    Returns:
        the files written, the scores and the results.
    Raises:
        StarError: for an unknown method or a method that cannot run.
    """
    stage = on_stage or (lambda name: None)
    stages = iter(demo_stages(methods))
    methods = ("copy", *(m for m in methods if m != "copy"))
    stage(next(stages))
    # A bad method, or one that cannot run, fails before any work.
    built = {name: build_method(name, checkpoint=checkpoint) for name in methods}
    out_dir = Path(out_dir)
    stage(next(stages))
    source = io.load_character(sample_path("Slim.glb"))
    target = io.load_character(sample_path("Stout.glb"))
    reach_cm, half_thickness_cm = hand_contact_cm(SLIM)
    motion = walk_and_clap(
        source.skeleton, fps, hand_reach_cm=reach_cm, hand_half_thickness_cm=half_thickness_cm
    )
    results = {}
    for name in methods:
        stage(next(stages))
        results[name] = retarget(motion, source, target, method=built[name])
    stage(next(stages))
    scores = {"source": score_motion(motion, source)}
    scores.update(score_motions(target, results, reference="copy"))
    stage(next(stages))
    out_dir.mkdir(parents=True, exist_ok=True)
    files = []
    for name in SAMPLE_FILES:  # the inputs, for the user's own commands
        with io.atomic_write(out_dir / name, "wb") as stream:
            stream.write(sample_path(name).read_bytes())
        files.append(out_dir / name)
    files += [
        save_result(motion, source, out_dir / f"{source.name}_{motion.name}.{suffix}")
        for suffix in ("bvh", "glb")
    ]
    for name, result in results.items():
        files += [
            save_result(result, target, out_dir / f"{target.name}_{motion.name}_{name}.{suffix}")
            for suffix in ("bvh", "glb")
        ]
    return DemoResult(tuple(files), scores, results, motion.num_frames, fps, source, target)
