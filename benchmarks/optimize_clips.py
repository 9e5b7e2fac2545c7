"""Test-time optimisation on 10 real penetrating 120-frame clips with Mixamo ground truth.

Issue 6's acceptance setting: sources of another build than the target, where Mixamo's own
clip on the target is the ground truth: r2et_demo Ortiz -> Mousey, SAN Aj / Kaya -> Big_Vegas.

Selection (deterministic): every Ortiz -> Mousey clip in all its 120-frame windows, and every
SAN motion of Aj and Kaya -> Big_Vegas in its first window, are scored by Copy's Pen; the 5
most penetrating windows of each family (at most one per motion) are the 10 clips. The list is
written to OUT/clips.json and reused with --clips. ``--skip 5`` passes over each family's 5
most penetrating motions and takes the next 5: a held-out set of other motions, for settings
chosen on the first one.

Prints one row per clip (Copy, GT, optimize: Pen %, MSE_lc, Curv; seconds of the
optimisation) and the acceptance ratios, and with --sweep the Pen / MSE_lc / Curv means over a
grid of penetration weights (the trade-off curve), also saved as OUT/sweep.png.

    python benchmarks/optimize_clips.py --out runs/optimize [--clips runs/optimize/clips.json]
        [--sweep 3,10,30,100] [--set lambda_lp=30 --set steps=100] [--method star_optimize]
        [--skip 5] [--checkpoint MODEL.safetensors]
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
import torch

from star_retarget.bench.definition import Pair
from star_retarget.bench.runner import Runner
from star_retarget.config import parse_overrides
from star_retarget.core import CURVATURE_JOINTS
from star_retarget.errors import StarInputError
from star_retarget.retarget.methods import METHODS, RetargetRequest, build_method
from star_retarget.retarget.optimize import OptimizeConfig
from star_retarget.retarget.star import StarOptimizeConfig

DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "mixamo"
PER_FAMILY = 5


def _candidates() -> dict[str, list[tuple[Pair, list[int] | None]]]:
    """Family -> (pair, window starts to score; None = all windows)."""
    demo = DATA / "motions" / "r2et_demo"
    chars = DATA / "characters"
    ortiz = [
        (Pair("demo", p, chars / "Ortiz.npz", chars / "Mousey.npz", demo / "Mousey" / p.name), None)
        for p in sorted((demo / "Ortiz").glob("*.bvh.gz"))
        if (demo / "Mousey" / p.name).is_file()
    ]
    san = DATA / "motions" / "san"
    big_vegas = []
    for rig, npz in (("Aj", "AJ"), ("Kaya", "Kaya")):
        for p in sorted((san / rig).glob("*.bvh.gz")):
            gt = san / "BigVegas" / p.name
            if gt.is_file():
                big_vegas.append(
                    (Pair("san", p, chars / f"{npz}.npz", chars / "Big_Vegas.npz", gt), [0])
                )
    return {"Ortiz->Mousey": ortiz, "Aj/Kaya->Big_Vegas": big_vegas}


def select_clips(skip: int = 0) -> list[dict]:
    """The clips: per family, the most penetrating window of each of the PER_FAMILY most
    penetrating motions after the ``skip`` most penetrating ones."""
    scorer = Runner(["copy"], fps=60.0)
    chosen = []
    for family, candidates in _candidates().items():
        scored = []
        for pair, starts in candidates:
            try:
                result = scorer.run(pair, starts=starts)
            except (StarInputError, ValueError) as err:  # GT of another length, < 120 frames
                print(f"skip {pair.source_motion.name}: {err}")
                continue
            best = max(result.methods["copy"], key=lambda w: w.pen)
            scored.append((best.pen, pair, best.start))
        scored.sort(key=lambda item: -item[0])
        motions: set[str] = set()
        for pen, pair, start in scored:
            if pair.source_motion.name in motions or len(motions) == skip + PER_FAMILY:
                continue
            motions.add(pair.source_motion.name)
            if len(motions) <= skip:
                continue
            chosen.append(
                {
                    "family": family,
                    "copy_pen": pen,
                    "start": start,
                    "source_motion": str(pair.source_motion),
                    "source_character": str(pair.source_character),
                    "target_character": str(pair.target_character),
                    "gt_motion": str(pair.gt_motion),
                }
            )
    return chosen


def _pair(clip: dict) -> Pair:
    return Pair(
        clip["family"],
        Path(clip["source_motion"]),
        Path(clip["source_character"]),
        Path(clip["target_character"]),
        Path(clip["gt_motion"]),
    )


def evaluate(
    clips: list[dict], method: str, options: dict[str, object], checkpoint: Path | None = None
) -> list[dict]:
    """Copy, GT and the method's metrics (and its seconds per clip) on each clip."""
    timings: list[float] = []
    run = build_method(method, checkpoint=checkpoint, options=options)

    def timed(request: RetargetRequest) -> torch.Tensor:
        t0 = time.perf_counter()
        rotations = run(request)
        timings.append(time.perf_counter() - t0)
        return rotations

    METHODS["_timed"] = lambda checkpoint, options, device: timed  # removed below
    try:
        runner = Runner(["copy", "gt", "_timed"], fps=60.0)
        rows = []
        for clip in clips:
            result = runner.run(_pair(clip), starts=[clip["start"]])
            row = {
                "clip": Path(clip["source_motion"]).name.removesuffix(".bvh.gz"),
                "family": clip["family"],
                "seconds": timings[-1],
            }
            for name, key in (("copy", "copy"), ("gt", "gt"), ("_timed", "opt")):
                w = result.methods[name][0]
                row[key] = {
                    "Pen": 100 * w.pen,
                    "MSE_lc": w.mse_lc,
                    "Curv": float(np.mean(w.curv_joints[list(CURVATURE_JOINTS)])),
                }
            rows.append(row)
        return rows
    finally:
        del METHODS["_timed"]


