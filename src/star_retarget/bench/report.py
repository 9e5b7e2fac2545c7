"""Pooling window results into the benchmark report (Decision 5, Table 1 layout).

Every number is a mean over windows, pooled: a pair counts as many windows as its clip has.
MSE and MSE_lc pool the windows with ground truth, Pen the windows whose target is not
excluded, Curv all windows; "average" pools the windows of every subset together (the
paper's number), and report.md also shows the mean of the subset means. Every target
character is reported too, pooled the same way, with how many of its windows the method
penetrates more than the first baseline on the same window (``paired``). Beyond the paper:
MSE_root (the root path alone, GT windows), foot skate and floor float (windows in which the
source has a contact), floor penetration (every window; its max is the worst frame of all), and
"with_contacts", every metric pooled over the windows in which the source has a contact; and
the self-contacts kept (docs/contacts.md): precision and recall of the (frame, part pair)
contacts and the mean gap on the missed ones, pooled over events, not averaged over windows.
"""

from __future__ import annotations

import csv
import json
import math
import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..core import CURVATURE_JOINTS
from ..io._atomic import atomic_write
from ..metrics.self_contacts import SelfContactScore
from .paired import PenComparison, compare_pen
from .runner import PairResult, WindowResult

__all__ = [
    "PAPER_TABLE_1",
    "SOURCE_ROW",
    "Evaluation",
    "Summary",
    "report_json",
    "summarize",
    "summarize_characters",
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
class Evaluation:
    """What one ``star evaluate`` run reports, in every format it writes.

    Attributes:
        results: one per pair, every method's windows in each.
        methods: the method rows; the first is report.json's and the HTML report's.
        title: the report's heading.
        notes: paragraphs under it (methods, pairs, settings, time).
    """

    results: Sequence[PairResult]
    methods: Sequence[str]
    title: str
    notes: Sequence[str] = ()


@dataclass(frozen=True)
class Summary:
    """Pooled metrics of one method over a set of windows.

    Attributes:
        mse, mse_lc, mse_sq: means over the windows with GT (None if there is none).
        pen_pct: mean penetration rate in percent over the windows with Pen (or None).
        curv: mean over all windows of the 12-limb-joint curvature, m/s² (None if no window).
        curv_joints: (22,) per-joint means, m/s².
        pairs, windows, gt_windows, pen_windows: counts.
        mse_root: mean root-path MSE over the windows with GT.
        skate: mean foot skate over the windows with a contact, cm/s.
        floor_pen, floor_pen_max: mean over windows of the mean depth of the lowest foot
            vertex below the floor, and the deepest frame of all, cm.
        floor_float: mean floor float over the windows with a contact, cm.
        contact_windows: windows in which the source has a foot in contact.
        self_contact_precision, self_contact_recall: kept / target and kept / source
            (frame, pair) self-contacts, pooled over the windows (None without any).
        self_contact_gap_cm: mean target gap on the missed source self-contacts, cm.
        self_contacts: the source's (frame, pair) self-contacts in these windows.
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
    mse_root: float | None = None
    skate: float | None = None
    floor_pen: float | None = None
    floor_pen_max: float | None = None
    floor_float: float | None = None
    contact_windows: int = 0
    self_contact_precision: float | None = None
    self_contact_recall: float | None = None
    self_contact_gap_cm: float | None = None
    self_contacts: int = 0


def _finite_mean(values: Sequence[float]) -> float | None:
    return _mean([v for v in values if math.isfinite(v)])


def _mean(values: Sequence[float]) -> float | None:
    return float(np.mean(values)) if values else None


def _summary(windows: Sequence[WindowResult], pairs: int) -> Summary:
    has_gt = [w for w in windows if w.mse is not None]
    has_pen = [w for w in windows if w.pen is not None]
    joints = np.mean([w.curv_joints for w in windows], axis=0) if windows else np.full(22, np.nan)
    pen = _mean([w.pen for w in has_pen])
    feet = [w.feet for w in windows if w.feet is not None]
    contacts = sum(
        (w.self_contacts for w in windows if w.self_contacts is not None), SelfContactScore()
    )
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
        mse_root=_mean([w.mse_root for w in has_gt if w.mse_root is not None]),
        skate=_finite_mean([f.skate_cm_s for f in feet]),
        floor_pen=_mean([f.floor_pen_cm for f in feet]),
        floor_pen_max=max((f.floor_pen_max_cm for f in feet), default=None),
        floor_float=_finite_mean([f.floor_float_cm for f in feet]),
        contact_windows=sum(1 for f in feet if f.contact_frames > 0),
        self_contact_precision=contacts.precision,
        self_contact_recall=contacts.recall,
        self_contact_gap_cm=contacts.gap_cm,
        self_contacts=contacts.source,
    )


def _windows_of(result: PairResult, method: str, with_contacts: bool = False) -> list[WindowResult]:
    windows = result.source if method == SOURCE_ROW else result.methods.get(method, [])
    if with_contacts:
        return [w for w in windows if w.feet is not None and w.feet.contact_frames > 0]
    return windows


def _pooled(group: Sequence[PairResult], method: str, with_contacts: bool = False) -> Summary:
    windows = [w for r in group for w in _windows_of(r, method, with_contacts)]
    return _summary(windows, sum(1 for r in group if _windows_of(r, method, with_contacts)))


def _groups(
    results: Sequence[PairResult], key: Callable[[PairResult], str]
) -> dict[str, list[PairResult]]:
    groups: dict[str, list[PairResult]] = {}
    for result in results:
        groups.setdefault(key(result), []).append(result)
    return groups


def summarize(
    results: Sequence[PairResult], method: str, with_contacts: bool = False
) -> tuple[dict[str, Summary], Summary]:
    """Per-subset and pooled summaries of one method (or ``SOURCE_ROW``).

    Args:
        results: the pairs' results, any subsets.
        method: a method the runner ran, or ``SOURCE_ROW``.
        with_contacts: only the windows in which the source has a foot in contact (none for
            ``SOURCE_ROW``, whose windows carry no foot metrics).
    Returns:
        ({subset: Summary} in first-seen order, Summary over every window of every subset).
        ``pairs`` counts the pairs that gave the method at least one window.
    """
    groups = _groups(results, lambda r: r.pair.subset)
    by_subset = {s: _pooled(g, method, with_contacts) for s, g in groups.items()}
    return by_subset, _pooled(results, method, with_contacts)


def summarize_characters(results: Sequence[PairResult], method: str) -> dict[str, Summary]:
    """Per target character (``Pair.target_name``, sorted), pooled as ``summarize`` pools a
    subset; only the targets on which ``method`` has a window."""
    groups = _groups(results, lambda r: r.pair.target_name)
    summaries = {name: _pooled(groups[name], method) for name in sorted(groups)}
    return {name: s for name, s in summaries.items() if s.windows}


def _characters_json(
    results: Sequence[PairResult], method: str, baseline: str | None
) -> dict[str, dict]:
    compared = {} if baseline is None else compare_pen(results, method, baseline)

    def above(name: str) -> int | None:
        comparison = compared.get(name)
        return None if comparison is None or not comparison.windows else comparison.above

    return {
        name: {
            "Pen": s.pen_pct,
            "MSE_lc": s.mse_lc,
            "Curv": s.curv,
            "windows": s.windows,
            "windows_above_baseline": above(name),
        }
        for name, s in summarize_characters(results, method).items()
    }


def report_json(results: Sequence[PairResult], method: str, baseline: str | None = None) -> dict:
    """report.json: {"method", "subsets": {name: entry}, "average": entry, "with_contacts",
    "characters": {target name: character entry}}.

    An entry holds MSE, MSE_lc, Pen (percent), Curv and pairs (Table 1), then MSE_root, skate
    (cm/s), floor_pen, floor_pen_max, floor_float (cm), contact_windows, then
    self_contact_precision, self_contact_recall, self_contact_gap_cm (cm) and self_contacts
    (the source's (frame, pair) self-contacts, docs/contacts.md); "with_contacts"
    is the pooled entry over the windows in which the source has a contact. A character entry
    holds Pen, MSE_lc, Curv and windows, pooled like a subset, and windows_above_baseline: of
    the windows where both have Pen, those where ``method``'s Pen is above ``baseline``'s
    (null without a baseline or without such a window). A metric without any window is null.
    """

    def entry(summary: Summary) -> dict:
        return {
            "MSE": summary.mse,
            "MSE_lc": summary.mse_lc,
            "Pen": summary.pen_pct,
            "Curv": summary.curv,
            "pairs": summary.pairs,
            "MSE_root": summary.mse_root,
            "skate": summary.skate,
            "floor_pen": summary.floor_pen,
            "floor_pen_max": summary.floor_pen_max,
            "floor_float": summary.floor_float,
            "contact_windows": summary.contact_windows,
            "self_contact_precision": summary.self_contact_precision,
            "self_contact_recall": summary.self_contact_recall,
            "self_contact_gap_cm": summary.self_contact_gap_cm,
            "self_contacts": summary.self_contacts,
        }

    subsets, average = summarize(results, method)
    return {
        "method": method,
        "subsets": {name: entry(s) for name, s in subsets.items()},
        "average": entry(average),
        "with_contacts": entry(summarize(results, method, with_contacts=True)[1]),
        "characters": _characters_json(results, method, baseline),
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


_FEET_HEADER = (
    "| | MSE_root | skate cm/s | floor pen cm | floor pen max cm | float cm | contact windows |\n"
    "|---|---|---|---|---|---|---|"
)


def _feet_row(label: str, s: Summary) -> str:
    return (
        f"| {label} | {_fmt(s.mse_root, 4)} | {_fmt(s.skate, 2)} | {_fmt(s.floor_pen, 2)} "
        f"| {_fmt(s.floor_pen_max, 2)} | {_fmt(s.floor_float, 2)} | {s.contact_windows} |"
    )


_CONTACTS_HEADER = (
    "| | precision | recall | gap on missed cm | source contacts |\n|---|---|---|---|---|"
)


def _contacts_row(label: str, s: Summary) -> str:
    return (
        f"| {label} | {_fmt(s.self_contact_precision, 3)} | {_fmt(s.self_contact_recall, 3)} "
        f"| {_fmt(s.self_contact_gap_cm, 2)} | {s.self_contacts} |"
    )


def _character_lines(results: Sequence[PairResult], method: str, baseline: str | None) -> list[str]:
    """report.md's table of ``method`` per target character, beside the baseline's Pen."""
    b = baseline or "baseline"
    compared: dict[str, PenComparison] = {}
    base: dict[str, Summary] = {}
    if baseline is not None:
        compared = compare_pen(results, method, baseline)
        base = summarize_characters(results, baseline)
    lines = [
        "",
        f"## Per target character ({method}, pooled)",
        "",
        f"| target | windows | Pen % | {b} Pen % | Pen ratio | windows Pen > {b} | MSE_lc | Curv |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for name, s in summarize_characters(results, method).items():
        c = compared.get(name)
        above = "–" if c is None or not c.windows else f"{c.above} of {c.windows}"
        lines.append(
            f"| {name} | {s.windows} | {_fmt(s.pen_pct, 2)} "
            f"| {_fmt(base[name].pen_pct if name in base else None, 2)} "
            f"| {_fmt(None if c is None else c.ratio, 2)} | {above} "
            f"| {_fmt(s.mse_lc, 4)} | {_fmt(s.curv, 2)} |"
        )
    lines += [
        "",
        f"Pen ratio = {method}'s Pen / {b}'s Pen, and windows Pen > {b} = how many of {method}'s "
        f"windows penetrate more than {b} on the same window: both over the windows where both "
        "have Pen (same pair, same start).",
    ]
    return lines


def _markdown(
    results: Sequence[PairResult],
    methods: Sequence[str],
    title: str,
    notes: Sequence[str],
    baseline: str | None = None,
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
    lines += ["", "## Root and feet (pooled)", "", _FEET_HEADER]
    for m in methods:
        lines.append(_feet_row(m, summaries[m][1]))
    lines += ["", "## Self-contacts (pooled over (frame, pair) events)", "", _CONTACTS_HEADER]
    for m in methods:
        lines.append(_contacts_row(m, summaries[m][1]))
    lines += ["", "Windows in which the source has a foot contact:", "", header]
    for m in methods:
        lines.append(_row(m, summarize(results, m, with_contacts=True)[1]))
    lines += ["", "Paper, Table 1 (STaR's own test set, for scale):", "", header]
    for m, (a, b, c, d) in PAPER_TABLE_1.items():
        lines.append(f"| {m} | {_fmt(a, 4)} | {_fmt(b, 4)} | {_fmt(c, 2)} | {_fmt(d, 2)} | |")
    for subset in summaries[SOURCE_ROW][0]:
        pairs = summaries[SOURCE_ROW][0][subset].pairs
        lines += ["", f"## {subset} ({pairs} pair{'' if pairs == 1 else 's'})", "", header]
        for m in rows:
            if subset in summaries[m][0]:
                lines.append(_row(m, summaries[m][0][subset], curv_only=m == SOURCE_ROW))
    lines += _character_lines(results, methods[0], baseline)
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
        "from Pen have none); Curv = mean ‖a‖ of the 12 limb joints, m/s² (Decision 5). "
        "MSE_root = MSE of the root joint alone; skate = horizontal speed of the foot joints the "
        "source has in contact; floor pen = depth of the lowest foot vertex below the source's "
        "floor; float = height of a contact foot's lowest vertex above it.",
        "",
    ]
    return "\n".join(lines)


def write_report(
    evaluation: Evaluation, out_dir: str | os.PathLike, baseline: str | None = None
) -> list[Path]:
    """Write report.md (all methods) and report.json (``methods[0]``), plus report_NAME.json
    for every other method; atomically.

    Args:
        evaluation: the run's results, methods, title and notes.
        out_dir: the report folder.
        baseline: the method each one's per-character Pen is compared with, window by window
            (``star evaluate``'s first ``--baseline``), or None.

    Returns:
        the written paths.
    """
    results, methods = evaluation.results, evaluation.methods
    out = Path(out_dir)
    written = [out / "report.md", out / "report.json"]
    with atomic_write(written[0], "w") as stream:
        stream.write(_markdown(results, methods, evaluation.title, evaluation.notes, baseline))
    for i, method in enumerate(methods):
        path = written[1] if i == 0 else out / f"report_{method}.json"
        with atomic_write(path, "w") as stream:
            json.dump(report_json(results, method, baseline), stream, indent=2)
            stream.write("\n")
        if i:
            written.append(path)
    return written


def write_windows_csv(
    results: Sequence[PairResult], methods: Sequence[str], path: str | os.PathLike
) -> None:
    """One row per (method, pair, window): the raw numbers every pooled mean is made of.

    Columns: method ("source" for the source row), subset, source_motion, target_character,
    start, mse, mse_lc, mse_sq, pen (fraction), curv (12-joint mean, m/s²), mse_root, skate
    (cm/s), floor_pen, floor_pen_max, floor_float (cm), contact_frames,
    self_contact_precision, self_contact_recall, self_contact_gap_cm (cm), self_contacts
    (the source's (frame, pair) self-contacts in the window); empty = none.
    """

    def text(value: float | None) -> str:
        return "" if value is None else repr(float(value))

    with atomic_write(path, "w") as stream:
        writer = csv.writer(stream, lineterminator="\n")
        writer.writerow(
            ("method", "subset", "source_motion", "target_character", "start")
            + ("mse", "mse_lc", "mse_sq", "pen", "curv", "mse_root")
            + ("skate", "floor_pen", "floor_pen_max", "floor_float", "contact_frames")
            + ("self_contact_precision", "self_contact_recall", "self_contact_gap_cm")
            + ("self_contacts",)
        )
        for method in [SOURCE_ROW, *methods]:
            for result in results:
                for w in _windows_of(result, method):
                    curv = float(np.asarray(w.curv_joints)[list(CURVATURE_JOINTS)].mean())
                    f = w.feet
                    feet = ("",) * 5 if f is None else (
                        text(f.skate_cm_s), text(f.floor_pen_cm), text(f.floor_pen_max_cm),
                        text(f.floor_float_cm), str(f.contact_frames),
                    )  # fmt: skip
                    c = w.self_contacts
                    contacts = ("",) * 4 if c is None else (
                        text(c.precision), text(c.recall), text(c.gap_cm), str(c.source),
                    )  # fmt: skip
                    writer.writerow(
                        (method, result.pair.subset, result.pair.source_motion,
                         result.pair.target_character, w.start, text(w.mse), text(w.mse_lc),
                         text(w.mse_sq), text(w.pen), text(curv), text(w.mse_root), *feet,
                         *contacts)
                    )  # fmt: skip
