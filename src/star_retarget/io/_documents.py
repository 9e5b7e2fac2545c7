"""JSON documents a user can hand us (joint maps, manifest lines, model-file metadata),
parsed within bounds: a size cap, and a nesting depth no real document comes near.

``json.loads`` recurses once per level, so ``[[[[...`` 100,000 deep is a ``RecursionError``,
and a document of a few hundred levels parses but breaks the next recursive walk over it
(``json.dumps``, a dataclass's ``asdict``). ``MAX_DEPTH`` levels are ten times the deepest
document we write (a manifest line: 4).
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

from ..errors import StarInputError

__all__ = ["MAX_DEPTH", "check_depth", "loads_json"]

MAX_DEPTH = 40


def check_depth(value: Any, source: str | os.PathLike, what: str) -> None:
    """Refuse a parsed document nested deeper than ``MAX_DEPTH`` (walked without recursion).

    Raises:
        StarInputError: naming ``what``.
    """
    pending = [(value, 1)]
    while pending:
        node, depth = pending.pop()
        if depth > MAX_DEPTH:
            raise StarInputError(source, f"{what}: nested deeper than {MAX_DEPTH} levels")
        if isinstance(node, dict):
            pending.extend((v, depth + 1) for v in node.values())
        elif isinstance(node, list):
            pending.extend((v, depth + 1) for v in node)


def loads_json(text: str | bytes, source: str | os.PathLike, what: str, *, max_bytes: int) -> Any:
    """Parse a JSON document of at most ``max_bytes`` and ``MAX_DEPTH`` levels.

    Args:
        text: the document.
        source: the file it came from, for the message.
        what: what it is, e.g. "joint map" or "metadata 'model_config'".
        max_bytes: the largest document accepted.
    Returns:
        The parsed value.
    Raises:
        StarInputError: one line naming ``source``, ``what`` and the cause.
    """
    if len(text) > max_bytes:
        raise StarInputError(source, f"{what}: {len(text):,} bytes, more than {max_bytes:,}")
    try:
        value = json.loads(text)
    except RecursionError:
        raise StarInputError(source, f"{what}: nested deeper than {MAX_DEPTH} levels") from None
    except (ValueError, UnicodeDecodeError) as err:  # JSONDecodeError is a ValueError
        raise StarInputError(source, f"{what} is not JSON: {err}") from err
    check_depth(value, Path(source), what)
    return value
