"""Where a batch's items run: this process, worker processes on this machine, or Ray.

Each executor takes a ``BatchSetup`` and the ``WorkItem``s and yields ``(index, ItemResult)``
as items finish, in any order; the batch writes the outputs and the manifest. Every worker
builds the method once (``BatchWorker``).

Local workers are processes forked from the batch's (spawned where fork is not safe, off
Linux), one item at a time each over a pipe (not ``multiprocessing.Pool``, which waits forever
for the item of a worker that died): a worker that dies (a crash in a native reader, the
kernel's OOM killer) fails only the item it held, and a fresh worker takes its place.

Why fork: a spawned worker re-imports torch and the package and unpickles the characters
before its first item, 1.7 s each here, while the batch's process waits on the pipe; a 100-clip
Copy batch is 3 s of work. A fork starts in milliseconds with all of that in place. It is safe
because the child puts every OpenMP and BLAS pool (torch's, pykdtree's, numpy's) on one thread
before anything else: GNU OpenMP cannot start threads in the child of a process whose OpenMP
threads ran (measured: a forked child's two-thread matmul hangs; one thread runs).

Workers ignore Ctrl-C; the batch ends them. When the batch's process is killed outright, each
worker sees its pipe close (a forked worker first closes the batch's ends of its own and the
other workers' pipes, which it inherits) and exits after at most the item it is on, writing
nothing.

Ray: one actor per CPU of the cluster (or ``jobs``), each building the method once from
the setup put in the object store once (characters, settings and the model file's bytes,
so that no node needs the model file). Motion files are read by path on the nodes.
"""

from __future__ import annotations

import logging
import multiprocessing
import os
import signal
import sys
from collections import deque
from collections.abc import Iterator, Sequence
from dataclasses import replace
from multiprocessing.connection import Connection, wait
from multiprocessing.process import BaseProcess

from threadpoolctl import threadpool_limits

from ..errors import StarDependencyError, StarInputError
from .worker import BatchSetup, BatchWorker, ItemResult, WorkItem

__all__ = ["EXECUTORS", "core_count", "local_results", "ray_results"]

EXECUTORS: tuple[str, ...] = ("local", "ray")

Results = Iterator[tuple[int, ItemResult]]


def core_count() -> int:
    """The cores this process may run on."""
    if hasattr(os, "sched_getaffinity"):
        return len(os.sched_getaffinity(0))
    return os.cpu_count() or 1


def local_results(setup: BatchSetup, items: Sequence[WorkItem], jobs: int) -> Results:
    """Run the items here (``jobs`` 1) or in ``jobs`` worker processes.

    Raises:
        StarError: from a worker, for anything but a clip's own fault.
    """
    if jobs <= 1 or len(items) <= 1:
        worker = BatchWorker(setup)
        for index, item in enumerate(items):
            yield index, worker.run(item)
        return
    yield from _Workers(setup, min(jobs, len(items))).results(items)


def _send(conn: Connection, message: object) -> bool:
    try:
        conn.send(message)
    except (BrokenPipeError, EOFError, OSError):
        return False
    return True


def _serve(conn: Connection, setup: BatchSetup, inherited: Sequence[Connection] = ()) -> None:
    """A worker process: build the method, then run items until told to stop or orphaned.

    ``inherited``: the batch's ends of the workers' pipes (this one's included), which a fork
    copies.
    """
    threadpool_limits(1)  # first of all: a forked child's OpenMP must stay on one thread
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the batch's process handles Ctrl-C
    signal.signal(signal.SIGTERM, signal.SIG_DFL)  # not the CLI's handler a fork inherits
    for other in inherited:
        other.close()
    try:
        worker = BatchWorker(setup)
    except Exception as err:  # a process boundary: sent to the batch, which raises it
        _send(conn, (None, err))
        return
    while True:
        try:
            message = conn.recv()
        except (EOFError, OSError):  # the batch is gone
            return
        if message is None:
            return
        index, item = message
        try:
            reply = (index, worker.run(item))
        except Exception as err:  # a process boundary: sent to the batch, which raises it
            reply = (index, err)
        if not _send(conn, reply):
            return


