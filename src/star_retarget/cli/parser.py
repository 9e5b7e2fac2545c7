"""The argument parser of every ``star`` command: one-line usage errors with "did you mean".

argparse answers a mistyped choice or flag with the whole usage block and no suggestion;
here a usage error is one line that names the fix, e.g.

    star retarget: error: --method 'stra': did you mean 'star'? (choose from copy, optimize,
    star, star_optimize; star retarget --help lists every option)

Help texts are plain text: the double backticks of the docstrings they come from (reST
literals) are dropped.
"""

from __future__ import annotations

import argparse
import difflib
from collections.abc import Iterable
from typing import Any, NoReturn

__all__ = ["StarParser", "did_you_mean", "unknown_arguments_message"]


def did_you_mean(word: str, candidates: Iterable[str]) -> str:
    """The suggestion ' did you mean X?' for the candidates closest to ``word`` (difflib), or ''."""
    close = difflib.get_close_matches(word, list(candidates), n=2, cutoff=0.6)
    if not close:
        return ""
    return " did you mean " + " or ".join(repr(c) for c in close) + "?"


def unknown_arguments_message(extras: list[str], parser: argparse.ArgumentParser) -> str:
    """The one-line cause for arguments ``parser`` does not take, with suggestions for flags."""
    flags = [s for action in parser._actions for s in action.option_strings]
    parts = []
    for extra in extras:
        flag = extra.split("=", 1)[0]
        hint = did_you_mean(flag, flags) if flag.startswith("-") else ""
        parts.append(f"{extra!r}{':' if hint else ''}{hint}")
    noun = "argument" if len(extras) == 1 else "arguments"
    return f"unrecognized {noun} " + "; ".join(parts)


class StarParser(argparse.ArgumentParser):
    """``ArgumentParser`` whose usage errors are one line and whose help has no reST marks."""

    def _check_value(self, action: argparse.Action, value: Any) -> None:
        # argparse's own check, with a suggestion from the choices in its message.
        if action.choices is not None and value not in action.choices:
            choices = [str(c) for c in action.choices]
            hint = did_you_mean(str(value), choices)
            raise argparse.ArgumentError(
                action, f"{value!r}:{hint or ' not a choice;'} (choose from {', '.join(choices)})"
            )

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: error: {message} ({self.prog} --help lists every option)\n")

    def format_help(self) -> str:
        return super().format_help().replace("``", "")
