"""star evaluate --method NAME --out DIR: the benchmark report of a retargeting method.

Runs the packaged Mixamo benchmark (mixamo_v1.yaml, Decision 12) on the shared data, or any
list of pairs (--pairs FILE.csv), and writes report.md (Table 1 layout: MSE, MSE_lc, Pen %,
Curv per subset and pooled, with a Source Curv row; then --method per target character, its
Pen against the first --baseline's window by window), report.json (--method), a
report_NAME.json per --baseline, pairs.csv (re-runnable with --pairs), windows.csv
(every window's numbers), PNG plots, and report.html: the table, the plots, and the --views
windows where the method penetrates most, each as a rendered still and a viewer page.
"""

from __future__ import annotations

import argparse
import functools
import logging
import os
import time
from importlib.metadata import version
from pathlib import Path

import torch
from tqdm.contrib.logging import logging_redirect_tqdm

from ..batch.manifest import file_sha256
from ..bench import (
    DEFAULT_BENCHMARK,
    GT_METHOD,
    LOCK_SUFFIX,
    Benchmark,
    Evaluation,
    Runner,
    benchmark_pairs,
    load_benchmark,
    read_pairs_csv,
    run_pairs,
    split_lock,
    write_pairs_csv,
    write_plots,
    write_report,
    write_windows_csv,
)
from ..bench.store import PairStore
from ..errors import StarError, StarInputError
from ..render.report import write_html_report
from ..retarget.footlock import FEET_MODES
from ..retarget.methods import METHODS, default_checkpoint
from ..retarget.root import BENCHMARK_ROOT, ROOT_POLICIES
from .method_options import add_method_options, method_options

__all__ = ["add_arguments", "run"]

log = logging.getLogger(__name__)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--method", required=True, help=f"method to evaluate ({GT_METHOD} or a registered one)"
    )
    parser.add_argument(
        "--baseline",
        action="append",
        default=[],
        metavar="NAME",
        help="another method to run beside it (repeatable), e.g. --baseline gt --baseline copy",
    )
    add_method_options(
        parser, "a setting of --method (not of the baselines), e.g. --option lambda_lp=30"
    )
    parser.add_argument("--pairs", type=Path, help="CSV of pairs instead of the benchmark")
    parser.add_argument(
        "--benchmark", type=Path, default=DEFAULT_BENCHMARK, help="benchmark definition (YAML)"
    )
    parser.add_argument(
        "--data",
        type=Path,
        default=Path("../shared/data"),
        help="shared data folder for the benchmark (default ../shared/data)",
    )
    parser.add_argument("--subsets", help="comma-separated subsets to run, e.g. SC+SM,UC+UM")
    parser.add_argument(
        "--max-pairs", type=int, help="at most this many pairs per subset (the first drawn)"
    )
    parser.add_argument(
        "--lbs-skeleton",
        choices=("motion", "npz"),
        default="motion",
        help="skeleton that skins the target for Pen (Decision 5; default motion = gamma_B)",
    )
    parser.add_argument(
        "--root",
        choices=ROOT_POLICIES,
        default=BENCHMARK_ROOT,
        help="root-motion policy of the method rows (default height: the paper's protocol,"
        " Decision 2; legs: scaled by leg length)",
    )
    parser.add_argument(
        "--feet",
        choices=FEET_MODES,
        help="lock: beside every method row NAME, a row NAME+lock with the foot-lock pass"
        " after it (a method named NAME+lock is that row alone)",
    )
    parser.add_argument(
        "--self-contacts",
        action="store_true",
        help="also measure the source's self-contacts each row keeps (docs/contacts.md; slow)",
    )
    parser.add_argument(
        "--no-pen",
        action="store_true",
        help="skip Pen, the slowest metric (every other number is unchanged)",
    )
    parser.add_argument(
        "--threads",
        type=int,
        default=2,
        help="CPU cores to use (default 2): as many worker processes of one torch thread each"
        " (k-d tree queries add OpenMP threads; OMP_NUM_THREADS caps them)",
    )
    parser.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    parser.add_argument(
        "--views",
        type=int,
        default=5,
        help="worst windows in report.html, each a still and a viewer page (default 5; 0: none)",
    )
    parser.add_argument("--out", type=Path, required=True, help="output folder")
    parser.add_argument(
        "--resume",
        action="store_true",
        help="keep the pairs a killed run with the same settings finished in --out"
        " (OUT/finished_pairs/) and run only the rest",
    )


def _select(pairs: list, subsets: str | None, max_pairs: int | None) -> list:
    if subsets is not None:
        wanted = [s.strip() for s in subsets.split(",") if s.strip()]
        known = sorted({p.subset for p in pairs})
        unknown = [s for s in wanted if s not in known]
        if unknown:
            raise StarError(f"unknown subset {unknown[0]!r}; known: {', '.join(known)}")
        pairs = [p for p in pairs if p.subset in wanted]
    if max_pairs is not None:
        if max_pairs < 1:
            raise StarError(f"--max-pairs must be >= 1, got {max_pairs}")
        counts: dict[str, int] = {}
        kept = []
        for pair in pairs:
            counts[pair.subset] = counts.get(pair.subset, 0) + 1
            if counts[pair.subset] <= max_pairs:
                kept.append(pair)
        pairs = kept
    return pairs


