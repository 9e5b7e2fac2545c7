"""Pool the windows.csv of several ``star evaluate`` runs (e.g. one per subset, run in parallel).

Run: python benchmarks/pool_windows.py OUT1/windows.csv OUT2/windows.csv ...
Prints, per method, the means pooled over every window (Decision 5: MSE / MSE_lc over GT
windows, Pen over Pen windows, Curv over all) and per subset: the same numbers report.md
gives for a single run over all subsets.
"""

from __future__ import annotations

import csv
import sys
from collections import defaultdict

import numpy as np


def _mean(metrics: dict[str, list[float]], name: str, scale: float) -> str:
    values = metrics.get(name)
    return f"{scale * np.mean(values):.4f}" if values else "–"


def main(paths: list[str]) -> None:
    values: dict[tuple[str, str], dict[str, list[float]]] = defaultdict(lambda: defaultdict(list))
    pairs: dict[tuple[str, str], set] = defaultdict(set)
    for path in paths:
        with open(path, newline="", encoding="utf-8") as stream:
            for row in csv.DictReader(stream):
                for key in ((row["method"], row["subset"]), (row["method"], "average")):
                    pairs[key].add((row["source_motion"], row["target_character"]))
                    for metric in ("mse", "mse_lc", "pen", "curv"):
                        if row[metric]:
                            values[key][metric].append(float(row[metric]))
    print("| method | subset | MSE | MSE_lc | Pen % | Curv | pairs | windows |")
    print("|---|---|---|---|---|---|---|---|")
    for (method, subset), metrics in sorted(
        values.items(), key=lambda kv: (kv[0][1] == "average", kv[0])
    ):
        mse, mse_lc, pen, curv = (
            _mean(metrics, name, scale)
            for name, scale in (("mse", 1), ("mse_lc", 1), ("pen", 100), ("curv", 1))
        )
        print(
            f"| {method} | {subset} | {mse} | {mse_lc} | {pen} | {curv} "
            f"| {len(pairs[method, subset])} | {len(metrics['curv'])} |"
        )


if __name__ == "__main__":
    main(sys.argv[1:])
