"""Where a batch's items run: this process, worker processes on this machine, or Ray.

Each executor takes a ``BatchSetup`` and the ``WorkItem``s and yields ``(index, ItemResult)``
as items finish, in any order; the batch writes the outputs and the manifest. Every worker
builds the method once (``BatchWorker``).

Local workers are spawned processes, one item at a time each over a pipe (not
``multiprocessing.Pool``, which waits forever for the item of a worker that died): a
worker that dies (a crash in a native reader, the kernel's OOM killer) fails only the item it
held, and a fresh worker takes its place. Workers ignore Ctrl-C; the batch ends them. When
the batch's process is killed outright, each worker sees its pipe close and exits after at
most the item it is on, writing nothing.

Ray: one actor per CPU of the cluster (or ``jobs``), each building the method once from
the setup put in the object store once (characters, settings and the model file's bytes,
so that no node needs the model file). Motion files are read by path on the nodes.
"""

from __future__ import annotations

import logging
import multiprocessing
import os
import signal
from collections import deque
from collections.abc import Iterator, Sequence
from dataclasses import replace
from multiprocessing.connection import Connection, wait
from multiprocessing.process import BaseProcess

from ..errors import StarDependencyError, StarInputError
from .batch_worker import BatchSetup, BatchWorker, ItemResult, WorkItem

__all__ = ["EXECUTORS", "core_count", "local_results", "ray_results"]

EXECUTORS: tuple[str, ...] = ("local", "ray")

Results = Iterator[tuple[int, ItemResult]]


def core_count() -> int:
    """The cores this process may run on."""
    if hasattr(os, "sched_getaffinity"):
        return len(os.sched_getaffinity(0))
    return os.cpu_count() or 1


def local_results(setup: BatchSetup, items: Sequence[WorkItem], jobs: int) -> Results:
    """Run the items here (``jobs`` 1) or in ``jobs`` spawned worker processes.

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


def _serve(conn: Connection, setup: BatchSetup) -> None:
    """A worker process: build the method, then run items until told to stop or orphaned."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the batch's process handles Ctrl-C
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
    """Spawned worker processes, each given one item at a time (module docstring)."""

    def __init__(self, setup: BatchSetup, count: int) -> None:
        self._setup = setup
        self._count = count
        # Spawned, not forked: a fork of a process whose torch threads run can hang.
        self._context = multiprocessing.get_context("spawn")
        self._processes: list[BaseProcess] = []

    def _start(self) -> tuple[Connection, BaseProcess]:
        ours, theirs = self._context.Pipe()
        process = self._context.Process(target=_serve, args=(theirs, self._setup), daemon=True)
        process.start()
        theirs.close()
        self._processes.append(process)
        return ours, process

    def results(self, items: Sequence[WorkItem]) -> Results:
        pending = deque(enumerate(items))
        busy: dict[Connection, tuple[BaseProcess, int | None]] = {}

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
                    else:
                        _send(conn, None)
                        busy[conn] = (process, None)
                for sentinel in [r for r in ready if r in sentinels]:
                    conn = sentinels[sentinel]
                    process, index = busy.pop(conn)
                    process.join()
                    conn.close()
                    if index is not None:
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
