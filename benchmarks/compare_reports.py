"""One table of `star evaluate` reports against one run's Copy and GT rows.

Each REPORT is the output folder of `star evaluate --method M ... --out DIR` on the same
pairs; BASE is a folder of a run with `--baseline copy --baseline gt` (its report_copy.json,
report_gt.json and windows.csv). Prints, per report: the pooled Pen / Copy, MSE_lc / Copy and
Curv / GT, each subset's and each target character's Pen / Copy and MSE_lc / Copy (all read
from the reports' JSON, pooled as `star evaluate` pools them), and the windows whose Pen
ends above Copy's on the same window (the one figure that needs two runs' windows.csv).

    python benchmarks/compare_reports.py --base reports/v2 NAME=DIR[:METHOD] ...

METHOD is the method of DIR's rows (default star): its report.json, or report_METHOD.json.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
from pathlib import Path

Key = tuple[str, str, str, str]


def _report(folder: Path, method: str) -> dict:
    """The report.json of ``method`` in ``folder`` (report.json, else report_METHOD.json)."""
    for name in ("report.json", f"report_{method}.json"):
        path = folder / name
        if path.is_file():
            report = json.loads(path.read_text(encoding="utf-8"))
            if report["method"] == method:
                return report
    raise SystemExit(f"{folder}: no report of method {method!r}")


def _pens(folder: Path, method: str) -> dict[Key, float]:
    """(subset, source, target, start) -> Pen of each of ``method``'s windows that has one."""
    with (folder / "windows.csv").open(newline="") as stream:
        return {
            (row["subset"], row["source_motion"], row["target_character"], row["start"]):
            float(row["pen"])
            for row in csv.DictReader(stream)
            if row["method"] == method and row["pen"]
        }  # fmt: skip


def _label(key: Key, group: str) -> str:
    """A window's subset, or its target character's name (the file stem, as the report)."""
    return key[0] if group == "subsets" else Path(key[2]).stem


def _ratio(a: float | None, b: float | None) -> str:
    if a is None or b is None or b == 0 or math.isnan(a) or math.isnan(b):
        return "–"
    return f"{a / b:.2f}"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--base", type=Path, required=True, help="report with copy and gt rows")
    parser.add_argument("reports", nargs="+", metavar="NAME=DIR[:METHOD]")
    args = parser.parse_args()
    copy, gt = _report(args.base, "copy"), _report(args.base, "gt")
    copy_pens = _pens(args.base, "copy")
    print("| row | Pen / Copy | MSE_lc / Copy | Curv / GT | windows Pen > Copy |")
    print("|---|---|---|---|---|")
    details = []
    for spec in args.reports:
        name, _, where = spec.partition("=")
        folder, _, method = where.partition(":")
        method = method or "star"
        report, pens = _report(Path(folder), method), _pens(Path(folder), method)
        compared = [k for k in pens if k in copy_pens]
        above = sum(pens[k] > copy_pens[k] for k in compared)
        mine, base = report["average"], copy["average"]
        print(f"| {name} | {_ratio(mine['Pen'], base['Pen'])} | "
              f"{_ratio(mine['MSE_lc'], base['MSE_lc'])} | "
              f"{_ratio(mine['Curv'], gt['average']['Curv'])} | {above} of "
              f"{len(compared)} ({100 * above / max(len(compared), 1):.1f} %) |")  # fmt: skip
        cells = []
        for group in ("subsets", "characters"):
            for label in sorted(report[group]):
                m, b = report[group][label], copy[group].get(label, {})
                in_group = [k for k in compared if _label(k, group) == label]
                n_above = sum(pens[k] > copy_pens[k] for k in in_group)
                cells.append(f"{label}: Pen {_ratio(m['Pen'], b.get('Pen'))}, "
                             f"MSE_lc {_ratio(m['MSE_lc'], b.get('MSE_lc'))}, "
                             f"above {n_above}/{len(in_group)}")  # fmt: skip
        details.append((name, cells))
    for name, cells in details:
        print(f"\n{name} (x Copy):\n  " + "\n  ".join(cells))


if __name__ == "__main__":
    main()
