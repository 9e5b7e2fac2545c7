"""The window guard: a method's correction is kept on a window only where the metric says so.

A network or a fit lowers penetration on average, not on every window (docs/methods.md counts
the windows `star_v2`'s network leaves above Copy). The guard scores a window's
candidates with the benchmark's own Pen (``data.scoring.PenetrationScorer``: all vertices, the
exact nearest reference) and returns the first whose Pen is at most ``ratio`` x Copy's, else
Copy. With ``ratio`` 1 no window ends above Copy (``optimize`` and ``star_optimize``); below 1 a
correction must also earn its departure from the source motion, since every correction costs
MSE_lc, and one that removes little penetration is not worth it (``star``'s model files carry
their ratio: docs/results/shape-code.md measures it).
"""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor

import torch
from threadpoolctl import threadpool_limits
from torch import Tensor

from ..data.scoring import PenetrationScorer

__all__ = ["guard_window"]


@torch.no_grad()
def guard_window(
    candidates: list[Tensor],
    q_copy: Tensor,
    offsets: Tensor,
    scorer: PenetrationScorer,
    ratio: float = 1.0,
) -> Tensor:
    """The first candidate whose Pen is at most ``ratio`` x Copy's on this window, else Copy.

    Args:
        candidates: (W, 22, 4) local rotations of one window each, in order of preference.
        q_copy: (W, 22, 4) Copy's rotations of the window (Q_A).
        offsets: (22, 3) gamma_B, the skeleton the target is skinned on for Pen, cm.
        scorer: the target's ``PenetrationScorer``.
        ratio: in (0, 1]; 1 keeps any candidate that is not worse than Copy.
    Returns:
        (W, 22, 4) the chosen candidate, or ``q_copy`` itself.
    """
    if not 0.0 < ratio <= 1.0:
        raise ValueError(f"ratio must be in (0, 1], got {ratio}")
    if not candidates:
        return q_copy
    copy_pen, first_pen = _mean_pens([q_copy, candidates[0]], offsets, scorer)
    allowed = ratio * copy_pen
    if first_pen <= allowed:
        return candidates[0]
    for q_b in candidates[1:]:
        if _mean_pens([q_b], offsets, scorer)[0] <= allowed:
            return q_b
    return q_copy


def _mean_pens(clips: list[Tensor], offsets: Tensor, scorer: PenetrationScorer) -> list[float]:
    """The mean Pen of each (W, 22, 4) clip, scored side by side, one OpenMP thread each.

    As ``data.scoring.clip_pen``'s workers: on a busy machine a team of OpenMP threads in
    the skinning and the k-d tree queries waits for its slowest member, one thread per clip
    does not (docs/results/speed.md measures it on ``star demo``); it is also how
    ``star evaluate``'s worker processes skin, on one thread, so the guard sees the
    benchmark's numbers.
    """

    def score(rotations: Tensor) -> float:
        with threadpool_limits(1, user_api="openmp"):
            return float(scorer(rotations, offsets).mean())

    if len(clips) == 1:
        return [score(clips[0])]
    with ThreadPoolExecutor(len(clips)) as pool:  # the k-d tree searches release the GIL
        return list(pool.map(score, clips))
