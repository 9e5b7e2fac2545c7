"""Small character and motion files for the retarget and CLI tests, written to tmp_path."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from star_retarget.core import CANONICAL_JOINTS, Character
from star_retarget.data.humanoid import HumanoidBuild, make_humanoid
from star_retarget.data.procedural import walk_and_clap
from star_retarget.io import save_motion


def write_npz(character: Character, path: Path) -> Path:
    """The character in R2ET's npz layout (vertices relative to the hips, spec §0.1)."""
    np.savez(
        path,
        rest_vertices=character.rest_vertices_cm - character.skeleton.offsets_cm[0],
        rest_faces=character.faces,
        skinning_weights=character.skinning_weights,
        skeleton=character.skeleton.offsets_cm,
        joint_names=np.array(CANONICAL_JOINTS),
        subject=np.array(character.name),
    )
    return path


def write_clip(build: HumanoidBuild, path: Path, fps: float = 20.0) -> Path:
    """A short walk-and-clap BVH of a build's skeleton (1.75 s)."""
    save_motion(walk_and_clap(make_humanoid(build).skeleton, fps, walk_s=1.0, clap_s=0.25), path)
    return path
