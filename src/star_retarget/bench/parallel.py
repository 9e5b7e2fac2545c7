"""Evaluate many pairs on every CPU core: worker processes, one ``Runner`` each.

Processes, not threads: much of a window's time is single-threaded work (k-d tree builds,
gathers, BVH parsing), and two threads kept only 1.7 of 2 cores busy on the benchmark. Pairs
that share a target and a clip go to one worker as one task, so that worker's per-frame
penetration cache serves all of them (one GT clip driven from several sources). Workers are
spawned, not forked: a fork of a process whose torch and ufbx threads are running can hang.
"""

from __future__ import annotations

import multiprocessing
from collections.abc import Callable, Sequence
from pathlib import Path

import torch

from ..data.progress import StepProgress
from .definition import Pair
from .runner import PairResult, Runner

__all__ = ["run_pairs"]

_worker_runner: Runner | None = None  # each worker process's own, with its caches


def _start_worker(make_runner: Callable[[], Runner]) -> None:
    global _worker_runner
    # One torch thread per worker: the workers are the parallelism. pykdtree's queries keep
    # their OpenMP threads (all cores), which use a core the other worker leaves idle: 1 OpenMP
    # thread per worker took 83 and 96 s against 78 s on a 16-pair slice.
    torch.set_num_threads(1)
    # A Pool's workers are daemons, and a daemon may not start processes; the FBX reader
    # parses in a child process. The Pool still ends its workers itself.
    multiprocessing.current_process().daemon = False
    _worker_runner = make_runner()


def _run_task(job: tuple[list[int], list[Pair]]) -> tuple[list[int], list[PairResult]]:
    assert _worker_runner is not None, "_start_worker runs first in every worker"
    indices, pairs = job
    return indices, [_worker_runner.run(pair) for pair in pairs]


def _tasks(pairs: Sequence[Pair]) -> list[list[int]]:
    """Indices of the pairs, grouped by (target, GT clip or source clip), largest first."""
    groups: dict[tuple, list[int]] = {}
    for i, pair in enumerate(pairs):
        clip = pair.gt_motion if pair.gt_motion is not None else pair.source_motion
        groups.setdefault((pair.target_character, clip), []).append(i)

    def size(path: Path) -> int:
        return path.stat().st_size if path.is_file() else 0  # a missing file fails in run()

    def cost(indices: list[int]) -> int:
        # Longest first, so the last tasks are short and no core idles at the end. A window
        # costs about the target's vertex count; file sizes stand in for both.
        pair = pairs[indices[0]]
        return len(indices) * size(pair.source_motion) * size(pair.target_character)

    return sorted(groups.values(), key=cost, reverse=True)


def run_pairs(
    pairs: Sequence[Pair],
    make_runner: Callable[[], Runner],
    workers: int = 1,
    progress: bool = True,
    on_result: Callable[[PairResult], None] | None = None,
) -> list[PairResult]:
    """Every pair's result, in the order of ``pairs``.

    The numbers equal an in-process run on one torch thread, bit for bit; on more threads
    torch sums float64 means in another order, so MSE can differ in the 11th digit.

    Args:
        pairs: the pairs to evaluate.
        make_runner: builds a configured ``Runner`` (picklable, e.g. a ``functools.partial``
            of ``Runner``); called once per worker process, or once here when ``workers`` is 1.
        workers: processes; 1 runs in this process on torch's current thread count.
        progress: show the pairs done (a bar on a terminal, else a line every 30 s).
        on_result: called here with each pair's result as it finishes (e.g.
            ``PairStore.save``), in the order they finish.
    Raises:
        StarInputError: as ``Runner.run``, from whichever pair failed first.
    """
    bar = StepProgress(len(pairs), desc="evaluate", enabled=progress, unit="pair")
    tasks = _tasks(pairs)
    if workers <= 1 or len(tasks) <= 1:
        runner = make_runner()
        results = []
        for pair in pairs:
            results.append(runner.run(pair))
            if on_result is not None:
                on_result(results[-1])
            bar.update()
        bar.close()
        return results
    make_runner()  # a bad configuration fails here: a Pool respawns a failing initializer
    results_by_index: dict[int, PairResult] = {}
    jobs = [(task, [pairs[i] for i in task]) for task in tasks]
    context = multiprocessing.get_context("spawn")
    pool = context.Pool(min(workers, len(tasks)), _start_worker, (make_runner,))
    try:
        for indices, results in pool.imap_unordered(_run_task, jobs):
            results_by_index.update(zip(indices, results, strict=True))
            for result in results if on_result is not None else ():
                on_result(result)
            bar.update(count=len(indices))
        # Done: the workers exit on their own and run their finalizers. A terminated worker
        # leaves its semaphores (tqdm's lock, made by the optimize method's progress bar)
        # registered, and the resource tracker warned of them at exit.
        pool.close()
        pool.join()
    finally:
        # On an error or Ctrl-C nothing waits for the running tasks (concurrent.futures'
        # executor would finish them first).
        pool.terminate()
        bar.close()
    return [results_by_index[i] for i in range(len(pairs))]
