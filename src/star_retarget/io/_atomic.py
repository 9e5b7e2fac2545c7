"""Atomic writes: a temporary file in the target folder, renamed over the target on success.

The temporary file is ``.NAME.PID.XXXXXXXX.tmp`` beside the target. Any exception (Ctrl-C, and
SIGTERM, which the CLI turns into one) removes it; a process killed outright (``kill -9``)
cannot, so each write first removes the stale temporary files of ours in its folder: those
whose writer process is gone. A live writer's file is never touched.

Every OS failure (an unwritable folder, a parent that is a file, a target that is a folder,
a full disk) is a ``StarInputError`` naming the path, so the CLI prints it as one line.
``output_guard.check_outputs`` finds most of them before any work is done.
"""

from __future__ import annotations

import contextlib
import os
import re
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import IO

from ..errors import StarInputError

__all__ = ["atomic_write", "remove_stale_temporaries"]

_TEMP_NAME = re.compile(r"\.(?P<name>.+)\.(?P<pid>\d+)\.[A-Za-z0-9_]{8}\.tmp")


def _cannot_write(path: Path, err: OSError) -> StarInputError:
    return StarInputError(path, f"cannot write: {err.strerror or err}")


def _is_running(pid: int) -> bool:
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # another user's live process
        return True
    return True


def remove_stale_temporaries(folder: Path) -> list[Path]:
    """Remove our temporary files in ``folder`` whose writing process no longer runs.

    Returns:
        The files removed.
    """
    removed = []
    with contextlib.suppress(OSError), os.scandir(folder) as entries:
        for entry in entries:
            match = _TEMP_NAME.fullmatch(entry.name)
            if match is None or not entry.is_file(follow_symlinks=False):
                continue
            if not _is_running(int(match["pid"])):
                with contextlib.suppress(FileNotFoundError):
                    os.unlink(entry.path)
                    removed.append(Path(entry.path))
    return removed


@contextlib.contextmanager
def atomic_write(
    path: str | os.PathLike, mode: str = "wb", *, remove_stale: bool = True
) -> Iterator[IO]:
    """Open a temporary file beside ``path``; on a clean exit rename it to ``path``.

    On any exception (KeyboardInterrupt included) the temporary file is removed and
    ``path`` is left as it was, so no reader ever sees half a file. ``remove_stale`` first
    removes the folder's stale temporaries (``remove_stale_temporaries``, a scan of the
    folder); a writer of many files that did that once for each folder passes False.

    Raises:
        StarInputError: if the folder cannot be made or written, or ``path`` is a folder
            (an ``OSError`` of the write itself, such as a full disk, becomes one as well).
    """
    path = Path(path)
    if path.is_dir():
        raise StarInputError(path, "cannot write: it is a folder")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        if remove_stale:
            remove_stale_temporaries(path.parent)
        fd, tmp = tempfile.mkstemp(
            dir=path.parent, prefix=f".{path.name}.{os.getpid()}.", suffix=".tmp"
        )
    except OSError as err:
        raise _cannot_write(path, err) from err
    try:
        # mkstemp creates 0600; a written file gets the permissions open() would give it.
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)
        with os.fdopen(fd, mode, **({} if "b" in mode else {"encoding": "utf-8"})) as stream:
            yield stream
        os.replace(tmp, path)
    except BaseException as err:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        if isinstance(err, OSError):
            raise _cannot_write(path, err) from err
        raise
