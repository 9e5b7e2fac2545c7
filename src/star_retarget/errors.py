"""The error family of star-retarget.

Library code raises these; only ``cli`` turns them into one line on stderr and an exit code.
"""

from __future__ import annotations

import os
from pathlib import Path

__all__ = ["StarError", "StarInputError", "StarDependencyError"]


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
