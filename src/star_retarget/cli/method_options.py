"""The options of a retargeting method: --checkpoint, --runtime and --option KEY=VALUE.

``--runtime R`` is the star method's ``runtime`` option (``--option runtime=R``), a flag of
its own because it names what runs the network, not how the method behaves.

Shared by ``star retarget``, ``star evaluate``, ``star render`` and ``star view``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from ..config import parse_overrides
from ..errors import StarError
from ..retarget.star import RUNTIMES

__all__ = ["add_method_options", "method_options"]


def add_method_options(parser: argparse.ArgumentParser, option_help: str) -> None:
    parser.add_argument(
        "--checkpoint",
        type=Path,
        help="model file for star / star_optimize (default: the model shipped in the package)",
    )
    parser.add_argument(
        "--runtime",
        choices=RUNTIMES,
        help="what runs star's network: torch (default) or onnxruntime (the onnx extra)",
    )
    parser.add_argument(
        "--option",
        dest="options",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help=option_help,
    )


def method_options(args: argparse.Namespace) -> dict[str, object]:
    """The ``--option`` settings by name (strings, converted by the method's config), with
    ``--runtime`` as ``runtime``.

    Raises:
        StarError: if ``--runtime`` and ``--option runtime=`` disagree.
    """
    options = parse_overrides(args.options, "--option")
    if args.runtime is not None and options.setdefault("runtime", args.runtime) != args.runtime:
        raise StarError(f"--runtime {args.runtime} and --option runtime={options['runtime']}")
    return options
