"""Test windows of a clip (Decision 12, [C] ``datasets/test_set.py``)."""

from __future__ import annotations

__all__ = ["window_starts"]


def window_starts(num_frames: int, window_frames: int = 120) -> list[int]:
    """First frames of the test windows of a clip.

    Non-overlapping windows [w·s, w·(s+1)) plus, when the length is not a multiple of w, one
    more window of the last w frames (it overlaps the previous one). A clip shorter than w
    has no window.

    Args:
        num_frames: frames in the clip.
        window_frames: window length w.
    Returns:
        ascending start frames; window i covers [starts[i], starts[i] + w).
    Raises:
        ValueError: if window_frames < 1.
    """
    if window_frames < 1:
        raise ValueError(f"window_frames must be >= 1, got {window_frames}")
    if num_frames < window_frames:
        return []
    starts = list(range(0, num_frames - window_frames + 1, window_frames))
    if num_frames % window_frames:
        starts.append(num_frames - window_frames)
    return starts
