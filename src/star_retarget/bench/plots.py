"""Pictures of a benchmark run: per-frame penetration, a joint trajectory, Pen against build.

The first two show one window, the one where ``methods[0]`` penetrates most (the window a
person would want to look at first), with every method and the source on the same axes. The
third puts each target character's Pen ratio against a baseline (``paired.compare_pen``) over
its build (``data.build.build_index``), to show whether a method's change in Pen follows the
body's girth.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from ..core import CANONICAL_JOINTS
from ..data.build import build_index
from ..io import load_character
from ..io._atomic import atomic_write
from .paired import compare_pen
from .runner import TRAJECTORY_JOINT, PairResult

__all__ = ["write_plots"]


def _worst_window(results: Sequence[PairResult], method: str) -> tuple[PairResult, int] | None:
    best, best_pen = None, -1.0
    for result in results:
        for i, window in enumerate(result.methods.get(method, [])):
            if window.pen is not None and window.pen > best_pen:
                best, best_pen = (result, i), window.pen
    if best is None:  # no Pen anywhere (all targets excluded): show the first window
        best = next(((r, 0) for r in results if r.methods.get(method)), None)
    return best


def _save(figure, path: Path) -> None:
    with atomic_write(path, "wb") as stream:
        figure.savefig(stream, format="png", dpi=110)


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")  # files only, no display
    import matplotlib.pyplot as plt

    return plt


def _window_plots(results: Sequence[PairResult], methods: Sequence[str], out: Path) -> list[Path]:
    """penetration_per_frame.png and trajectory.png of ``methods[0]``'s worst window."""
    plt = _pyplot()
    chosen = _worst_window(results, methods[0])
    if chosen is None:
        return []
    result, index = chosen
    start = result.methods[methods[0]][index].start
    pair = result.pair
    clip = pair.source_motion.name.removesuffix(".gz").removesuffix(".bvh")
    source_name = f"{pair.source_motion.parent.name}/{clip}"
    label = f"{source_name} -> {pair.target_character.stem}, frames {start}+"
    written = []

    windows = {
        m: next((w for w in result.methods.get(m, []) if w.start == start), None) for m in methods
    }
    figure, axes = plt.subplots(figsize=(8, 3.5))
    for name, window in windows.items():
        if window is not None and window.pen_per_frame is not None:
            axes.plot(
                start + np.arange(len(window.pen_per_frame)), 100 * window.pen_per_frame, label=name
            )
    axes.set_xlabel("frame")
    axes.set_ylabel("limb vertices inside the body (%)")
    axes.set_title(f"Penetration per frame: {label}", fontsize=9)
    axes.legend()
    figure.tight_layout()
    written.append(out / "penetration_per_frame.png")
    _save(figure, written[-1])
    plt.close(figure)

    source = next(w for w in result.source if w.start == start)
    figure, axes = plt.subplots(3, 1, figsize=(8, 6), sharex=True)
    frames = start + np.arange(len(source.trajectory_cm))
    for name, window in [("source", source), *windows.items()]:
        if window is None:
            continue
        for k, axis in enumerate("xyz"):
            axes[k].plot(frames, window.trajectory_cm[:, k], label=name)
            axes[k].set_ylabel(f"{axis} (cm)")
    axes[0].set_title(f"{CANONICAL_JOINTS[TRAJECTORY_JOINT]} local trajectory: {label}", fontsize=9)
    axes[0].legend(fontsize=8)
    axes[-1].set_xlabel("frame")
    figure.tight_layout()
    written.append(out / "trajectory.png")
    _save(figure, written[-1])
    plt.close(figure)
    return written


def _pen_vs_build(
    results: Sequence[PairResult], method: str, baseline: str, out: Path
) -> list[Path]:
    """pen_vs_build.png: per target character, Pen ratio against the baseline over build."""
    plt = _pyplot()
    comparisons = compare_pen(results, method, baseline)
    if not comparisons:
        return []
    paths = {r.pair.target_name: r.pair.target_character for r in results}
    ratios = {name: c.ratio for name, c in comparisons.items() if c.ratio is not None}
    figure, axes = plt.subplots(figsize=(7, 4.5))
    for name, ratio in ratios.items():
        build = build_index(load_character(paths[name]))
        axes.scatter(build, ratio, color="C0")
        axes.annotate(name, (build, ratio), xytext=(4, 4), textcoords="offset points", fontsize=8)
    axes.axhline(1.0, color="grey", linestyle="--", linewidth=0.8)  # Pen unchanged
    missing = [name for name in comparisons if name not in ratios]
    if missing:  # no window with both Pens (excluded, no GT, --no-pen), or a baseline Pen of 0
        note = "no ratio: " + ", ".join(missing)
        axes.text(0.01, 0.01, note, transform=axes.transAxes, fontsize=7, color="grey")
    axes.set_xlabel("build index (mean radius of torso and limbs / height)")
    axes.set_ylabel(f"Pen {method} / Pen {baseline} (same windows)")
    axes.set_title(f"Pen change against build, per target character: {method} vs {baseline}")
    figure.tight_layout()
    path = out / "pen_vs_build.png"
    _save(figure, path)
    plt.close(figure)
    return [path]


def write_plots(
    results: Sequence[PairResult],
    methods: Sequence[str],
    out_dir: str | os.PathLike,
    baseline: str | None = None,
) -> list[Path]:
    """Write penetration_per_frame.png and trajectory.png into ``out_dir``, and with a
    baseline pen_vs_build.png (``methods[0]``'s Pen over ``baseline``'s per target).

    Returns:
        the written paths (none if no method has a window).
    """
    out = Path(out_dir)
    written = _window_plots(results, methods, out)
    if baseline is not None:
        written += _pen_vs_build(results, methods[0], baseline, out)
    return written
