"""The window guard: a method's correction is kept on a window only where the metric says so.

A network or a fit lowers penetration on average, never on every window: `star_v2` alone left
12.4 % of the benchmark's windows with more Pen than Copy. The guard scores a window's
candidates with the benchmark's own Pen (``data.scoring.PenetrationScorer``: all vertices, the
exact nearest reference) and returns the first whose Pen is at most ``ratio`` x Copy's, else
Copy. With ``ratio`` 1 no window ends above Copy (``optimize`` and ``star_optimize``); below 1 a
correction must also earn its departure from the source motion, since every correction costs
MSE_lc, and one that removes little penetration is not worth it (``star``'s model files carry
their ratio: docs/results/shape-code.md measures it).
"""

from __future__ import annotations

import torch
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
    allowed = ratio * float(scorer(q_copy, offsets).mean())
    for q_b in candidates:
        if float(scorer(q_b, offsets).mean()) <= allowed:
            return q_b
    return q_copy
