"""A method's Pen against a baseline's, window by window, per target character.

Pooled means can hide a character on which a method penetrates more than its baseline; this
compares the two on the same windows (same pair, same start) wherever both have a Pen value:
a baseline without that window (``gt`` on a pair without ground truth) or a target excluded
from Pen leaves the window out of the comparison.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from .runner import PairResult

__all__ = ["PenComparison", "compare_pen"]


@dataclass(frozen=True)
class PenComparison:
    """Pen of a method against a baseline over the windows where both have Pen.

    Attributes:
        windows: the windows compared.
        above: of those, the windows where the method's Pen is strictly above the baseline's.
        pen_pct, baseline_pen_pct: mean Pen of each over the compared windows, percent
            (None without compared windows).
    """

    windows: int
    above: int
    pen_pct: float | None
    baseline_pen_pct: float | None

    @property
    def ratio(self) -> float | None:
        """Method Pen / baseline Pen on the compared windows; None without any, or at 0."""
        if self.pen_pct is None or not self.baseline_pen_pct:
            return None
        return self.pen_pct / self.baseline_pen_pct


def _pen_pairs(result: PairResult, method: str, baseline: str) -> list[tuple[float, float]]:
    """(method Pen, baseline Pen) of each window of the pair where both have one."""
    baseline_pen = {w.start: w.pen for w in result.methods.get(baseline, [])}
    return [
        (w.pen, pen)
        for w in result.methods.get(method, [])
        if w.pen is not None and (pen := baseline_pen.get(w.start)) is not None
    ]


def compare_pen(
    results: Sequence[PairResult], method: str, baseline: str
) -> dict[str, PenComparison]:
    """Per target character (``Pair.target_name``, sorted), ``method``'s Pen against ``baseline``'s.

    Every target on which ``method`` has a window is listed, with ``windows`` 0 when none of
    its windows can be compared. ``method == baseline`` gives ``above`` 0.
    """
    pairs: dict[str, list[tuple[float, float]]] = {}
    for result in results:
        if result.methods.get(method):
            pairs.setdefault(result.pair.target_name, []).extend(
                _pen_pairs(result, method, baseline)
            )

    def comparison(values: list[tuple[float, float]]) -> PenComparison:
        if not values:
            return PenComparison(0, 0, None, None)
        pen = np.asarray(values)  # (windows, 2): method, baseline
        means = 100.0 * pen.mean(axis=0)
        above = int((pen[:, 0] > pen[:, 1]).sum())
        return PenComparison(len(values), above, float(means[0]), float(means[1]))

    return {name: comparison(pairs[name]) for name in sorted(pairs)}
