"""Windows of a clip: the test windows of Decision 12, the training windows of Decision 7,
and the overlapping spans a long clip is processed in (``star``, ``optimize``), joined back
by cross-fading each span's limb residual."""

from __future__ import annotations

import torch
from torch import Tensor

from ..core import LIMB_JOINTS
from .quat import quat_conjugate, quat_mul, quat_normalize

__all__ = [
    "cross_fade",
    "join_windows",
    "limb_residual",
    "random_window_start",
    "window_spans",
    "window_starts",
]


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


def window_spans(num_frames: int, window_frames: int, overlap_frames: int) -> list[tuple[int, int]]:
    """[start, stop) of the windows fitted one after another; consecutive ones overlap.

    One window for a clip of at most ``window_frames`` frames; otherwise windows of exactly
    ``window_frames`` frames, ``window_frames − overlap_frames`` apart, the last one ending
    at the clip's end.
    """
    if num_frames <= window_frames:
        return [(0, num_frames)]
    hop = window_frames - overlap_frames
    starts = list(range(0, num_frames - window_frames, hop)) + [num_frames - window_frames]
    return [(s, s + window_frames) for s in starts]


def limb_residual(q_start: Tensor, q_b: Tensor) -> Tensor:
    """(T, 10, 4) residual ΔQ = Q_S⁻¹ ⊗ Q_B of the limb joints, in the hemisphere of w >= 0."""
    limbs = list(LIMB_JOINTS)
    delta = quat_mul(quat_conjugate(q_start[:, limbs]), q_b[:, limbs])
    return torch.where(delta[..., :1] < 0, -delta, delta)


def cross_fade(q_start: Tensor, spans: list[tuple[int, int]], deltas: list[Tensor]) -> Tensor:
    """Q_B of the whole clip from each window's limb residual, blended (nlerp) where windows
    overlap: linear ramps that sum to 1 across each overlap."""
    total = q_start.new_zeros(q_start.shape[0], len(LIMB_JOINTS), 4)
    for i, ((start, stop), delta) in enumerate(zip(spans, deltas, strict=True)):
        w = torch.ones(stop - start, dtype=q_start.dtype)
        if i > 0 and (shared := spans[i - 1][1] - start) > 0:
            w[:shared] = torch.arange(1, shared + 1, dtype=w.dtype) / (shared + 1)
        if i + 1 < len(spans) and (shared := stop - spans[i + 1][0]) > 0:
            w[-shared:] = 1.0 - torch.arange(1, shared + 1, dtype=w.dtype) / (shared + 1)
        total[start:stop] += w[:, None, None] * delta
    q_b = q_start.clone()
    limbs = list(LIMB_JOINTS)
    q_b[:, limbs] = quat_mul(q_start[:, limbs], quat_normalize(total))
    return q_b


def join_windows(q_start: Tensor, spans: list[tuple[int, int]], windows: list[Tensor]) -> Tensor:
    """(T, 22, 4) Q_B of a clip from each span's (W, 22, 4) Q_B: a clip of one window is that
    window bit for bit (a residual round trip can flip a penetrating vertex); longer clips
    cross-fade the windows' limb residuals over Q_S (``cross_fade``), and a frame only one
    window covers keeps that window's limb rotations bit for bit (the pose a guard scored)."""
    if len(spans) == 1:
        return windows[0]
    deltas = [limb_residual(q_start[a:b], q_b) for (a, b), q_b in zip(spans, windows, strict=True)]
    q_b = cross_fade(q_start, spans, deltas)
    limbs = list(LIMB_JOINTS)
    for i, ((start, stop), window) in enumerate(zip(spans, windows, strict=True)):
        first = max(start, spans[i - 1][1]) if i > 0 else start
        last = min(stop, spans[i + 1][0]) if i + 1 < len(spans) else stop
        if first < last:
            q_b[first:last, limbs] = window[first - start : last - start, limbs]
    return q_b