def _print_table(rows: list[dict], label: str) -> dict[str, float]:
    print(f"\n{label}")
    print(f"{'clip':<34} {'Pen% copy/gt/opt':>20} {'MSE_lc copy/opt':>17} ", end="")
    print(f"{'Curv gt/opt':>12} {'s':>6}")
    for r in rows:
        c, g, o = r["copy"], r["gt"], r["opt"]
        print(
            f"{r['clip'][:34]:<34} {c['Pen']:6.2f}/{g['Pen']:6.2f}/{o['Pen']:6.2f} "
            f"{c['MSE_lc']:.4f}/{o['MSE_lc']:.4f} {g['Curv']:5.2f}/{o['Curv']:5.2f} "
            f"{r['seconds']:6.1f}"
        )
    mean = {
        k: float(np.mean([r[m][q] for r in rows]))
        for k, (m, q) in {
            "pen_copy": ("copy", "Pen"),
            "pen_opt": ("opt", "Pen"),
            "pen_gt": ("gt", "Pen"),
            "mse_copy": ("copy", "MSE_lc"),
            "mse_opt": ("opt", "MSE_lc"),
            "curv_gt": ("gt", "Curv"),
            "curv_opt": ("opt", "Curv"),
        }.items()
    }
    mean["seconds"] = float(np.mean([r["seconds"] for r in rows]))
    mean["seconds_max"] = float(np.max([r["seconds"] for r in rows]))
    print(
        f"{'mean':<34} {mean['pen_copy']:6.2f}/{mean['pen_gt']:6.2f}/{mean['pen_opt']:6.2f} "
        f"{mean['mse_copy']:.4f}/{mean['mse_opt']:.4f} "
        f"{mean['curv_gt']:5.2f}/{mean['curv_opt']:5.2f} {mean['seconds']:6.1f}"
    )
    print(
        f"Pen opt/copy = {mean['pen_opt'] / mean['pen_copy']:.3f} (<= 0.5), "
        f"MSE_lc opt/copy = {mean['mse_opt'] / mean['mse_copy']:.3f} (<= 1.5), "
        f"Curv opt/gt - 1 = {mean['curv_opt'] / mean['curv_gt'] - 1:+.3f} (within ±0.10), "
        f"max seconds {mean['seconds_max']:.1f} (< 30)"
    )
    return mean


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("runs/optimize"))
    parser.add_argument("--clips", type=Path, help="a clips.json of an earlier run")
    parser.add_argument("--method", default="optimize", help="optimize or star_optimize")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    parser.add_argument("--sweep", help="comma-separated lambda_lp values for the trade-off curve")
    parser.add_argument(
        "--checkpoint", type=Path, help="star_optimize's model file (default: the packaged one)"
    )
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument(
        "--skip", type=int, default=0, help="pass over each family's N most penetrating motions"
    )
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    args.out.mkdir(parents=True, exist_ok=True)
    if args.clips:
        clips = json.loads(args.clips.read_text())
    else:
        clips = select_clips(args.skip)
        (args.out / "clips.json").write_text(json.dumps(clips, indent=1))
    options = parse_overrides(args.set)
    weights = [float(w) for w in args.sweep.split(",")] if args.sweep else [None]
    curve = []
    for lambda_lp in weights:
        run_options = options if lambda_lp is None else {**options, "lambda_lp": lambda_lp}
        rows = evaluate(clips, args.method, run_options, args.checkpoint)
        settings = StarOptimizeConfig if args.method == "star_optimize" else OptimizeConfig
        label = f"{args.method} {settings.from_options(run_options, '--set')}"
        curve.append({"lambda_lp": lambda_lp, **_print_table(rows, label), "rows": rows})
        (args.out / "results.json").write_text(json.dumps(curve, indent=1))
    if len(curve) > 1:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, axes = plt.subplots(1, 3, figsize=(12, 3.5))
        w = [c["lambda_lp"] for c in curve]
        for ax, (key, ref, label) in zip(
            axes,
            (
                ("pen_opt", "pen_copy", "Pen % / Copy"),
                ("mse_opt", "mse_copy", "MSE_lc / Copy"),
                ("curv_opt", "curv_gt", "Curv / GT"),
            ),
            strict=True,
        ):
            ax.plot(w, [c[key] / c[ref] for c in curve], "o-")
            ax.set_xscale("log")
            ax.set_xlabel("lambda_lp")
            ax.set_title(label)
            ax.axhline(
                {"Pen % / Copy": 0.5, "MSE_lc / Copy": 1.5, "Curv / GT": 1.1}[label], ls="--", c="r"
            )
        fig.tight_layout()
        fig.savefig(args.out / "sweep.png", dpi=100)
        print(f"\ntrade-off curve: {args.out / 'sweep.png'}")
        print(f"{'λ_lp':>6} {'Pen/Copy':>9} {'MSE_lc/Copy':>12} {'Curv/GT':>8} {'mean s':>7}")
        for c in curve:
            print(
                f"{c['lambda_lp']:>6g} {c['pen_opt'] / c['pen_copy']:>9.3f} "
                f"{c['mse_opt'] / c['mse_copy']:>12.3f} {c['curv_opt'] / c['curv_gt']:>8.3f} "
                f"{c['seconds']:>7.1f}"
            )


if __name__ == "__main__":
    main()
