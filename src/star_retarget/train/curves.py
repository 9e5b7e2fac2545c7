"""The loss curves of a run folder as one PNG (every term of log.csv, validation Pen)."""

from __future__ import annotations

import csv
import os
from pathlib import Path

from ..io import atomic_write

__all__ = ["plot_curves"]


def _read(path: Path) -> list[dict[str, str]]:
    if not path.is_file():
        return []
    with path.open(newline="", encoding="utf-8") as stream:
        return list(csv.DictReader(stream))


def plot_curves(run: str | os.PathLike, out: str | os.PathLike | None = None) -> Path:
    """Plot ``RUN/log.csv`` (each loss term, a 50-step moving mean) and ``RUN/val.csv``.

    Returns:
        The PNG written, ``RUN/curves.png`` by default.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    run = Path(run)
    out = Path(out) if out is not None else run / "curves.png"
    rows, val = _read(run / "log.csv"), _read(run / "val.csv")
    terms = [k for k in ("loss", "con", "lp", "tc", "j", "twist", "rec") if rows and rows[0].get(k)]
    fig, axes = plt.subplots(1, len(terms) + 1, figsize=(3.2 * (len(terms) + 1), 3.0))
    steps = [int(r["step"]) for r in rows]
    for ax, key in zip(axes, terms, strict=False):
        values = [float(r[key]) for r in rows]
        smooth = []
        for i in range(len(values)):
            recent = values[max(0, i - 49) : i + 1]
            smooth.append(sum(recent) / len(recent))
        ax.plot(steps, values, lw=0.3, alpha=0.4)
        ax.plot(steps, smooth, lw=1.2)
        ax.set_yscale("log")
        ax.set_title("L_all" if key == "loss" else f"L_{key}")
        ax.set_xlabel("step")
    ax = axes[-1]
    if val:
        ax.plot([int(r["step"]) for r in val], [float(r["pen_pct"]) for r in val], "o-")
    ax.set_title("validation Pen %")
    ax.set_xlabel("step")
    fig.tight_layout()
    with atomic_write(out, "wb") as stream:
        fig.savefig(stream, format="png", dpi=80)
    plt.close(fig)
    return out
