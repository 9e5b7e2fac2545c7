"""Decision 12 windowing."""

from __future__ import annotations

import pytest
import torch

from star_retarget.core import LIMB_JOINTS
from star_retarget.geometry.quat import quat_normalize
from star_retarget.geometry.windows import (
    cross_fade,
    join_windows,
    limb_residual,
    window_spans,
    window_starts,
)


@pytest.mark.parametrize(
    ("num_frames", "expected"),
    [
        (119, []),  # shorter than a window: skipped
        (120, [0]),
        (121, [0, 1]),  # the extra window is the last 120 frames, overlapping
        (240, [0, 120]),
        (250, [0, 120, 130]),
    ],
)
def test_window_starts(num_frames: int, expected: list[int]) -> None:
    assert window_starts(num_frames, 120) == expected


def test_window_starts_rejects_zero_length() -> None:
    with pytest.raises(ValueError, match="window_frames"):
        window_starts(100, 0)


def test_a_frame_one_window_covers_keeps_its_limb_rotations_bit_for_bit() -> None:
    generator = torch.Generator().manual_seed(0)
    q_start = quat_normalize(torch.randn(100, 22, 4, generator=generator, dtype=torch.float64))
    spans = window_spans(100, 40, 10)
    windows = [
        quat_normalize(q_start[a:b] + 0.1 * torch.randn(b - a, 22, 4, generator=generator,
                                                         dtype=torch.float64))
        for a, b in spans
    ]  # fmt: skip
    joined = join_windows(q_start, spans, windows)
    limbs, others = list(LIMB_JOINTS), [j for j in range(22) if j not in LIMB_JOINTS]
    covered = torch.zeros(100, dtype=torch.int64)
    for a, b in spans:
        covered[a:b] += 1
    for (a, b), window in zip(spans, windows, strict=True):
        alone = [t for t in range(a, b) if covered[t] == 1]
        assert alone  # every window has frames of its own here
        assert torch.equal(joined[alone][:, limbs], window[[t - a for t in alone]][:, limbs])
    assert torch.equal(joined[:, others], q_start[:, others])  # only the limbs are corrected
    # Where two windows overlap, the cross-fade: the same as joining the residuals alone.
    deltas = [limb_residual(q_start[a:b], w) for (a, b), w in zip(spans, windows, strict=True)]
    shared = covered > 1
    assert shared.any()
    assert torch.equal(joined[shared], cross_fade(q_start, spans, deltas)[shared])
