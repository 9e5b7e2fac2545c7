"""``star evaluate``'s report.html: Table 1, the plots, the worst windows rendered and viewed.

The worst windows are those where ``methods[0]`` penetrates most (one per pair at most, so
one bad clip does not fill the list). Each gets a still of its most penetrating frame
(``render.video``) and a viewer folder (``render.viewer``): the source on its own character
(when it has a mesh), then every method on the target, re-posed on each character's own bind
skeleton, so a panel's Pen can differ slightly from the runner's (which skins the target
with gamma_B, Decision 5).
"""

from __future__ import annotations

import html
import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from ..bench.report import SOURCE_ROW, Evaluation, Summary, summarize
from ..bench.runner import GT_METHOD, PairResult
from ..io import load_character, load_motion
from ..io._atomic import atomic_write
from ..retarget import retarget
from .raster import gl_unavailable
from .scene import SOURCE_LABEL, Panel, pose_panel
from .video import render_file
from .viewer import write_viewer

__all__ = ["write_html_report"]

_STILL_SIZE = (400, 300)


def _cell(value: float | None, digits: int) -> str:
    return "–" if value is None or not np.isfinite(value) else f"{value:.{digits}f}"


def _table(results: Sequence[PairResult], methods: Sequence[str]) -> str:
    rows = []
    for name in [SOURCE_ROW, *methods]:
        s: Summary = summarize(results, name)[1]
        values = (
            ("–", "–", "–") if name == SOURCE_ROW
            else (_cell(s.mse, 4), _cell(s.mse_lc, 4), _cell(s.pen_pct, 2))
        )  # fmt: skip
        cells = "".join(f"<td>{v}</td>" for v in (*values, _cell(s.curv, 2), s.windows))
        rows.append(f"<tr><th>{html.escape(name)}</th>{cells}</tr>")
    head = (
        "<tr><th></th><th>MSE</th><th>MSE_lc</th><th>Pen %</th><th>Curv</th><th>windows</th></tr>"
    )
    return f"<table>{head}{''.join(rows)}</table>"


def _worst(results: Sequence[PairResult], method: str, count: int) -> list[tuple[PairResult, int]]:
    """(result, window index) of the ``count`` most penetrating windows, one per pair."""
    best = []
    for result in results:
        windows = [(w.pen, i) for i, w in enumerate(result.methods.get(method, [])) if w.pen]
        if windows:
            pen, index = max(windows)
            best.append((pen, index, result))
    best.sort(key=lambda item: -item[0])
    return [(result, index) for _, index, result in best[:count]]


def _panels(
    result: PairResult,
    start: int,
    num_frames: int,
    methods: Sequence[str],
    checkpoint: str | os.PathLike | None,
) -> list[Panel]:
    pair = result.pair
    clip = load_motion(pair.source_motion).slice(start, start + num_frames)
    source = None if pair.source_character is None else load_character(pair.source_character)
    target = load_character(pair.target_character)
    panels = [] if source is None else [pose_panel(SOURCE_LABEL, source, clip)]
    for method in methods:
        if method == GT_METHOD:
            if pair.gt_motion is not None:
                gt = load_motion(pair.gt_motion).slice(start, start + num_frames)
                panels.append(pose_panel(GT_METHOD, target, gt))
            continue
        panels.append(
            pose_panel(method, target, retarget(clip, source, target, method, checkpoint))
        )
    return panels


def _window_section(
    k: int,
    result: PairResult,
    index: int,
    methods: Sequence[str],
    out: Path,
    checkpoint: str | os.PathLike | None,
    can_render: bool,
) -> str:
    window = result.methods[methods[0]][index]
    pair = result.pair
    clip = pair.source_motion.name.removesuffix(".gz").removesuffix(".bvh")
    title = (
        f"{k + 1}. {pair.source_motion.parent.name}/{clip} → {pair.target_character.stem},"
        f" frames {window.start}–{window.start + len(window.pen_per_frame) - 1}:"
        f" {methods[0]} Pen {100 * window.pen:.1f} %"
    )
    folder = Path("views") / f"{k + 1}"
    panels = _panels(result, window.start, len(window.pen_per_frame), methods, checkpoint)
    write_viewer(panels, out / folder / "viewer")
    frame = int(np.argmax(next(p for p in panels if p.label == methods[0]).pen))
    body = f'<p><a href="{folder}/viewer/index.html">open in the viewer</a></p>'
    if can_render:
        still = folder / "still.png"
        render_file([p.at([frame]) for p in panels], out / still, panel_size=_STILL_SIZE)
        body += f'<img src="{still}" alt="frame {window.start + frame}">'
    return f"<h3>{html.escape(title)}</h3>{body}"


def write_html_report(
    evaluation: Evaluation,
    out_dir: str | os.PathLike,
    *,
    num_worst: int = 5,
    checkpoint: str | os.PathLike | None = None,
) -> list[Path]:
    """Write report.html, and for the worst windows views/K/still.png and views/K/viewer/.

    Args:
        evaluation: the run's results, methods, title and notes (as ``write_report``).
        out_dir: the report folder (the plots, if written there, are shown).
        num_worst: how many of ``methods[0]``'s most penetrating windows to show.
        checkpoint: for methods that need one.
    Returns:
        the written paths (report.html and each window's folder).
    """
    results, methods = evaluation.results, evaluation.methods
    out = Path(out_dir)
    reason = gl_unavailable() if num_worst else None
    parts = [f"<h1>{html.escape(evaluation.title)}</h1>"]
    parts += [f"<p>{html.escape(note)}</p>" for note in evaluation.notes]
    parts += ["<h2>Average (pooled over all windows)</h2>", _table(results, methods)]
    for plot in ("penetration_per_frame.png", "trajectory.png", "pen_vs_build.png"):
        if (out / plot).is_file():
            parts.append(f'<p><img src="{plot}" alt="{plot}"></p>')
    worst = _worst(results, methods[0], num_worst)
    written = [out / "report.html"]
    if worst:
        parts.append(
            f"<h2>The {len(worst)} windows where {html.escape(methods[0])} penetrates most</h2>"
        )
        if reason is not None:
            parts.append(f"<p>No stills: {html.escape(reason)}</p>")
        for k, (result, index) in enumerate(worst):
            parts.append(
                _window_section(k, result, index, methods, out, checkpoint, reason is None)
            )
            written.append(out / "views" / f"{k + 1}")
    style = (
        "body{font:14px system-ui,sans-serif;margin:2em;max-width:1400px}"
        "table{border-collapse:collapse}td,th{border:1px solid #ccc;padding:3px 8px}"
        "td{text-align:right}img{max-width:100%}"
    )
    page = (
        '<!doctype html><html lang="en"><head><meta charset="utf-8">'
        f"<title>{html.escape(evaluation.title)}</title><style>{style}</style></head>"
        f"<body>{''.join(parts)}</body></html>\n"
    )
    with atomic_write(written[0], "w") as stream:
        stream.write(page)
    return written
