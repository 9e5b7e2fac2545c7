"""Decision 2 representation on a synthetic clip (the real regression vector is in tests/io)."""

from __future__ import annotations

import numpy as np
import scipy.ndimage
import torch
from torch.testing import assert_close

from star_retarget.core import CANONICAL_PARENTS
from star_retarget.geometry import forward_kinematics, quat_rotate
from star_retarget.geometry.posing import motion_fk
from star_retarget.geometry.representation import (
    _gaussian_filter_nearest,
    decode_motion,
    encode,
    encode_motion,
    height_cm,
    put_in_world,
    scale_displacement,
)

from ._synthetic import synthetic_motion, synthetic_offsets


def _world_positions(motion) -> torch.Tensor:
    return motion_fk(motion)[1]


def test_local_positions_are_fk_of_q_on_the_clip_skeleton() -> None:
    rep = encode_motion(synthetic_motion())
    _, positions = forward_kinematics(rep.rotations, rep.offsets, CANONICAL_PARENTS)
    assert_close(positions, rep.local_positions, atol=1e-9, rtol=0)  # spec: verified <= 2e-8 cm
    root = rep.local_positions[:, 0]
    assert_close(root, torch.tensor([0.0, float(rep.offsets[0, 1]), 0.0]).expand_as(root).double())


def test_encode_in_chunks_gives_the_same_numbers() -> None:
    # Long clips are encoded a few thousand frames at a time (bounded memory); every step is
    # per frame (the facing filter per window of frames), so chunks of any size (1, odd, not
    # dividing T) equal one chunk: bit for bit on AVX-512, within float64 rounding on AVX2
    # (vector loops and scalar tails round differently; measured <= 9e-14 cm). A step that
    # mixed frames across a chunk border would differ by far more.
    args = synthetic_motion(num_frames=150).to_tensors(torch.float64)
    whole = encode(*args, chunk_frames=10**9)
    for chunk_frames in (1, 7, 149):
        chunked = encode(*args, chunk_frames=chunk_frames)
        for name in ("rotations", "displacement", "local_positions", "initial_facing"):
            assert_close(getattr(chunked, name), getattr(whole, name), atol=1e-12, rtol=0)
        assert (chunked.floor_cm, chunked.height_cm) == (whole.floor_cm, whole.height_cm)


def test_decode_is_the_exact_inverse() -> None:
    motion = synthetic_motion()
    back = decode_motion(encode_motion(motion), motion.skeleton, motion.fps)
    assert_close(_world_positions(back), _world_positions(motion), atol=1e-9, rtol=0)


def test_put_in_world_lags_the_true_facing_by_one_step() -> None:
    motion = synthetic_motion()
    rep = encode_motion(motion)
    world = put_in_world(rep.local_positions, rep.displacement)
    # [C] turns before placing frame t: frame 0 is already turned by -r_0 about Y.
    assert_close(world[0, 0], rep.local_positions[0, 0])
    arm = world[0, 17] - world[0, 0]
    half = torch.as_tensor(-rep.displacement[0, 3] / 2)
    q = torch.stack((torch.cos(half), 0 * half, torch.sin(half), 0 * half))
    assert_close(arm, quat_rotate(q, rep.local_positions[0, 17] - rep.local_positions[0, 0]))


def test_floor_is_the_softmin_of_the_lowest_foot() -> None:
    motion = synthetic_motion()
    feet = _world_positions(motion)[:, [8, 9, 12, 13], 1].amin(1).numpy()
    lo, hi = feet.min(), feet.max()
    assert abs(encode_motion(motion).floor_cm - (lo - np.log(0.5 + np.exp(-(hi - lo))))) < 1e-9
    # With feet moving more than a few cm the floor sits log(2) = 0.69 cm above the lowest foot.
    assert abs(encode_motion(motion).floor_cm - lo - np.log(2.0)) < 1e-3


def test_gaussian_filter_matches_scipy() -> None:
    x = torch.randn(90, 3, generator=torch.Generator().manual_seed(0), dtype=torch.float64)
    expected = scipy.ndimage.gaussian_filter1d(x.numpy(), 20, axis=0, mode="nearest")
    assert_close(_gaussian_filter_nearest(x, 20.0), torch.from_numpy(expected))


def test_height_and_displacement_scaling() -> None:
    offsets = synthetic_offsets()
    assert_close(height_cm(2 * offsets), 2 * height_cm(offsets))
    d = torch.tensor([[1.0, 2.0, 3.0, 0.5]], dtype=torch.float64)
    assert_close(
        scale_displacement(d, 150.0, 75.0),
        torch.tensor([[0.5, 1.0, 1.5, 0.5]], dtype=torch.float64),
    )
