"""Decision 1 point 4 regression vector: R2ET's shipped Mousey/Angry arrays, to 1e-6."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch
from torch.testing import assert_close

from star_retarget.geometry.posing import motion_fk
from star_retarget.geometry.representation import decode_motion, encode_motion
from star_retarget.io import load_motion

# Printed to 6 decimals in the spec; our implementation matched R2ET's arrays to <= 3e-8.
ATOL = 1e-6


def test_mousey_angry_regression_vector(shared_data: Path) -> None:
    motion = load_motion(shared_data / "mixamo/motions/r2et_demo/Mousey/Angry.bvh.gz")
    rep = encode_motion(motion)
    assert rep.num_frames == 1151
    expected = {
        "root": (rep.local_positions[0, 0], [0.0, 33.620199, 0.0]),
        "D[0]": (rep.displacement[0], [0.041183, 0.008187, -0.032937, 0.000873]),
        "Q[0,Hips]": (rep.rotations[0, 0], [0.999216, -0.008163, 0.007936, -0.037908]),
        "Q[0,LeftArm]": (rep.rotations[0, 15], [0.744928, 0.005761, 0.046290, -0.665512]),
    }
    for name, (got, want) in expected.items():
        assert_close(got, torch.tensor(want, dtype=torch.float64), atol=ATOL, rtol=0, msg=name)
    assert abs(rep.height_cm / 100 - 0.768004) < ATOL


def test_real_clip_round_trip(shared_data: Path) -> None:
    motion = load_motion(shared_data / "mixamo/motions/san/Kaya/Baseball Pitching.bvh.gz")
    back = decode_motion(encode_motion(motion), motion.skeleton, motion.fps)
    error = (motion_fk(back)[1] - motion_fk(motion)[1]).abs().max()
    assert float(error) < 1e-6, f"round trip error {float(error):.2e} cm"
    assert np.isclose(back.fps, motion.fps)
