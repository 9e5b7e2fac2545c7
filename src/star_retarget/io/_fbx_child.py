"""Every ufbx call in a short-lived child process, so nothing of ufbx reaches the caller.

ufbx 0.0.5's Python binding crashes the interpreter when one of its wrappers outlives the
scene (see ``fbx``), so each parse runs in a child that sends back plain arrays and leaves
with ``os._exit``, skipping the destructors. The children are forked from multiprocessing's
fork server, a fresh single-threaded interpreter started once per process with ``fbx``
imported, so a call costs a fork (about 15 ms), not an interpreter start and the package's
imports (seconds).
"""

from __future__ import annotations

import contextlib
import multiprocessing
import multiprocessing.forkserver
import os
import traceback
from collections.abc import Callable
from pathlib import Path
from typing import Any

from ..errors import StarDependencyError, StarInputError

__all__ = ["isolated"]

# Imported by the fork server before it forks the children: the module of the parsers.
_PRELOAD = "star_retarget.io.fbx"


def _child(
    conn: Any, parse: Callable[..., Any], data: bytes, source: Path, args: tuple[Any, ...]
) -> None:
    """The child's whole life: parse, send the result or the error, exit without cleanup."""
    try:
        conn.send(("ok", parse(data, source, *args)))
    except StarInputError as err:
        conn.send(("input", err.cause))
    except StarDependencyError as err:
        conn.send(("dependency", str(err)))
    except BaseException:  # sent to the caller, which raises it there with the child's trace
        conn.send(("internal", traceback.format_exc()))
    finally:
        conn.close()
        os._exit(0)  # no destructors: ufbx's wrappers would crash the child on the way out


def _own_fork_server_after_fork() -> None:
    """In a forked child (a batch worker), forget the parent's fork server.

    It is the parent's child, not this process's: multiprocessing would ``waitpid`` it and
    fail (ChildProcessError) at the child's first FBX read. The child's copy of the server's
    keep-alive pipe is closed so the server still ends with the parent; the child starts its
    own server when it first needs one.
    """
    server = multiprocessing.forkserver._forkserver
    if getattr(server, "_forkserver_pid", None) is None:
        return
    with contextlib.suppress(OSError, TypeError):
        os.close(server._forkserver_alive_fd)
    server._forkserver_alive_fd = server._forkserver_address = server._forkserver_pid = None


if hasattr(os, "register_at_fork"):
    os.register_at_fork(after_in_child=_own_fork_server_after_fork)


def isolated(parse: Callable[..., Any], data: bytes, source: Path, *args: Any) -> Any:
    """``parse(data, source, *args)`` in a child process; its result, or its error raised here.

    Raises:
        StarInputError: the child's, or one saying that the reader crashed on the file.
        StarDependencyError: the child's.
        RuntimeError: for any other error of the child (with its traceback).
    """
    # Never a plain fork: a child forked from a process with running threads (torch, the k-d
    # tree pool) can inherit a held lock and hang forever (seen in the test suite). The fork
    # server forks from a process that has only imported this module.
    context = multiprocessing.get_context("forkserver")
    context.set_forkserver_preload([_PRELOAD])  # takes effect when the server starts
    receive, send = context.Pipe(duplex=False)
    process = context.Process(target=_child, args=(send, parse, data, source, args), daemon=True)
    process.start()
    send.close()
    try:
        kind, value = receive.recv()
    except EOFError:
        process.join()
        raise StarInputError(
            source, f"the FBX reader crashed (exit code {process.exitcode}) on this file"
        ) from None
    finally:
        receive.close()
    process.join()
    if kind == "input":
        raise StarInputError(source, value)
    if kind == "dependency":
        raise StarDependencyError("ufbx", None)
    if kind == "internal":
        raise RuntimeError(f"FBX reader failed in its child process:\n{value}")
    return value
