"""Issue 35: Pen of a clip is scored a chunk of frames at once, to the same figure."""

from __future__ import annotations

from pathlib import Path

import torch

from star_retarget.data.scoring import score_motion
from star_retarget.geometry.posing import motion_fk, skin_character
from star_retarget.io import load_character, load_motion
from star_retarget.metrics import penetration_rate
from star_retarget.retarget import retarget


def test_chunked_pen_equals_the_whole_clips(shared_data: Path) -> None:
    target = load_character(shared_data / "mixamo/characters/Castle_Guard.npz")
    clip = load_motion(shared_data / "mixamo/motions/r2et_demo/Ortiz/Angry.bvh.gz").slice(0, 130)
    result = retarget(clip, None, target, "copy")  # 130 frames: three chunks of 64
    rotations, positions = motion_fk(result)
    vertices, normals = skin_character(target, rotations, positions, with_normals=True)
    groups = [(torch.tensor(q), torch.tensor(r)) for q, r in target.limb_vertex_idx.values()]
    whole = float(penetration_rate(vertices, normals, groups).mean()) * 100.0
    assert score_motion(result, target).pen_pct == whole
