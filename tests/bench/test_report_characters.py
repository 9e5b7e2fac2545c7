"""Per-target-character rows of the report: report.json's ``characters``, report.md's table and
pen_vs_build.png, on hand-made window results whose answers are known."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from tests.retarget._files import write_npz

from star_retarget.bench import (
    Evaluation,
    Pair,
    PairResult,
    WindowResult,
    compare_pen,
    report_json,
    summarize,
    summarize_characters,
    write_plots,
    write_report,
)
from star_retarget.data.humanoid import SLIM, STOUT, make_humanoid

CHARACTER_KEYS = {"Pen", "MSE_lc", "Curv", "windows", "windows_above_baseline"}


def _window(
    start: int, pen: float | None, mse_lc: float | None = None, curv: float = 5.0
) -> WindowResult:
    has_gt = mse_lc is not None
    return WindowResult(
        start, 2.0 * mse_lc if has_gt else None, mse_lc, mse_lc**2 if has_gt else None, pen,
        None if pen is None else np.array([pen]), np.full(22, curv), np.zeros((1, 3)),
    )  # fmt: skip


def _result(
    subset: str,
    target: Path,
    copy: list[WindowResult],
    gt: list[WindowResult] | None = None,
) -> PairResult:
    pair = Pair(subset, Path("a.bvh"), None, target, None if gt is None else Path("b.bvh"))
    source = [_window(w.start, None) for w in copy]
    return PairResult(pair, source, {"copy": copy, "gt": gt or []})  # no GT: no gt windows


def _results(folder: Path) -> list[PairResult]:
    """Tall in both subsets with GT, Broad without GT, XBot without GT nor Pen.

    copy vs gt on Tall: 0.30 > 0.20 and 0.40 > 0.10 are above, 0.10 = 0.10 is not: 2 of 5.
    """
    tall, broad, xbot = folder / "Tall.npz", folder / "Broad.npz", folder / "XBot.npz"
    return [
        _result(
            "A", tall,
            [_window(0, 0.10, 0.01, 5.0), _window(1, 0.30, 0.03, 7.0)],
            [_window(0, 0.20, 0.002), _window(1, 0.20, 0.002)],
        ),
        _result("A", broad, [_window(0, 0.05, None, 4.0)]),
        _result(
            "B", tall,
            [_window(0, 0.40, 0.02), _window(1, 0.10, 0.02), _window(2, 0.10, 0.04)],
            [_window(0, 0.10, 0.002), _window(1, 0.10, 0.002), _window(2, 0.20, 0.002)],
        ),
        _result("B", xbot, [_window(0, None, None, 9.0), _window(1, None, None, 3.0)]),
    ]  # fmt: skip


def test_characters_entries_have_exactly_the_contract_keys(tmp_path: Path) -> None:
    characters = report_json(_results(tmp_path), "copy", "gt")["characters"]
    assert list(characters) == ["Broad", "Tall", "XBot"]  # every target, by name
    for entry in characters.values():
        assert set(entry) == CHARACTER_KEYS
    tall, broad, xbot = characters["Tall"], characters["Broad"], characters["XBot"]
    assert tall["windows"] == 5 and tall["windows_above_baseline"] == 2
    assert tall["Pen"] == pytest.approx(20.0)  # percent: mean of .1 .3 .4 .1 .1
    assert tall["MSE_lc"] == pytest.approx(0.024)
    assert broad["MSE_lc"] is None and broad["windows_above_baseline"] is None  # no GT window
    assert xbot["Pen"] is None and xbot["MSE_lc"] is None  # excluded from Pen, no GT
    assert xbot["windows_above_baseline"] is None and xbot["Curv"] == pytest.approx(6.0)


def test_characters_pool_back_to_the_pooled_figures(tmp_path: Path) -> None:
    results = _results(tmp_path)
    characters = report_json(results, "copy", "gt")["characters"]
    average = summarize(results, "copy")[1]

    def weighted(key: str, weights: dict[str, int]) -> float:
        names = [n for n, e in characters.items() if e[key] is not None]
        total = sum(weights[n] for n in names)
        return sum(characters[n][key] * weights[n] for n in names) / total

    windows = {n: e["windows"] for n, e in characters.items()}
    gt_windows = {n: s.gt_windows for n, s in summarize_characters(results, "copy").items()}
    assert sum(windows.values()) == average.windows == 8
    # Pen is all-or-nothing per character (exclusion is per target), so windows weight it.
    assert weighted("Pen", windows) == pytest.approx(average.pen_pct)
    assert weighted("Curv", windows) == pytest.approx(average.curv)
    assert weighted("MSE_lc", gt_windows) == pytest.approx(average.mse_lc)


def test_a_method_against_itself_is_never_above(tmp_path: Path) -> None:
    results = _results(tmp_path)
    itself = report_json(results, "copy", "copy")["characters"]
    assert {n: e["windows_above_baseline"] for n, e in itself.items()} == {
        "Broad": 0, "Tall": 0, "XBot": None,  # XBot has no Pen to compare
    }  # fmt: skip
    alone = report_json(results, "copy")["characters"]
    assert all(e["windows_above_baseline"] is None for e in alone.values())  # no baseline
    assert compare_pen(results, "copy", "copy")["Tall"].ratio == pytest.approx(1.0)


def test_report_md_has_a_row_per_character_and_each_json_its_characters(tmp_path: Path) -> None:
    results = _results(tmp_path)
    write_report(Evaluation(results, ["copy", "gt"], "a title"), tmp_path, baseline="gt")
    markdown = (tmp_path / "report.md").read_text(encoding="utf-8")
    assert "## Per target character (copy, pooled)" in markdown
    # gt's Pen on Tall: mean of .2 .2 .1 .1 .2 = 16 %, so the ratio is 20 / 16.
    assert "| Tall | 5 | 20.00 | 16.00 | 1.25 | 2 of 5 | 0.0240 | 5.40 |" in markdown
    assert "| Broad | 1 | 5.00 | – | – | – | – | 4.00 |" in markdown
    assert "| XBot | 2 | – | – | – | – | – | 6.00 |" in markdown
    report = json.loads((tmp_path / "report.json").read_text(encoding="utf-8"))
    assert report["characters"]["Tall"]["windows_above_baseline"] == 2
    gt = json.loads((tmp_path / "report_gt.json").read_text(encoding="utf-8"))
    assert list(gt["characters"]) == ["Tall"]  # gt has windows only where there is GT
    assert set(gt["characters"]["Tall"]) == CHARACTER_KEYS
    assert gt["characters"]["Tall"]["Pen"] == pytest.approx(16.0)


def test_pen_vs_build_is_written_with_a_baseline_only(tmp_path: Path) -> None:
    slim = write_npz(make_humanoid(SLIM), tmp_path / "Slim.npz")
    stout = write_npz(make_humanoid(STOUT), tmp_path / "Stout.npz")
    results = [
        _result("A", slim, [_window(0, 0.10, 0.01)], [_window(0, 0.20, 0.0)]),
        _result("A", stout, [_window(0, 0.30, 0.01)], [_window(0, 0.20, 0.0)]),
        _result("A", tmp_path / "XBot.npz", [_window(0, None)]),  # no ratio: not loaded
    ]
    without = tmp_path / "without"
    without.mkdir()
    assert "pen_vs_build.png" not in {p.name for p in write_plots(results, ["copy"], without)}
    assert not (without / "pen_vs_build.png").exists()
    written = write_plots(results, ["copy", "gt"], tmp_path, baseline="gt")
    assert tmp_path / "pen_vs_build.png" in written
    assert (tmp_path / "pen_vs_build.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_one_pair_is_one_pair(tmp_path: Path) -> None:
    # Issue 34: "(1 pairs)".
    results = [_result("A", tmp_path / "Tall.npz", [_window(0, 0.10, 0.01)])]
    write_report(Evaluation(results, ["copy"], "a title"), tmp_path)
    assert "## A (1 pair)" in (tmp_path / "report.md").read_text(encoding="utf-8")
