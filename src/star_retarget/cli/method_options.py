"""The options of a retargeting method: --checkpoint and --option KEY=VALUE.

Shared by ``star retarget``, ``star evaluate``, ``star render`` and ``star view``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from ..config import parse_overrides

__all__ = ["add_method_options", "method_options"]


def add_method_options(parser: argparse.ArgumentParser, option_help: str) -> None:
    parser.add_argument(
        "--checkpoint",
        type=Path,
        help="model file for star / star_optimize (default: the model shipped in the package)",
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
    """The ``--option`` settings by name (strings, converted by the method's config)."""
    return parse_overrides(args.options, "--option")
