"""Decision 12 windowing."""

from __future__ import annotations

import pytest

from star_retarget.geometry.windows import window_starts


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
