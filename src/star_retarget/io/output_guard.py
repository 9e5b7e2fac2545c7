"""The one rule for outputs (issue 35): no command changes a file it did not write.

1. No output is an input. ``check_outputs`` compares every output, resolved and by
   ``os.path.samefile``, with every input of any kind (motion, character, joint map,
   checkpoint, config), and proves each output's folder writable (a probe file made and
   removed there) before the first output is written.
2. A folder a command fills with many files (a batch's OUT_DIR, a ``star view`` folder) is
   claimed by a marker file, ``MARKER_NAME``: its first line names the command, then one
   line per file the command wrote (relative, "/"), appended before the file is renamed into
   place, so a file killed mid-write is still ours on the rerun. A folder that must be ours
   (``exclusive``) is written only if it is empty or holds that command's marker; in any
   folder, only a file the marker lists may be replaced or removed (``OwnedFolder``).
3. A run folder (``star train --out``) is new or empty unless it is resumed
   (``check_run_folder``).

Every refusal is a ``StarInputError`` naming the path, so the CLI prints it as one line,
and it comes before any output is written.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Iterable
from pathlib import Path

from ..errors import StarInputError, check_regular
from ._atomic import atomic_write

__all__ = [
    "MARKER_NAME",
    "Inputs",
    "OwnedFolder",
    "check_outputs",
    "check_run_folder",
    "is_inside",
]

MARKER_NAME = ".star-outputs"
_HEADER = "# written by star-retarget: "


class Inputs:
    """The files a command reads, for the question "is this output one of them?".

    Found by resolved path, and by (device, inode) for a hard link or a path through a
    link; each lookup is O(1), so a batch of thousands of clips checks every output fast.
    """

    def __init__(self, paths: Iterable[str | os.PathLike | None]) -> None:
        self._by_path: dict[Path, Path] = {}
        self._by_inode: dict[tuple[int, int], Path] = {}
        for path in (Path(p) for p in paths if p is not None):
            self._by_path.setdefault(path.resolve(), path)
            with contextlib.suppress(OSError):
                info = path.stat()
                self._by_inode.setdefault((info.st_dev, info.st_ino), path)

    def find(self, output: str | os.PathLike) -> Path | None:
        """The input that ``output`` is, or None."""
        output = Path(output)
        if (source := self._by_path.get(output.resolve())) is not None:
            return source
        try:
            info = output.stat()
        except OSError:
            return None
        return self._by_inode.get((info.st_dev, info.st_ino))


def _probe(folder: Path, output: Path) -> None:
    """Make and remove a file in ``folder``: the only test of writability that holds for
    root, read-only mounts and /proc alike (``os.access`` says yes to root everywhere)."""
    try:
        fd, probe = tempfile.mkstemp(dir=folder, prefix=".star-probe.")
    except OSError as err:
        raise StarInputError(output, f"cannot write: {err.strerror or err}") from err
    os.close(fd)
    with contextlib.suppress(FileNotFoundError):
        os.unlink(probe)


def check_outputs(
    outputs: Iterable[str | os.PathLike],
    inputs: Inputs | Iterable[str | os.PathLike | None] = (),
) -> None:
    """Check, before any work, that every output can be written and none is an input.

    An output is refused if it resolves to an input file (or the same file through a link),
    is named twice, is a folder or a special file (a FIFO, a device), has a file where a
    parent folder should be, or would go into a folder where no file can be made. A write
    can still fail later (a full disk), but never half-way through a list of outputs for a
    reason known in advance.

    Args:
        outputs: the files to be written.
        inputs: every file read, of any kind (None entries are skipped), or ``Inputs``.
    Raises:
        StarInputError: naming the first output that cannot be written, and why.
    """
    sources = inputs if isinstance(inputs, Inputs) else Inputs(inputs)
    seen: set[Path] = set()
    probed: set[Path] = set()
    for output in map(Path, outputs):
        if (source := sources.find(output)) is not None:
            raise StarInputError(output, f"refusing to overwrite the input {source}")
        resolved = output.resolve()
        if resolved in seen:
            raise StarInputError(output, "named twice as an output")
        seen.add(resolved)
        if output.is_dir():
            raise StarInputError(output, "cannot write: it is a folder")
        if output.exists():
            check_regular(output, "cannot write")
        folder = resolved.parent
        while not folder.exists():  # the nearest existing ancestor must be a writable folder
            folder = folder.parent
        if not folder.is_dir():
            raise StarInputError(output, f"cannot write: {folder} is a file, not a folder")
        if folder not in probed:
            _probe(folder, output)
            probed.add(folder)


def _is_relative(line: str) -> bool:
    """A marker line that names a file inside the folder (a hand-edited "../x" or "/x" is
    no file of ours, so it is never replaced nor removed)."""
    parts = line.split("/")
    return bool(line) and not line.startswith("/") and ".." not in parts and "" not in parts


def is_inside(path: str | os.PathLike, folder: str | os.PathLike) -> bool:
    """Whether ``path`` is ``folder`` or under it, links resolved."""
    return Path(path).resolve().is_relative_to(Path(folder).resolve())


class OwnedFolder:
    """A folder a command writes many files into, and the files in it that are its own.

    Open it with ``open``; ``check`` each planned file before any is written, ``record``
    files just before writing them, and ``forget`` what was removed.

    Attributes:
        folder: the folder (links resolved).
        command: the command that owns it, e.g. "star view".
        owned: the relative paths ("/") of the files the command wrote there.
    """

    def __init__(self, folder: Path, command: str, owned: Iterable[str]) -> None:
        self.folder, self.command, self.owned = folder, command, set(owned)

    @property
    def marker(self) -> Path:
        return self.folder / MARKER_NAME

    @classmethod
    def open(
        cls,
        folder: str | os.PathLike,
        command: str,
        *,
        exclusive: bool,
        also_owned: Iterable[str] = (),
    ) -> OwnedFolder:
        """The folder's owned files, read from its marker; nothing is written.

        Args:
            folder: the output folder; it need not exist.
            command: the owning command; a marker of another command is refused.
            exclusive: refuse a folder that holds files but no marker of ``command``.
            also_owned: files to count as ours without a marker line (a batch folder
                written before markers existed: its manifest's outputs).
        Raises:
            StarInputError: for a path that is not a folder, an unreadable marker, another
                command's marker, or (``exclusive``) a folder of files that are not ours.
        """
        folder = Path(os.path.realpath(folder))  # a link to a folder writes into the folder
        if folder.exists() and not folder.is_dir():
            raise StarInputError(folder, "exists and is not a folder")
        marker = folder / MARKER_NAME
        owned = set(also_owned)
        if marker.exists():
            check_regular(marker, "cannot read")
            try:
                lines = marker.read_text(encoding="utf-8").splitlines()
            except (OSError, UnicodeDecodeError) as err:
                raise StarInputError(marker, f"cannot read: {err}") from err
            if not lines or lines[0] != _HEADER + command:
                found = lines[0].removeprefix(_HEADER) if lines else "nothing"
                raise StarInputError(
                    folder, f"was written by {found}, not {command}; choose another folder"
                )
            owned.update(line for line in lines[1:] if _is_relative(line))
        elif exclusive and not owned and folder.is_dir() and any(folder.iterdir()):
            raise StarInputError(
                folder,
                f"holds files that {command} did not write (no {MARKER_NAME}); "
                "not writing into it: choose an empty or new folder",
            )
        return cls(folder, command, owned)

    def check(self, relative: str, inputs: Inputs) -> None:
        """Refuse a planned file that is an input, or that exists and is not ours.

        Args:
            relative: the file's path in the folder, with "/".
            inputs: the files the command reads.
        Raises:
            StarInputError: naming the file.
        """
        path = self.folder / relative
        if (source := inputs.find(path)) is not None:
            raise StarInputError(path, f"refusing to overwrite the input {source}")
        if relative in self.owned and not path.is_symlink():
            return
        if os.path.lexists(path):
            raise StarInputError(
                path,
                f"exists and was not written by {self.command}; not replacing it: "
                "move it, or choose another output folder",
            )

    def record(self, relatives: Iterable[str]) -> None:
        """Add files to the marker (made with its header if absent), in one append, before
        they are written: a file whose write is cut short stays ours."""
        new = [r for r in dict.fromkeys(relatives) if r not in self.owned]
        header = "" if self.marker.exists() else _HEADER + self.command + "\n"
        text = header + "".join(f"{r}\n" for r in new)
        if not text:
            return
        try:
            self.folder.mkdir(parents=True, exist_ok=True)
            fd = os.open(self.marker, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o666)
            try:
                data = memoryview(text.encode("utf-8"))
                while data:
                    data = data[os.write(fd, data) :]
            finally:
                os.close(fd)
        except OSError as err:
            raise StarInputError(self.marker, f"cannot write: {err.strerror or err}") from err
        self.owned.update(new)

    def rewrite(self, relatives: Iterable[str]) -> None:
        """Make the marker list exactly ``relatives`` (atomically), after stale files of ours
        were removed."""
        self.owned = set(relatives)
        with atomic_write(self.marker, "w") as stream:
            stream.write(_HEADER + self.command + "\n")
            stream.writelines(f"{r}\n" for r in sorted(self.owned))


def check_run_folder(out: str | os.PathLike, *, resume: bool) -> None:
    """A training run's folder: new, or empty, unless ``resume`` continues it.

    Raises:
        StarInputError: for a file or special file, a folder under a file, one where nothing
            can be written, or (without ``resume``) a folder that already holds files.
    """
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise StarInputError(out, "--out is a file; the run folder must be a folder")
    if not resume and out.is_dir() and any(out.iterdir()):
        raise StarInputError(
            out, "holds files (an earlier run?); continue it with --resume, or choose a new --out"
        )
    folder = out
    while not folder.exists():
        folder = folder.parent
    if not folder.is_dir():
        raise StarInputError(out, f"cannot write: {folder} is a file, not a folder")
    _probe(folder, out)