def _settings(
    args: argparse.Namespace, methods: list[str], benchmark: Benchmark
) -> dict[str, object]:
    """What decides a pair's numbers, for ``PairStore`` (not which pairs, nor the cores)."""
    checkpoints = {args.checkpoint} if args.checkpoint is not None else {
        default_checkpoint(split_lock(name)[0]) for name in methods if name != GT_METHOD
    }  # fmt: skip
    # A missing file has no digest; the method says so when it loads it.
    models = {str(path): file_sha256(path) if Path(path).is_file() else None
              for path in checkpoints if path is not None}  # fmt: skip
    return {
        "methods": methods,
        "options": method_options(args),
        "models": models,
        "benchmark": [benchmark.name, benchmark.version],
        "data": None if args.pairs is not None else str(args.data.resolve()),
        "lbs_skeleton": args.lbs_skeleton,
        "root": args.root,
        "pen": not args.no_pen,
        "self_contacts": args.self_contacts,
        "version": version("star-retarget"),
    }


def _cpu_seconds() -> float:
    """CPU time of this process and its finished children (the worker processes)."""
    times = os.times()
    return times.user + times.system + times.children_user + times.children_system


def run(args: argparse.Namespace) -> int:
    methods = list(dict.fromkeys([args.method, *args.baseline]))
    if args.feet == "lock":
        rows = [[name] if name == GT_METHOD else [name, split_lock(name)[0] + LOCK_SUFFIX]
                for name in methods]  # fmt: skip
        methods = list(dict.fromkeys(row for pair in rows for row in pair))
    for name in methods:
        if name != GT_METHOD and split_lock(name)[0] not in METHODS:
            known = ", ".join(sorted([GT_METHOD, *METHODS]))
            raise StarError(f"unknown method {name!r}; known: {known}")
    if args.threads < 1:
        raise StarError(f"--threads must be >= 1, got {args.threads}")
    torch.set_num_threads(args.threads)
    benchmark = load_benchmark(args.benchmark)
    if args.pairs is not None:
        pairs = read_pairs_csv(args.pairs)
        title = f"star evaluate: {args.pairs.name}"
        fps = None
    else:
        if not args.data.is_dir():
            raise StarInputError(args.data, "data folder not found (give it with --data)")
        pairs = [p for group in benchmark_pairs(benchmark, args.data).values() for p in group]
        title = f"star evaluate: {benchmark.name} (version {benchmark.version})"
        fps = benchmark.fps
    pairs = _select(pairs, args.subsets, args.max_pairs)
    if not pairs:
        raise StarError("no pairs to evaluate")
    make_runner = functools.partial(
        Runner,
        methods,
        checkpoint=args.checkpoint,
        options={split_lock(args.method)[0]: method_options(args)},
        exclude_from_pen=benchmark.exclude_from_pen,
        window_frames=benchmark.window_frames,
        fps=fps,
        lbs_skeleton=args.lbs_skeleton,
        root=args.root,
        pen=not args.no_pen,
        self_contacts=args.self_contacts,
    )
    store = PairStore(args.out, _settings(args, methods, benchmark), args.resume)
    finished = {i: r for i, pair in enumerate(pairs) if (r := store.load(pair)) is not None}
    if args.resume:
        log.info("resuming: %d of %d pairs finished before", len(finished), len(pairs))
    todo = [pair for i, pair in enumerate(pairs) if i not in finished]
    started, cpu_started = time.perf_counter(), _cpu_seconds()
    with logging_redirect_tqdm():
        new = iter(run_pairs(todo, make_runner, args.threads, on_result=store.save) if todo else [])
    results = [finished[i] if i in finished else next(new) for i in range(len(pairs))]
    elapsed = time.perf_counter() - started
    cpu = _cpu_seconds() - cpu_started
    counts = {}
    for pair in pairs:
        counts[pair.subset] = counts.get(pair.subset, 0) + 1
    notes = [
        f"Methods: {', '.join(methods)}. Pairs: "
        + ", ".join(f"{s} {n}" for s, n in counts.items())
        + f". LBS skeleton: {args.lbs_skeleton}. Root: {args.root}."
        + (" Pen not computed." if args.no_pen else "")
        + f" {elapsed:.0f} s wall, {cpu:.0f} s CPU,"
        f" {args.threads} cores."
        + (f" {len(finished)} pairs resumed from an earlier run." if finished else ""),
    ]
    args.out.mkdir(parents=True, exist_ok=True)
    baseline = args.baseline[0] if args.baseline else None  # per-character Pen compares to it
    evaluation = Evaluation(results, methods, title, notes)
    written = write_report(evaluation, args.out, baseline)
    write_pairs_csv(pairs, args.out / "pairs.csv")
    write_windows_csv(results, methods, args.out / "windows.csv")
    written += [args.out / "pairs.csv", args.out / "windows.csv"]
    if not args.no_plots:
        written += write_plots(results, methods, args.out, baseline)
    written += write_html_report(
        evaluation, args.out, num_worst=max(args.views, 0), checkpoint=args.checkpoint
    )
    for subset, n in counts.items():
        log.info("%s: %d pairs", subset, n)
    log.info(
        "evaluated %d pairs in %.0f s%s; wrote %s",
        len(todo),
        elapsed,
        f" ({len(finished)} more resumed)" if finished else "",
        ", ".join(p.name for p in written),
    )
    return 0
