"""The training set of Decision 12: seen motions of seen (or mesh-less) source rigs onto seen
characters, and the validation split (Decision 7).

Read from the same protocol as the benchmark (``data.protocol``): a source rig is used when
its character is a seen character or it has none (SAN's mesh-less Mremireh_m and Vampire_m);
only its SM clips are used; targets are the seen characters. So training never sees a UM
motion or a UC character, and SC+SM is the benchmark's only seen subset, as in the paper.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import StarInputError
from .protocol import Benchmark

__all__ = ["TrainingClip", "TrainingSet", "training_set"]


@dataclass(frozen=True)
class TrainingClip:
    """One source clip.

    Attributes:
        path: the BVH file.
        rig: its rig folder (``Aj``, ``Mousey_m``, ...).
        character: the npz file of the rig's character (its shape, Decision 6), or None.
        mesh_matches: True when the character's mesh is skinned on this rig's skeleton, so a
            self pair (B = A) can measure L_lp; False for SAN's re-jointed ``_m`` rigs and
            mesh-less rigs (Decision 7: their self pairs have no L_lp).
    """

    path: Path
    rig: str
    character: Path | None
    mesh_matches: bool


@dataclass(frozen=True)
class TrainingSet:
    """Sources (training and validation, disjoint) and the target characters' npz files."""

    train: tuple[TrainingClip, ...]
    validation: tuple[TrainingClip, ...]
    targets: tuple[Path, ...]


def training_set(
    benchmark: Benchmark,
    data_root: str | os.PathLike,
    validation_fraction: float = 0.1,
    seed: int = 0,
) -> TrainingSet:
    """Enumerate the training clips on the data and split off a seeded validation share.

    Args:
        benchmark: the protocol (characters, motion sets, SM/UM split).
        data_root: the shared data folder.
        validation_fraction: share of the clips held out for validation (Decision 7: 10 %).
        seed: of the validation draw.
    Returns:
        The set; clips in file order within each part.
    Raises:
        StarInputError: if the data folder has no training clip.
    """
    root = Path(data_root)
    seen = set(benchmark.seen_characters)
    characters = root / benchmark.characters_dir
    clips = []
    for motion_set in benchmark.motion_sets.values():
        names = motion_set.clip_names(root)
        for rig, spec in motion_set.rigs.items():
            if spec.character is not None and spec.character not in seen:
                continue  # an unseen character's clips are test-only
            npz = None if spec.character is None else characters / f"{spec.character}.npz"
            for name in sorted(names):
                path = root / motion_set.dir / rig / f"{name}.bvh.gz"
                if motion_set.is_unseen(name) or not path.is_file():
                    continue
                matches = npz is not None and not rig.endswith("_m")  # Decision 6
                clips.append(TrainingClip(path, rig, npz, matches))
    if not clips:
        raise StarInputError(root, "no training clips found (is this the shared data folder?)")
    rng = np.random.default_rng(seed)
    held_out = set(
        rng.choice(len(clips), size=round(validation_fraction * len(clips)), replace=False).tolist()
    )
    targets = tuple(characters / f"{name}.npz" for name in benchmark.seen_characters)
    return TrainingSet(
        tuple(c for i, c in enumerate(clips) if i not in held_out),
        tuple(c for i, c in enumerate(clips) if i in held_out),
        targets,
    )
