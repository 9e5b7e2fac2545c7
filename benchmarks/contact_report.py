"""Self-contacts kept, Pen and MSE_lc of several rows, pooled over chosen windows.

Reads the windows.csv of ``star evaluate --self-contacts`` runs and pools, over the windows
every row has (and, with ``--windows``, only those listed there, e.g. by
``benchmarks/contact_windows.py``): the source's contact events, the recall and precision of
contacts pooled over events (as report.json pools them), the mean Pen % and MSE_lc over the
windows, and how many windows end with Pen above the ``--reference`` row's. Per group: pooled,
per subset, per target character.

    python benchmarks/contact_report.py copy=RUN:copy gt=RUN:gt opt=RUN2:optimize ... \\
        [--windows runs/contact_windows/windows.csv] [--reference copy]
"""

from __future__ import annotations

import argparse
import csv
import statistics
from pathlib import Path

from compare_windows import Key, groups, read_rows, window_key


def _rows(folder: Path, method: str) -> dict[Key, dict[str, str]]:
    rows = read_rows(folder, method)
    if not rows:
        raise SystemExit(f"{folder}: no {method!r} rows")
    if not any(r["self_contacts"] for r in rows.values()):
        raise SystemExit(f"{folder}: no self-contact columns (run with --self-contacts)")
    return rows


def _pooled(rows: dict[Key, dict[str, str]], keys: list[Key]) -> tuple[str, str, str, str]:
    """(recall, precision, mean Pen %, mean MSE_lc) over the windows ``keys``."""
    events = kept = target = 0.0
    for key in keys:
        row = rows[key]
        source_events = float(row["self_contacts"] or 0)
        if source_events and row["self_contact_recall"]:
            events += source_events
            kept += float(row["self_contact_recall"]) * source_events
            if row["self_contact_precision"] and float(row["self_contact_precision"]):
                target += (
                    float(row["self_contact_recall"])
                    * source_events
                    / float(row["self_contact_precision"])
                )
    pens = [100.0 * float(rows[k]["pen"]) for k in keys if rows[k]["pen"]]  # a fraction there
    mses = [float(rows[k]["mse_lc"]) for k in keys if rows[k]["mse_lc"]]
    return (
        f"{kept / events:.3f}" if events else "–",
        f"{kept / target:.3f}" if target else "–",
        f"{statistics.fmean(pens):.2f}" if pens else "–",
        f"{statistics.fmean(mses):.4f}" if mses else "–",
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("runs", nargs="+", metavar="NAME=DIR:METHOD")
    parser.add_argument("--windows", type=Path, help="a windows list (contact_windows.py)")
    parser.add_argument("--reference", default="copy", help="the row Pen is compared with")
    args = parser.parse_args()
    runs = {}
    for spec in args.runs:
        name, _, where = spec.partition("=")
        folder, _, method = where.rpartition(":")
        runs[name] = _rows(Path(folder), method)
    if args.reference not in runs:
        raise SystemExit(f"--reference {args.reference!r} is not one of {', '.join(runs)}")
    keys = sorted(set.intersection(*(set(rows) for name, rows in runs.items() if name != "gt")))
    if args.windows is not None:
        with args.windows.open(newline="", encoding="utf-8") as stream:
            listed = {window_key(r) for r in csv.DictReader(stream)}
        keys = [k for k in keys if k in listed]
    reference = runs[args.reference]
    print(f"{len(keys)} windows; per row: recall, precision, Pen %, MSE_lc, windows with Pen "
          f"above {args.reference}'s (gt: its windows with GT only)\n")  # fmt: skip
    print("| group | windows | source events | " + " | ".join(runs) + " |")
    print("|---|---|---|" + "---|" * len(runs))
    for label, members in groups(keys).items():
        events = sum(int(float(reference[k]["self_contacts"] or 0)) for k in members)
        cells = []
        for rows in runs.values():
            present = [k for k in members if k in rows]
            above = sum(bool(rows[k]["pen"]) and bool(reference[k]["pen"])
                        and float(rows[k]["pen"]) > float(reference[k]["pen"])
                        for k in present)  # fmt: skip
            cells.append(" / ".join(_pooled(rows, present)) + f" / {above}")
        print(f"| {label} | {len(members)} | {events} | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()
