"""The retargeting benchmark: a versioned definition, pairs, windows, a runner and reports."""

from ..geometry.windows import window_starts
from .definition import (
    DEFAULT_BENCHMARK,
    Benchmark,
    Pair,
    benchmark_pairs,
    load_benchmark,
    read_pairs_csv,
    write_pairs_csv,
)
from .paired import PenComparison, compare_pen
from .parallel import run_pairs
from .plots import write_plots
from .report import (
    PAPER_TABLE_1,
    SOURCE_ROW,
    Evaluation,
    Summary,
    report_json,
    summarize,
    summarize_characters,
    write_report,
    write_windows_csv,
)
from .runner import GT_METHOD, LOCK_SUFFIX, PairResult, Runner, WindowResult, split_lock

__all__ = [
    "DEFAULT_BENCHMARK",
    "GT_METHOD",
    "LOCK_SUFFIX",
    "PAPER_TABLE_1",
    "SOURCE_ROW",
    "Benchmark",
    "Evaluation",
    "Pair",
    "PairResult",
    "PenComparison",
    "Runner",
    "Summary",
    "WindowResult",
    "benchmark_pairs",
    "compare_pen",
    "load_benchmark",
    "read_pairs_csv",
    "report_json",
    "run_pairs",
    "split_lock",
    "summarize",
    "summarize_characters",
    "window_starts",
    "write_pairs_csv",
    "write_plots",
    "write_report",
    "write_windows_csv",
]
