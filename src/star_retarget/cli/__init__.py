"""star: retarget character animation between skinned characters of different builds.

Each subcommand is a module with ``add_arguments(parser)`` and ``run(args)``; its parser's
description is the module's docstring, its epilog the module's ``EPILOG`` if it has one.
Only the module of the command given is imported (torch loads in a second or more), so
``star --help`` and a usage error answer at once; errors are one line, exit codes below.
SIGTERM is handled like Ctrl-C (``Terminated`` is a ``KeyboardInterrupt``, so every cleanup
written for Ctrl-C, such as removing a half-written temporary file, runs), exit status 143.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import logging
import signal
import sys
import threading
from collections.abc import Iterator
from enum import IntEnum
from types import FrameType

from ..errors import StarError
from .parser import StarParser, unknown_arguments_message

__all__ = ["ExitStatus", "Terminated", "build_parser", "main"]

_OURS = "star_retarget"  # the loggers whose INFO lines stderr shows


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


# command -> (module, one-line help); the module is imported only when the command runs.
_COMMANDS: dict[str, tuple[str, str]] = {
    "inspect": ("inspect_cmd", "describe a motion or character file (or each file of a folder)"),
    "retarget": ("retarget_cmd", "retarget a motion file or a folder of them onto a character"),
    "demo": ("demo_cmd", "Copy against the STaR network on packaged characters, no data needed"),
    "evaluate": ("evaluate_cmd", "benchmark a retargeting method (Pen, Curv, MSE per subset)"),
    "train": ("train_cmd", "train the STaR network"),
    "pretrain-shape": ("pretrain_cmd", "pretrain the PCT shape encoder (Decision 9)"),
    "render": ("render_cmd", "render the source and methods side by side to MP4, GIF or PNG"),
    "view": ("view_cmd", "write and serve a browser viewer of the source and methods"),
    "blender-addon": ("blender_addon_cmd", "write the Blender add-on as a zip (Blender 4.2+)"),
    "export-onnx": ("export_onnx_cmd", "write the STaR networks as ONNX files"),
}


def build_parser(command: str | None = None) -> argparse.ArgumentParser:
    """The parser; ``command``'s subparser in full (all of them when None), the others by
    name and help line only."""
    parser = StarParser(
        prog="star",
        description=__doc__.splitlines()[0],
        epilog="Run 'star COMMAND --help' for a command's options.",
    )
    parser.add_argument("-v", "--verbose", action="count", default=0, help="more log output")
    parser.add_argument("-q", "--quiet", action="store_true", help="only errors")
    parser.add_argument(
        "--traceback", action="store_true", help="show the Python traceback of an internal error"
    )
    subparsers = parser.add_subparsers(
        dest="command", required=True, metavar="COMMAND", parser_class=StarParser
    )
    for name, (module, summary) in _COMMANDS.items():
        if command is None or name == command:
            commands = importlib.import_module(f"{__name__}.{module}")
            sub = subparsers.add_parser(
                name,
                help=summary,
                description=commands.__doc__,
                epilog=getattr(commands, "EPILOG", None),  # e.g. the method table
                formatter_class=argparse.RawDescriptionHelpFormatter,
            )
            commands.add_arguments(sub)
            sub.set_defaults(run=commands.run)
        else:
            subparsers.add_parser(name, help=summary)
    return parser


def _command(argv: list[str]) -> str | None:
    """The subcommand named in argv ("" when none is, so no module is imported)."""
    return next((a for a in argv if a in _COMMANDS), "")


# Options whose value may start with "-" (a frame counted from the end, "-5:10"; an axis, "-z").
_DASH_VALUE_OPTIONS = frozenset({"--frames", "--up", "--forward"})


def _attach_dash_values(argv: list[str]) -> list[str]:
    """``--frames -5:10`` as ``--frames=-5:10`` (and ``--up -z``): argparse takes a value that
    starts with "-" and is not a plain number for an option (a usage error)."""
    joined: list[str] = []
    pending = iter(argv)
    for arg in pending:
        if arg == "--":
            joined += [arg, *pending]
            break
        if arg in _DASH_VALUE_OPTIONS:
            value = next(pending, None)
            if value is not None and value[:1] == "-" and value[1:2] not in ("", "-"):
                joined.append(f"{arg}={value}")
                continue
            joined += [arg] if value is None else [arg, value]
            continue
        joined.append(arg)
    return joined


def main(argv: list[str] | None = None) -> int:
    argv = _attach_dash_values(sys.argv[1:] if argv is None else argv)
    parser = build_parser(_command(argv))
    args, extras = parser.parse_known_args(argv)
    if extras:  # answered by the command's own parser, which knows its flags
        command = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
        sub = command.choices[args.command]
        sub.error(unknown_arguments_message(extras, sub))
    level = logging.ERROR if args.quiet else (logging.DEBUG if args.verbose else logging.INFO)
    handler = logging.StreamHandler(sys.stderr)
    handler.setFormatter(logging.Formatter("%(levelname)s %(name)s: %(message)s"))
    if not args.verbose:  # other packages' INFO lines (matplotlib's "generated new fontManager")
        handler.addFilter(lambda r: r.levelno >= logging.WARNING or r.name.startswith(_OURS))
    logging.basicConfig(level=level, handlers=[handler])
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
    except Exception as err:  # the boundary: any other error is a bug, said in one line
        if args.traceback:
            raise
        print(
            f"star: internal error: {type(err).__name__}: {err} (see --traceback)", file=sys.stderr
        )
        return ExitStatus.INTERNAL