class _Workers:
    """Worker processes, each given one item at a time (module docstring)."""

    def __init__(self, setup: BatchSetup, count: int) -> None:
        self._setup = setup
        self._count = count
        self._context = multiprocessing.get_context("fork" if sys.platform == "linux" else "spawn")
        self._processes: list[BaseProcess] = []
        self._ours: list[Connection] = []  # the batch's ends of the workers' pipes

    def _start(self) -> tuple[Connection, BaseProcess]:
        ours, theirs = self._context.Pipe()
        forked = self._context.get_start_method() == "fork"
        # A fork copies the batch's end of this worker's own pipe too: open in the worker, it
        # would keep the worker's end from ever reading end-of-file, so an orphan would wait
        # forever instead of exiting when the batch's process is killed.
        inherited = [c for c in (*self._ours, ours) if not c.closed] if forked else []
        # Not a daemon: a daemonic process may not start children, and the FBX reader runs
        # in one. ``results`` ends every worker it started, and an orphan ends with its pipe.
        process = self._context.Process(target=_serve, args=(theirs, self._setup, inherited))
        process.start()
        theirs.close()
        self._processes.append(process)
        self._ours.append(ours)
        return ours, process

    def results(self, items: Sequence[WorkItem]) -> Results:
        pending = deque(enumerate(items))
        busy: dict[Connection, tuple[BaseProcess, int]] = {}

        def give(conn: Connection, process: BaseProcess) -> None:
            index, item = pending.popleft()
            _send(conn, (index, item))  # a dead worker is found through its sentinel
            busy[conn] = (process, index)

        try:
            for _ in range(self._count):
                give(*self._start())
            while busy:
                sentinels = {process.sentinel: conn for conn, (process, _) in busy.items()}
                ready = wait([*busy, *sentinels])
                for conn in [r for r in ready if r in busy]:
                    try:
                        index, payload = conn.recv()
                    except (EOFError, OSError):  # died: its sentinel tells
                        continue
                    if isinstance(payload, BaseException):
                        raise payload
                    yield index, payload
                    process = busy[conn][0]
                    if pending:
                        give(conn, process)
                    else:  # done with it: not waited on again (its exit takes a while)
                        _send(conn, None)
                        del busy[conn]
                        conn.close()
                for sentinel in [r for r in ready if r in sentinels]:
                    conn = sentinels[sentinel]
                    if conn not in busy:  # told to stop just now
                        continue
                    process, index = busy.pop(conn)
                    process.join()
                    conn.close()
                    why = f"the worker process died (exit status {process.exitcode})"
                    path = items[index].motion_path
                    yield index, ItemResult(error=StarInputError(path, f"{why} on this clip"))
                    if pending:
                        give(*self._start())
        finally:
            for process in self._processes:
                if process.is_alive():
                    process.terminate()
                process.join()


class _RayWorker:
    """A Ray actor: one ``BatchWorker``, built once from the setup in the object store."""

    def __init__(self, setup: BatchSetup) -> None:
        self._worker = BatchWorker(setup)

    def run(self, index: int, item: WorkItem) -> tuple[int, ItemResult]:
        return index, self._worker.run(item)


def ray_results(
    setup: BatchSetup, items: Sequence[WorkItem], jobs: int | None, address: str | None
) -> Results:
    """Run the items as Ray actor tasks (module docstring).

    Args:
        setup: as for ``local_results``; its ``checkpoint`` file is shipped as bytes.
        items: the work.
        jobs: actors; None: one per CPU of the cluster.
        address: a Ray cluster's address ("auto", "ray://host:10001", "host:6379"), or None
            to start a local Ray with ``jobs`` CPUs (default: this machine's cores) for the
            batch. A Ray already initialised in this process is used as it is.
    Raises:
        StarDependencyError: if Ray is not installed (the ``ray`` extra).
    """
    try:
        import ray
        from ray.util import ActorPool
    except ImportError:
        raise StarDependencyError("ray", "ray") from None
    started = not ray.is_initialized()
    if started:
        ray.init(
            address=address,
            num_cpus=None if address else (jobs or core_count()),
            include_dashboard=False,
            log_to_driver=False,  # worker log lines would break the progress bar
            logging_level=logging.ERROR,
        )
    actors = []
    try:
        if setup.checkpoint is not None:
            setup = replace(setup, checkpoint_data=setup.checkpoint.read_bytes())
        setup_ref = ray.put(setup)  # once: the actors share it
        count = jobs or max(1, int(ray.cluster_resources().get("CPU", 1)))
        actor = ray.remote(num_cpus=1)(_RayWorker)
        actors = [actor.remote(setup_ref) for _ in range(min(count, len(items)))]
        pool = ActorPool(actors)
        yield from pool.map_unordered(lambda a, job: a.run.remote(*job), enumerate(items))
    finally:
        for actor_handle in actors:
            ray.kill(actor_handle)
        if started:
            ray.shutdown()
