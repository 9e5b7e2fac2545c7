"""benchmarks/star_optimize_front.py: its settings, its slice figures and its plot."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import pytest
from tests._benchmarks import benchmark_module


@pytest.fixture(scope="module")
def front():
    with benchmark_module("star_optimize_front") as module:
        yield module


def test_setting_names_method_and_options(front) -> None:
    plain = front.Setting.parse("optimize")
    assert (plain.method, plain.name, plain.options) == ("optimize", "optimize:default", ())
    named = front.Setting.parse("star_optimize:l10=lambda_lp=10,steps=60")
    assert named.method == "star_optimize"
    assert named.name == "star_optimize:l10"
    assert named.options == ("lambda_lp=10", "steps=60")
    assert named.folder == "star_optimize_l10"


def _windows_csv(folder: Path, rows: list[tuple[str, str, str, str]]) -> None:
    folder.mkdir(parents=True)
    with (folder / "windows.csv").open("w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(["method", "source_motion", "target_character", "start", "pen", "mse_lc"])
        for method, start, pen, mse_lc in rows:
            writer.writerow([method, "a.bvh.gz", "B.npz", start, pen, mse_lc])


def test_slice_reads_the_reports_and_counts_windows_above_copy(front, tmp_path: Path) -> None:
    _windows_csv(
        tmp_path / "slice",
        [
            ("source", "0", "", ""),  # Curv only: no Pen, no MSE_lc
            ("copy", "0", "0.20", "0.010"),
            ("copy", "120", "0.10", "0.030"),
            ("copy", "240", "0.05", ""),  # no GT: Pen only
            ("star_optimize", "0", "0.05", "0.012"),
            ("star_optimize", "120", "0.12", "0.030"),
            ("star_optimize", "240", "0.03", ""),
        ],
    )
    # The pooled figures are the reports' own (Pen over all windows, MSE_lc over those with GT).
    for name, pen, mse_lc in (("report", 0.20 / 3, 0.042 / 2), ("report_copy", 0.35 / 3, 0.02)):
        average = {"Pen": 100 * pen, "MSE_lc": mse_lc}
        (tmp_path / "slice" / f"{name}.json").write_text(json.dumps({"average": average}))
    setting = front.Setting.parse("star_optimize")
    got = front.slice_windows(setting, tmp_path / "slice")  # present: reused, not run
    assert got["slice_pen"] == pytest.approx(0.20 / 0.35)
    assert got["slice_mse_lc"] == pytest.approx(0.042 / 0.040)
    assert got["slice_windows"] == 3
    assert got["slice_above_copy"] == 1


def test_plot_writes_the_figure(front, tmp_path: Path) -> None:
    rows = [
        {"setting": "optimize:default", "method": "optimize", "clips_mse_lc": 1.055,
         "slice_pen": 0.496, "clips_seconds": 6.2},
        {"setting": "star_optimize:default", "method": "star_optimize", "clips_mse_lc": 1.068,
         "slice_pen": 0.471, "clips_seconds": 3.1},
    ]  # fmt: skip
    front.plot(rows, tmp_path / "front.png")
    assert (tmp_path / "front.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
