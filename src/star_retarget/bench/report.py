"""Pooling window results into the benchmark report (Decision 5, Table 1 layout).

Every number is a mean over windows, pooled: a pair counts as many windows as its clip has.
MSE and MSE_lc pool the windows with ground truth, Pen the windows whose target is not
excluded, Curv all windows; "average" pools the windows of every subset together (the
paper's number), and report.md also shows the mean of the subset means.
"""

from __future__ import annotations

import csv
import json
import math
import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..core import CURVATURE_JOINTS
from ..io._atomic import atomic_write
from .runner import PairResult, WindowResult

__all__ = [
    "PAPER_TABLE_1",
    "SOURCE_ROW",
    "Summary",
    "report_json",
    "summarize",
    "write_report",
    "write_windows_csv",
]

SOURCE_ROW = "source"  # the source's own curvature, FK(Q_A, gamma_A)
# Decision 5: Table 1 of the paper, reproduced by [C]'s eval.txt (MSE, MSE_lc, Pen %, Curv).
PAPER_TABLE_1: dict[str, tuple[float | None, float | None, float | None, float]] = {
    SOURCE_ROW: (None, None, None, 6.54),
    "gt": (None, None, 11.26, 7.64),
    "copy": (0.0308, 0.0102, 11.23, 7.66),
    "star": (0.0368, 0.0174, 7.99, 10.66),
}


@dataclass(frozen=True)
class Summary:
    """Pooled metrics of one method over a set of windows.

    Attributes:
        mse, mse_lc, mse_sq: means over the windows with GT (None if there is none).
        pen_pct: mean penetration rate in percent over the windows with Pen (or None).
        curv: mean over all windows of the 12-limb-joint curvature, m/s² (None if no window).
        curv_joints: (22,) per-joint means, m/s².
        pairs, windows, gt_windows, pen_windows: counts.
    """

    mse: float | None
    mse_lc: float | None
    mse_sq: float | None
    pen_pct: float | None
    curv: float | None
    curv_joints: tuple[float, ...]
    pairs: int
    windows: int
    gt_windows: int
    pen_windows: int


def _mean(values: Sequence[float]) -> float | None:
    return float(np.mean(values)) if values else None


def _summary(windows: Sequence[WindowResult], pairs: int) -> Summary:
    has_gt = [w for w in windows if w.mse is not None]
    has_pen = [w for w in windows if w.pen is not None]
    joints = np.mean([w.curv_joints for w in windows], axis=0) if windows else np.full(22, np.nan)
    pen = _mean([w.pen for w in has_pen])
    return Summary(
        mse=_mean([w.mse for w in has_gt]),
        mse_lc=_mean([w.mse_lc for w in has_gt]),
        mse_sq=_mean([w.mse_sq for w in has_gt]),
        pen_pct=None if pen is None else 100.0 * pen,
        curv=float(joints[list(CURVATURE_JOINTS)].mean()) if windows else None,
        curv_joints=tuple(float(c) for c in joints),
        pairs=pairs,
        windows=len(windows),
        gt_windows=len(has_gt),
        pen_windows=len(has_pen),
    )


def _windows_of(result: PairResult, method: str) -> list[WindowResult]:
    return result.source if method == SOURCE_ROW else result.methods.get(method, [])


def summarize(results: Sequence[PairResult], method: str) -> tuple[dict[str, Summary], Summary]:
    """Per-subset and pooled summaries of one method (or ``SOURCE_ROW``).

    Args:
        results: the pairs' results, any subsets.
        method: a method the runner ran, or ``SOURCE_ROW``.
    Returns:
        ({subset: Summary} in first-seen order, Summary over every window of every subset).
        ``pairs`` counts the pairs that gave the method at least one window.
    """
    by_subset: dict[str, list[PairResult]] = {}
    for result in results:
        by_subset.setdefault(result.pair.subset, []).append(result)

    def pooled(group: Sequence[PairResult]) -> Summary:
        windows = [w for r in group for w in _windows_of(r, method)]
        return _summary(windows, sum(1 for r in group if _windows_of(r, method)))

    return {s: pooled(g) for s, g in by_subset.items()}, pooled(results)


def report_json(results: Sequence[PairResult], method: str) -> dict:
    """report.json: {"method", "subsets": {name: {MSE, MSE_lc, Pen, Curv, pairs}}, "average"}.

    Pen is in percent; a metric without any window is null.
    """

    def entry(summary: Summary) -> dict:
        return {
            "MSE": summary.mse,
            "MSE_lc": summary.mse_lc,
            "Pen": summary.pen_pct,
            "Curv": summary.curv,
            "pairs": summary.pairs,
        }

    subsets, average = summarize(results, method)
    return {
        "method": method,
        "subsets": {name: entry(s) for name, s in subsets.items()},
        "average": entry(average),
    }


def _fmt(value: float | None, digits: int) -> str:
    return "–" if value is None or not math.isfinite(value) else f"{value:.{digits}f}"


