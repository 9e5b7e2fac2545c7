"""star_optimize's two acceptance sets side by side, over settings: where both lines hold.

Issue 14 asks star_optimize for two things measured on different clips: on the 10 deeply
penetrating clips of ``benchmarks/optimize_clips.py``, Pen and MSE_lc at least as good as
optimize's; on a seeded slice of every subset (``star evaluate --max-pairs 2``: ordinary
clips), Pen at most half of Copy's, pooled. A setting that moves along the Pen / MSE_lc
trade-off helps one line and hurts the other, so this script runs both for each setting and
plots one against the other: the 10 clips' MSE_lc / Copy (x) and the slice's Pen / Copy (y),
with the box where both lines hold (x at most the first setting's, y <= 0.5).

Each setting is ``METHOD`` or ``METHOD:NAME=KEY=VALUE,KEY=VALUE`` (``OptimizeConfig`` fields
over the method's defaults). The first setting is the baseline whose 10-clip MSE_lc bounds the
box (optimize's default). Runs the two existing commands per setting, each into its own
folder (a folder with results is reused, so an interrupted sweep resumes), and writes
OUT/front.csv and OUT/front.png.

    python benchmarks/star_optimize_front.py --clips runs/optimize/clips.json --out runs/front
        --setting optimize --setting star_optimize
        --setting star_optimize:l10=lambda_lp=10,steps=60,min_steps=60,refresh_every=20
"""

from __future__ import annotations

import argparse
import csv
import json
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SLICE_PAIRS = 2  # --max-pairs of the slice: 8 pairs, 52 windows of the packaged benchmark


@dataclass(frozen=True)
class Setting:
    method: str
    name: str
    options: tuple[str, ...]  # KEY=VALUE

    @classmethod
    def parse(cls, text: str) -> Setting:
        method, _, rest = text.partition(":")
        if not rest:
            return cls(method, f"{method}:default", ())
        name, _, options = rest.partition("=")
        return cls(method, f"{method}:{name}", tuple(o for o in options.split(",") if o))

    @property
    def folder(self) -> str:
        return self.name.replace(":", "_").replace("/", "_")


def _run(command: list[str], log: Path) -> None:
    print("$", " ".join(command), flush=True)
    with log.open("w") as out:
        if subprocess.run(command, stdout=out, stderr=subprocess.STDOUT, cwd=ROOT).returncode:
            sys.exit(f"failed; see {log}")


def ten_clips(setting: Setting, clips: Path, out: Path) -> dict[str, float]:
    """Pen / Copy, MSE_lc / Copy and seconds per clip on the 10 clips."""
    if not (out / "results.json").is_file():
        out.mkdir(parents=True, exist_ok=True)
        sets = [a for o in setting.options for a in ("--set", o)]
        command = [sys.executable, str(ROOT / "benchmarks" / "optimize_clips.py")]
        command += ["--clips", str(clips), "--out", str(out), "--method", setting.method, *sets]
        _run(command, out / "log.txt")
    result = json.loads((out / "results.json").read_text())[0]
    return {
        "clips_pen": result["pen_opt"] / result["pen_copy"],
        "clips_mse_lc": result["mse_opt"] / result["mse_copy"],
        "clips_seconds": result["seconds"],
    }


def slice_windows(setting: Setting, out: Path) -> dict[str, float]:
    """Pooled Pen / Copy, MSE_lc / Copy (the reports' own pooling) and the windows above Copy's
    Pen on the slice."""
    if not (out / "windows.csv").is_file():
        options = [a for o in setting.options for a in ("--option", o)]
        command = [sys.executable, "-m", "star_retarget", "evaluate", "--method", setting.method]
        command += [*options, "--baseline", "copy", "--max-pairs", str(SLICE_PAIRS)]
        command += ["--no-plots", "--views", "0"]
        out.mkdir(parents=True, exist_ok=True)
        _run([*command, "--out", str(out)], out.parent / "slice_log.txt")
    pooled = json.loads((out / "report.json").read_text())["average"]
    copy_pooled = json.loads((out / "report_copy.json").read_text())["average"]
    pen: dict[str, dict[tuple[str, ...], float]] = {setting.method: {}, "copy": {}}
    with (out / "windows.csv").open() as f:
        for row in csv.DictReader(f):
            if row["method"] in pen and row["pen"]:
                key = (row["source_motion"], row["target_character"], row["start"])
                pen[row["method"]][key] = float(row["pen"])
    method, copy = pen[setting.method], pen["copy"]
    return {
        "slice_pen": pooled["Pen"] / copy_pooled["Pen"],
        "slice_mse_lc": pooled["MSE_lc"] / copy_pooled["MSE_lc"],
        "slice_windows": len(method),
        "slice_above_copy": sum(method[k] > copy[k] for k in method),
    }


def plot(rows: list[dict], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 5))
    bound = rows[0]["clips_mse_lc"]
    x = [r["clips_mse_lc"] for r in rows]
    y = [r["slice_pen"] for r in rows]
    low_x, low_y = min(x + [bound]) - 0.005, min(y + [0.5]) - 0.02
    ax.fill_between([low_x, bound], low_y, 0.5, color="tab:green", alpha=0.15, lw=0)
    ax.text(low_x + 0.001, low_y + 0.005, "both lines hold", color="tab:green", fontsize=8)
    for row, xi, yi in zip(rows, x, y, strict=True):
        ax.plot(xi, yi, "s" if row["method"] == "optimize" else "o", color="k")
        label = f"{row['setting']} ({row['clips_seconds']:.1f} s per clip)"
        ax.annotate(label, (xi, yi), fontsize=7, xytext=(4, 3), textcoords="offset points")
    ax.set_xlim(low_x, max(x) + 0.35 * (max(x) - low_x))  # room for the labels
    ax.axvline(bound, ls="--", c="tab:green", lw=0.8)
    ax.axhline(0.5, ls="--", c="tab:green", lw=0.8)
    ax.set_xlabel("10 clips: MSE_lc / Copy (left is better)")
    ax.set_ylabel("slice of every subset: Pen / Copy (lower is better)")
    ax.set_title("The 10-clip MSE_lc line against the slice's Pen line (squares: optimize)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--clips", type=Path, required=True, help="clips.json of optimize_clips")
    parser.add_argument("--out", type=Path, default=Path("runs/front"))
    parser.add_argument("--setting", action="append", required=True, help="METHOD[:NAME=K=V,...]")
    args = parser.parse_args()
    settings = [Setting.parse(s) for s in args.setting]
    rows = []
    for setting in settings:
        folder = args.out / setting.folder
        row = {"setting": setting.name, "method": setting.method}
        row["options"] = " ".join(setting.options)
        row |= ten_clips(setting, args.clips.resolve(), (folder / "clips").resolve())
        row |= slice_windows(setting, (folder / "slice").resolve())
        rows.append(row)
        print(
            f"{setting.name}: 10 clips Pen {row['clips_pen']:.3f} MSE_lc {row['clips_mse_lc']:.3f}"
            f" ({row['clips_seconds']:.1f} s per clip); slice Pen {row['slice_pen']:.3f}"
            f" MSE_lc {row['slice_mse_lc']:.3f}, {row['slice_above_copy']} of"
            f" {row['slice_windows']} windows above Copy",
            flush=True,
        )
    with (args.out / "front.csv").open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    plot(rows, args.out / "front.png")
    print(f"wrote {args.out / 'front.csv'} and {args.out / 'front.png'}")


if __name__ == "__main__":
    main()
