"""One table of `star evaluate` reports against one run's Copy and GT rows.

Each REPORT is the output folder of `star evaluate --method M ... --out DIR` on the same
pairs; BASE is a folder whose windows.csv holds `copy` and `gt` rows (a run with
`--baseline copy --baseline gt`). Prints, per report: the pooled Pen / Copy, MSE_lc / Copy and
Curv / GT (Pen and Curv over all windows, MSE_lc over the GT windows, as `star evaluate`
pools them), each subset's Pen / Copy and MSE_lc / Copy, each target character's Pen / Copy
and MSE_lc / Copy, and the windows whose Pen ends above Copy's on the same window.

    python benchmarks/compare_reports.py --base reports/v2 NAME=DIR[:METHOD] ...

METHOD is the rows' method in DIR's windows.csv (default star).
"""

from __future__ import annotations

import argparse
import csv
import math
from collections import defaultdict
from pathlib import Path

Key = tuple[str, str, str, str]


def _windows(folder: Path, method: str) -> dict[Key, dict[str, float]]:
    """(subset, source, target, start) -> the window's numbers, for one method's rows."""
    rows = {}
    with (folder / "windows.csv").open(newline="") as stream:
        for row in csv.DictReader(stream):
            if row["method"] != method:
                continue
            key = (row["subset"], row["source_motion"], row["target_character"], row["start"])
            rows[key] = {
                k: float(row[k]) if row[k] else math.nan for k in ("mse_lc", "pen", "curv")
            }
    return rows


def _mean(values: list[float]) -> float:
    kept = [v for v in values if not math.isnan(v)]
    return sum(kept) / len(kept) if kept else math.nan


def _pool(rows: dict[Key, dict[str, float]], keys: list[Key]) -> dict[str, float]:
    return {m: _mean([rows[k][m] for k in keys]) for m in ("mse_lc", "pen", "curv")}


def _ratio(a: float, b: float) -> str:
    return "–" if math.isnan(a) or math.isnan(b) or b == 0 else f"{a / b:.2f}"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--base", type=Path, required=True, help="report with copy and gt rows")
    parser.add_argument("reports", nargs="+", metavar="NAME=DIR[:METHOD]")
    args = parser.parse_args()
    copy, gt = _windows(args.base, "copy"), _windows(args.base, "gt")
    keys = sorted(copy)
    subsets = sorted({k[0] for k in keys})
    characters = sorted({Path(k[2]).name.split(".")[0] for k in keys})
    copy_all = _pool(copy, keys)
    gt_all = _pool(gt, [k for k in keys if k in gt])
    print("| row | Pen / Copy | MSE_lc / Copy | Curv / GT | windows Pen > Copy |")
    print("|---|---|---|---|---|")
    details = []
    for spec in args.reports:
        name, _, where = spec.partition("=")
        folder, _, method = where.partition(":")
        rows = _windows(Path(folder), method or "star")
        if set(rows) != set(copy):
            raise SystemExit(f"{folder}: its {method or 'star'} windows are not the base's")
        pooled = _pool(rows, keys)
        compared = [
            k for k in keys if not math.isnan(rows[k]["pen"]) and not math.isnan(copy[k]["pen"])
        ]
        above = sum(rows[k]["pen"] > copy[k]["pen"] for k in compared)
        print(f"| {name} | {_ratio(pooled['pen'], copy_all['pen'])} | "
              f"{_ratio(pooled['mse_lc'], copy_all['mse_lc'])} | "
              f"{_ratio(pooled['curv'], gt_all['curv'])} | {above} of {len(compared)} "
              f"({100 * above / len(compared):.1f} %) |")  # fmt: skip
        groups: dict[str, list[Key]] = defaultdict(list)
        for k in keys:
            groups[k[0]].append(k)
            groups[Path(k[2]).name.split(".")[0]].append(k)
        cells = []
        for group in (*subsets, *characters):
            g = groups[group]
            mine, base = _pool(rows, g), _pool(copy, g)
            g_above = sum(rows[k]["pen"] > copy[k]["pen"] for k in g if k in compared)
            g_n = sum(k in compared for k in g)
            cells.append(f"{group}: Pen {_ratio(mine['pen'], base['pen'])}, "
                         f"MSE_lc {_ratio(mine['mse_lc'], base['mse_lc'])}, "
                         f"above {g_above}/{g_n}")  # fmt: skip
        details.append((name, cells))
    for name, cells in details:
        print(f"\n{name} (x Copy):\n  " + "\n  ".join(cells))


if __name__ == "__main__":
    main()
