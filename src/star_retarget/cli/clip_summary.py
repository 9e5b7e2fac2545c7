"""The line ``star retarget`` prints per clip, and its --metrics, --json and --quiet options.

One line per clip: frames, fps, duration, target, method, time, the root policy (--root) and
foot lock (--feet), and the result's foot skate and floor penetration against the source's
foot contacts (``retarget.feet``). ``--metrics`` adds the
penetration rate Pen (% of limb vertices inside another body part, lower is better) and the
curvature Curv (mean acceleration of the 12 limb joints in m/s², lower is smoother) of Copy
and of the result on the target, and the source's self-contacts they keep (precision, recall,
mean gap on the missed ones: docs/contacts.md); they cost skinning passes, so they are asked for.
A clip under 3 frames has no Curv (None in JSON, "-" in the line).
"""

from __future__ import annotations

import argparse
import json
import math
from dataclasses import asdict, dataclass
from pathlib import Path

from ..core import Character, Motion
from ..data.scoring import PenetrationScorers, score_motions
from ..data.self_contacts import score_motion_self_contacts
from ..retarget import retarget
from ..retarget.feet import FootReport, motion_contacts, motion_foot_report
from ..retarget.root import DEFAULT_ROOT
from .text import count

__all__ = ["ClipSummary", "add_summary_options", "print_summary", "summarise"]


def add_summary_options(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--metrics",
        action="store_true",
        help="also print Pen (%% of limb vertices inside the body, lower is better) and Curv"
        " (m/s², lower is smoother) of Copy and of the result (costs a skinning pass)",
    )
    parser.add_argument(
        "--self-contacts",
        action="store_true",
        help="with --metrics, also the source's self-contacts kept by Copy and by the result"
        " (docs/contacts.md; several skinning passes)",
    )
    parser.add_argument(
        "--json", action="store_true", help="print the summary as one JSON object on stdout"
    )
    parser.add_argument(
        "-q",
        "--quiet",
        action="store_true",
        default=argparse.SUPPRESS,  # keeps star -q retarget's value
        help="print nothing but errors",
    )


@dataclass(frozen=True)
class ClipSummary:
    """What one retargeted clip was. Pen in %, Curv in m/s² (None without --metrics); the
    foot figures in cm and cm/s (``FootReport``; None where undefined: no contact)."""

    clip: str
    frames: int
    fps: float
    duration_s: float
    target: str
    method: str
    seconds: float
    outputs: tuple[str, ...]
    root: str = DEFAULT_ROOT
    feet: str | None = None
    foot_skate_cm_s: float | None = None
    floor_pen_cm: float | None = None
    floor_pen_max_cm: float | None = None
    floor_float_cm: float | None = None
    copy_pen_pct: float | None = None
    copy_curv: float | None = None
    pen_pct: float | None = None
    curv: float | None = None
    copy_self_contact_precision: float | None = None
    copy_self_contact_recall: float | None = None
    copy_self_contact_gap_cm: float | None = None
    self_contact_precision: float | None = None
    self_contact_recall: float | None = None
    self_contact_gap_cm: float | None = None


def summarise(
    motion: Motion,
    result: Motion,
    target: Character,
    method: str,
    seconds: float,
    outputs: list[Path],
    metrics: bool,
    *,
    root: str = DEFAULT_ROOT,
    feet: str | None = None,
    source: Character | None = None,
    self_contacts: bool = False,
    scorers: PenetrationScorers | None = None,
) -> ClipSummary:
    """The summary of one clip, its feet against ``motion``'s contacts; with ``metrics``,
    Copy is run too (with the same ``root`` and ``feet``) to compare against; with
    ``self_contacts`` too, both are scored against the self-contacts of ``motion`` on
    ``source`` (a proxy body if None). Pen is scored with ``scorers`` where given (the
    method's, whose memo holds what its guard scored)."""
    foot = motion_foot_report(result, target, motion_contacts(motion))
    scores = {}
    contacts: tuple[float | None, ...] = ()
    if metrics:
        copy = (
            result
            if method == "copy"
            else retarget(motion, None, target, "copy", root=root, feet=feet)
        )
        # Scored together: a pose the result shares with Copy is searched once.
        scorer = None if scorers is None else scorers(target)
        scores = score_motions(target, {"copy": copy, "result": result}, scorer=scorer)
        for clip in (copy, result) if self_contacts else ():
            kept = score_motion_self_contacts(motion, clip, target, source)
            contacts += (kept.precision, kept.recall, kept.gap_cm)
    return ClipSummary(
        motion.name,
        result.num_frames,
        result.fps,
        result.duration_s,
        target.name,
        method,
        seconds,
        tuple(str(p) for p in outputs),
        root,
        feet,
        *(None if math.isnan(x) else x for x in _foot_figures(foot)),
        *(
            (scores["copy"].pen_pct, _defined(scores["copy"].curv), scores["result"].pen_pct,
             _defined(scores["result"].curv)) if scores else (None,) * 4
        ),
        *contacts,
    )  # fmt: skip


def _defined(value: float) -> float | None:
    """None for an undefined figure (NaN: Curv of a clip under 3 frames)."""
    return None if math.isnan(value) else value


def _foot_figures(foot: FootReport) -> tuple[float, float, float, float]:
    return foot.skate_cm_s, foot.floor_pen_cm, foot.floor_pen_max_cm, foot.floor_float_cm


def _foot_text(summary: ClipSummary) -> str:
    """``FootReport.summary``'s wording, "-" where undefined."""
    nan = math.nan
    return FootReport(
        *(nan if x is None else x for x in (summary.foot_skate_cm_s, summary.floor_pen_cm,
                                            summary.floor_pen_max_cm, summary.floor_float_cm)),
        contact_frames=0,
    ).summary()  # fmt: skip


def print_summary(args: argparse.Namespace, summary: ClipSummary) -> None:
    """The line (or JSON object) on stdout, unless --quiet."""
    if getattr(args, "quiet", False):
        return
    if args.json:
        print(json.dumps(asdict(summary)))
        return
    line = (
        f"{summary.clip}: {count(summary.frames, 'frame')} at {summary.fps:g} fps"
        f" ({summary.duration_s:.2f} s) -> {summary.target} by {summary.method}"
        f" in {summary.seconds:.1f} s, root {summary.root}"
        f"{', feet locked' if summary.feet == 'lock' else ''}; {_foot_text(summary)}"
    )
    if summary.pen_pct is not None:
        line += f"; Pen {summary.copy_pen_pct:.2f} % (copy) -> {summary.pen_pct:.2f} %"
        if summary.curv is None:
            line += ", Curv - (under 3 frames)"
        else:
            line += f", Curv {summary.copy_curv:.2f} -> {summary.curv:.2f} m/s² (lower is better)"
    if summary.self_contact_recall is not None:
        line += (
            f"; self-contacts kept {_ratio(summary.copy_self_contact_recall)} (copy) ->"
            f" {_ratio(summary.self_contact_recall)}, precision"
            f" {_ratio(summary.copy_self_contact_precision)} ->"
            f" {_ratio(summary.self_contact_precision)}"
        )
    print(line + f"; wrote {', '.join(summary.outputs)}")


def _ratio(value: float | None) -> str:
    return "-" if value is None else f"{value:.2f}"