def _row(label: str, s: Summary, curv_only: bool = False) -> str:
    if curv_only:
        return f"| {label} | – | – | – | {_fmt(s.curv, 2)} | {s.windows} |"
    return (
        f"| {label} | {_fmt(s.mse, 4)} | {_fmt(s.mse_lc, 4)} | {_fmt(s.pen_pct, 2)} "
        f"| {_fmt(s.curv, 2)} | {s.windows} |"
    )


def _markdown(
    results: Sequence[PairResult], methods: Sequence[str], title: str, notes: Sequence[str]
) -> str:
    header = "| | MSE | MSE_lc | Pen % | Curv | windows |\n|---|---|---|---|---|---|"
    rows = [SOURCE_ROW, *methods]
    summaries = {m: summarize(results, m) for m in rows}
    lines = [f"# {title}", "", *notes, ""]
    lines += ["## Average (pooled over all windows, the paper's number)", "", header]
    for m in rows:
        lines.append(_row(m, summaries[m][1], curv_only=m == SOURCE_ROW))
    lines += ["", "Mean of the subset means:", "", header]
    for m in rows:
        subsets = list(summaries[m][0].values())

        def mean_of(attr: str, subsets: list[Summary] = subsets) -> float | None:
            values = [getattr(s, attr) for s in subsets if getattr(s, attr) is not None]
            return _mean(values)

        mean = Summary(
            mean_of("mse"), mean_of("mse_lc"), None, mean_of("pen_pct"), mean_of("curv"),
            (), sum(s.pairs for s in subsets), sum(s.windows for s in subsets), 0, 0,
        )  # fmt: skip
        lines.append(_row(m, mean, curv_only=m == SOURCE_ROW))
    lines += ["", "Paper, Table 1 (STaR's own test set, for scale):", "", header]
    for m, (a, b, c, d) in PAPER_TABLE_1.items():
        lines.append(f"| {m} | {_fmt(a, 4)} | {_fmt(b, 4)} | {_fmt(c, 2)} | {_fmt(d, 2)} | |")
    for subset in summaries[SOURCE_ROW][0]:
        pairs = summaries[SOURCE_ROW][0][subset].pairs
        lines += ["", f"## {subset} ({pairs} pairs)", "", header]
        for m in rows:
            if subset in summaries[m][0]:
                lines.append(_row(m, summaries[m][0][subset], curv_only=m == SOURCE_ROW))
    lines += ["", "## Per-joint curvature (pooled, m/s²)", ""]
    lines.append("| joint | " + " | ".join(rows) + " |")
    lines.append("|---" * (len(rows) + 1) + "|")
    for j in CURVATURE_JOINTS:
        values = " | ".join(_fmt(summaries[m][1].curv_joints[j], 2) for m in rows)
        lines.append(f"| {j} | {values} |")
    lines += [
        "",
        "MSE = mean_{t,j} ‖x̂ − x‖ / h on put_in_world positions, MSE_lc the same on local "
        "positions (GT windows only); Pen = % of limb vertices with phi > 0 (targets excluded "
        "from Pen have none); Curv = mean ‖a‖ of the 12 limb joints, m/s² (Decision 5).",
        "",
    ]
    return "\n".join(lines)


def write_report(
    results: Sequence[PairResult],
    methods: Sequence[str],
    out_dir: str | os.PathLike,
    title: str,
    notes: Sequence[str] = (),
) -> list[Path]:
    """Write report.md (all methods) and report.json (``methods[0]``), plus report_NAME.json
    for every other method; atomically.

    Returns:
        the written paths.
    """
    out = Path(out_dir)
    written = [out / "report.md", out / "report.json"]
    with atomic_write(written[0], "w") as stream:
        stream.write(_markdown(results, methods, title, notes))
    for i, method in enumerate(methods):
        path = written[1] if i == 0 else out / f"report_{method}.json"
        with atomic_write(path, "w") as stream:
            json.dump(report_json(results, method), stream, indent=2)
            stream.write("\n")
        if i:
            written.append(path)
    return written


def write_windows_csv(
    results: Sequence[PairResult], methods: Sequence[str], path: str | os.PathLike
) -> None:
    """One row per (method, pair, window): the raw numbers every pooled mean is made of.

    Columns: method ("source" for the source row), subset, source_motion, target_character,
    start, mse, mse_lc, mse_sq, pen (fraction), curv (12-joint mean, m/s²); empty = none.
    """

    def text(value: float | None) -> str:
        return "" if value is None else repr(float(value))

    with atomic_write(path, "w") as stream:
        writer = csv.writer(stream, lineterminator="\n")
        writer.writerow(
            ("method", "subset", "source_motion", "target_character", "start")
            + ("mse", "mse_lc", "mse_sq", "pen", "curv")
        )
        for method in [SOURCE_ROW, *methods]:
            for result in results:
                for w in _windows_of(result, method):
                    curv = float(np.asarray(w.curv_joints)[list(CURVATURE_JOINTS)].mean())
                    writer.writerow(
                        (method, result.pair.subset, result.pair.source_motion,
                         result.pair.target_character, w.start, text(w.mse), text(w.mse_lc),
                         text(w.mse_sq), text(w.pen), text(curv))
                    )  # fmt: skip
