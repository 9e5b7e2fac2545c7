"""Methods compared window by window on the windows every run shares (a slice against a full run).

`compare_reports.py` reads the pooled figures of reports of the same pairs. A screening run on
a slice (`star evaluate ... --max-pairs 20`) has other pools, so this script pools again from
the windows.csv files, over the windows present in all of them: the mean Pen and MSE_lc of
each row over those windows (as `star evaluate` pools a subset: the mean over its windows),
divided by Copy's on the same windows, per subset and per target character, and the windows
whose Pen ends above Copy's.

    python benchmarks/compare_windows.py --base DIR NAME=DIR[:METHOD] ...

BASE is a run with a `copy` row (`--baseline copy`); its `star` row, if any, is shown as
`base`. METHOD is the method of DIR's rows (default star).
"""

from __future__ import annotations

import argparse
import csv
import statistics
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]  # star evaluate's relative paths start here
Key = tuple[str, str, str, str]
"""A window: (subset, source motion, target character, start), the paths resolved."""


def window_key(row: dict[str, str]) -> Key:
    """The window of a windows.csv row; paths resolved, so runs that wrote them relative and
    absolute (a ``--pairs`` run) still meet."""
    source, target = ((ROOT / row[c]).resolve() for c in ("source_motion", "target_character"))
    return row["subset"], str(source), str(target), row["start"]


def read_rows(folder: Path, method: str) -> dict[Key, dict[str, str]]:
    """The windows.csv rows of ``method`` in a ``star evaluate`` folder, by window."""
    if not (folder / "windows.csv").is_file():
        raise SystemExit(f"{folder}: no windows.csv (not a finished star evaluate folder)")
    with (folder / "windows.csv").open(newline="", encoding="utf-8") as stream:
        return {window_key(r): r for r in csv.DictReader(stream) if r["method"] == method}


def groups(keys: list[Key]) -> dict[str, list[Key]]:
    """The windows pooled, then per subset, then per target character."""
    grouped: dict[str, list[Key]] = {"pooled": keys}
    for key in keys:
        grouped.setdefault(key[0], []).append(key)
    for key in keys:
        grouped.setdefault(Path(key[2]).stem, []).append(key)
    return grouped


def _mean(rows: dict[Key, dict[str, str]], keys: list[Key], column: str) -> float | None:
    values = [float(rows[k][column]) for k in keys if rows[k][column]]
    return statistics.fmean(values) if values else None


def _ratio(a: float | None, b: float | None) -> str:
    return "–" if a is None or not b else f"{a / b:.2f}"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--base", type=Path, required=True, help="a run with a copy row")
    parser.add_argument("runs", nargs="+", metavar="NAME=DIR[:METHOD]")
    args = parser.parse_args()
    copy = read_rows(args.base, "copy")
    base = read_rows(args.base, "star")
    runs = {"base": base} if base else {}
    for spec in args.runs:
        name, _, where = spec.partition("=")
        folder, _, method = where.partition(":")
        runs[name] = read_rows(Path(folder), method or "star")
    keys = sorted(set(copy).intersection(*runs.values()))
    print(f"{len(keys)} windows in every run; Pen / Copy, MSE_lc / Copy, windows Pen > Copy\n")
    print("| group | windows | " + " | ".join(runs) + " |")
    print("|---|---|" + "---|" * len(runs))
    for label, members in groups(keys).items():
        pen_copy, mse_copy = _mean(copy, members, "pen"), _mean(copy, members, "mse_lc")
        with_pen = [k for k in members if copy[k]["pen"]]
        cells = []
        for rows in runs.values():
            above = sum(bool(rows[k]["pen"]) and float(rows[k]["pen"]) > float(copy[k]["pen"])
                        for k in with_pen)  # fmt: skip
            cells.append(f"{_ratio(_mean(rows, members, 'pen'), pen_copy)}, "
                         f"{_ratio(_mean(rows, members, 'mse_lc'), mse_copy)}, "
                         f"{above}/{len(with_pen)}")  # fmt: skip
        print(f"| {label} | {len(members)} | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()
