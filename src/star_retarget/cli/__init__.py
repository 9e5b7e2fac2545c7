"""The ``star`` command: argv in, one line per error, exit codes out (httpie style).

Each subcommand is a module with ``register(subparsers)`` that sets ``run`` on its parser.
SIGTERM is handled like Ctrl-C (``Terminated`` is a ``KeyboardInterrupt``, so every cleanup
written for Ctrl-C, such as removing a half-written temporary file, runs), exit status 143.
"""

from __future__ import annotations

import argparse
import contextlib
import logging
import signal
import sys
import threading
from collections.abc import Iterator
from enum import IntEnum
from types import FrameType

from ..errors import StarError

__all__ = ["ExitStatus", "Terminated", "build_parser", "main"]


class ExitStatus(IntEnum):
    OK = 0
    ERROR = 1  # a StarError: bad input, missing dependency
    USAGE = 2  # argparse
    INTERNAL = 3  # a bug
    INTERRUPTED = 130
    TERMINATED = 143  # 128 + SIGTERM, as a shell reports a process that SIGTERM ended


class Terminated(KeyboardInterrupt):
    """Raised by the SIGTERM handler: a Ctrl-C that came from ``kill``."""


def _raise_terminated(signum: int, frame: FrameType | None) -> None:
    raise Terminated


@contextlib.contextmanager
def _sigterm_as_interrupt() -> Iterator[None]:
    """Turn SIGTERM into ``Terminated`` while ``main`` runs (main thread only)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGTERM, _raise_terminated)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def build_parser() -> argparse.ArgumentParser:
    from . import (
        demo_cmd,
        evaluate_cmd,
        inspect_cmd,
        pretrain_cmd,
        render_cmd,
        retarget_cmd,
        train_cmd,
        view_cmd,
    )

    parser = argparse.ArgumentParser(prog="star", description=__doc__.splitlines()[0])
    parser.add_argument("-v", "--verbose", action="count", default=0, help="more log output")
    parser.add_argument("-q", "--quiet", action="store_true", help="only errors")
    parser.add_argument("--traceback", action="store_true", help="re-raise internal errors")
    subparsers = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for module in (
        inspect_cmd,
        retarget_cmd,
        demo_cmd,
        evaluate_cmd,
        train_cmd,
        pretrain_cmd,
        render_cmd,
        view_cmd,
    ):
        module.register(subparsers)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    level = logging.ERROR if args.quiet else (logging.DEBUG if args.verbose else logging.INFO)
    logging.basicConfig(
        level=level, format="%(levelname)s %(name)s: %(message)s", stream=sys.stderr
    )
    try:
        with _sigterm_as_interrupt():
            return int(args.run(args))
    except StarError as err:
        print(f"star: error: {err}", file=sys.stderr)
        return ExitStatus.ERROR
    except Terminated:
        print("star: terminated", file=sys.stderr)
        return ExitStatus.TERMINATED
    except KeyboardInterrupt:
        print("star: interrupted", file=sys.stderr)
        return ExitStatus.INTERRUPTED
    except Exception as err:  # the only broad catch in the code base
        if args.traceback:
            raise
        print(
            f"star: internal error: {type(err).__name__}: {err} (see --traceback)", file=sys.stderr
        )
        return ExitStatus.INTERNAL
