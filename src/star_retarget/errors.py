"""The error family of star-retarget.

Library code raises these; only ``cli`` turns them into one line on stderr and an exit code.
``check_regular`` is the one refusal of a path that is not a regular file, for every reader
of files (``io``) and the config loader alike.
"""

from __future__ import annotations

import os
import stat
from pathlib import Path

__all__ = ["StarDependencyError", "StarError", "StarInputError", "check_regular"]


class StarError(Exception):
    """Base class of every error a user can act on."""


class StarInputError(StarError):
    """A file we cannot use, and why. The CLI prints it as one line."""

    def __init__(self, path: str | os.PathLike, cause: str) -> None:
        self.path, self.cause = Path(path), cause
        super().__init__(f"{self.path}: {cause}")

    def __reduce__(self) -> tuple[type, tuple[Path, str]]:
        # Rebuilt from (path, cause), not from the message: errors cross process boundaries
        # (``star evaluate``'s workers) by pickle.
        return type(self), (self.path, self.cause)


class StarDependencyError(StarError):
    """A dependency is missing; the message names the extra (or the package) to install."""

    def __init__(self, package: str, extra: str | None) -> None:
        self.package, self.extra = package, extra
        if extra is None:  # a dependency of the default install: the install is broken
            super().__init__(f"this needs the package '{package}': pip install '{package}'")
            return
        super().__init__(
            f"this needs the optional package '{package}': pip install 'star-retarget[{extra}]'"
        )

    def __reduce__(self) -> tuple[type, tuple[str, str | None]]:
        return type(self), (self.package, self.extra)


_SPECIAL_KINDS = (
    (stat.S_ISFIFO, "a FIFO"),
    (stat.S_ISCHR, "a character device"),
    (stat.S_ISBLK, "a block device"),
    (stat.S_ISSOCK, "a socket"),
)


def check_regular(path: str | os.PathLike, verb: str = "cannot read") -> None:
    """Refuse, before it is opened, a path that is not a regular file (links followed).

    Args:
        path: the file.
        verb: the message's start, e.g. "cannot read" or "cannot write".
    Raises:
        StarInputError: for a missing path, a folder, a FIFO, a device or a socket.
    """
    try:
        mode = os.stat(path).st_mode
    except OSError as err:
        raise StarInputError(path, f"{verb} file: {err.strerror or err}") from err
    if stat.S_ISREG(mode):
        return
    if stat.S_ISDIR(mode):
        raise StarInputError(path, f"{verb}: it is a folder, not a file")
    kind = next((name for test, name in _SPECIAL_KINDS if test(mode)), "a special file")
    raise StarInputError(path, f"{verb}: it is {kind}, not a regular file")
