"""Small pieces of the commands' English."""

from __future__ import annotations

__all__ = ["count"]


def count(number: int, noun: str) -> str:
    """``1 frame``, ``2 frames``: the number and its noun, plural unless it is one."""
    return f"{number} {noun}{'' if number == 1 else 's'}"
