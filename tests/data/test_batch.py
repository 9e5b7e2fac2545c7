"""MotionBatch: padding with raw identity quaternions, the mask, and moving to a device."""

from __future__ import annotations

import dataclasses

import pytest
import torch

from star_retarget.data.batch import MotionBatch
from star_retarget.data.humanoid import SLIM, humanoid_skeleton
from star_retarget.data.procedural import walk_and_clap
from star_retarget.geometry.representation import encode_motion


def _clip(frames: int):
    motion = walk_and_clap(humanoid_skeleton(SLIM), fps=20.0, walk_s=0.5, clap_s=1.0)
    clip = encode_motion(motion)
    cut = slice(0, frames)
    return dataclasses.replace(
        clip,
        rotations=clip.rotations[cut],
        displacement=clip.displacement[cut],
        local_positions=clip.local_positions[cut],
    )


def test_short_clips_are_padded_with_identity_and_masked() -> None:
    long, short = _clip(20), _clip(12)
    batch = MotionBatch.from_clips([long, short], dtype=torch.float64)
    assert batch.rotations.shape == (2, 20, 22, 4) and batch.mask.shape == (2, 20)
    assert batch.mask[0].all() and batch.mask[1, :12].all() and not batch.mask[1, 12:].any()
    assert torch.equal(batch.rotations[1, :12], short.rotations)
    identity = torch.tensor([1.0, 0.0, 0.0, 0.0], dtype=torch.float64)
    assert torch.equal(batch.rotations[1, 12:], identity.expand(8, 22, 4))
    assert torch.equal(batch.local_positions[1, 15], short.local_positions[-1])
    assert torch.equal(batch.offsets[1], short.offsets)
    with pytest.raises(ValueError, match="more than the batch's 10"):
        MotionBatch.from_clips([long], 10)


def test_to_moves_every_tensor() -> None:
    batch = MotionBatch.from_clips([_clip(8)]).to("meta", torch.float16)
    assert batch.rotations.device.type == "meta" and batch.rotations.dtype == torch.float16
    assert batch.mask.dtype == torch.bool and batch.mask.device.type == "meta"
