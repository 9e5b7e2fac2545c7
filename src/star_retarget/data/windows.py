"""Windows of a clip: the test windows of Decision 12 and the training windows of Decision 7."""

from __future__ import annotations

import torch

__all__ = ["random_window_start", "window_starts"]


def window_starts(num_frames: int, window_frames: int = 120) -> list[int]:
    """First frames of the 120-frame test windows of a clip (Decision 12, [C] ``test_set.py``).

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


def random_window_start(num_frames: int, window_frames: int, generator: torch.Generator) -> int:
    """A training window's first frame, uniform in [0, T − w) (Decision 7, [C] ``train_set.py``).

    A clip of at most w frames starts at 0 (the caller pads it, Decision 2).
    """
    if num_frames <= window_frames:
        return 0
    return int(torch.randint(num_frames - window_frames, (), generator=generator))
