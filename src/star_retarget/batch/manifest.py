"""A batch's record of its work: ``manifest.jsonl`` and ``summary.csv`` in the output folder.

The manifest has one JSON object per line, one line per (input, target) finished: the
request (input path and content hash, target and its hash, method, options, checkpoint hash
and every other setting that changes the outputs) and what came of it (each output's path,
SHA-256 and size, frames, seconds, when, the error, Pen before/after with ``--pen``). A
rerun skips an item whose last line has the same request, no error and every output still
there at its recorded size; anything else is redone.

Why it survives ``kill -9``: a line is appended with one ``os.write`` only after every
output of the item has been renamed into place, so a line never names an output that is not
there; an item killed before its line is unfinished and is redone, writing the same bytes. A
line cut short (the disk filled) is ignored when read, and the manifest is rewritten
atomically without it before anything is appended.
"""

from __future__ import annotations

import contextlib
import csv
import dataclasses
import hashlib
import json
import logging
import math
import os
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .. import io
from ..core import Character
from ..errors import StarError, StarInputError, check_regular
from ..io._documents import loads_json
from ..rig.joint_maps import NameMap

__all__ = [
    "MANIFEST_NAME",
    "SUMMARY_NAME",
    "ManifestRecord",
    "ManifestWriter",
    "character_sha256",
    "file_sha256",
    "name_map_sha256",
    "read_manifest",
    "write_summary",
]

log = logging.getLogger(__name__)

MANIFEST_NAME = "manifest.jsonl"
SUMMARY_NAME = "summary.csv"
_MAX_LINE_BYTES = 1 << 20  # a line is under 2 KiB; one far longer is not ours

# Read in 1 MiB blocks, so that hashing a long clip does not hold it.
_BLOCK_BYTES = 1 << 20


def _os_error(path: Path, verb: str, err: OSError) -> StarInputError:
    return StarInputError(path, f"cannot {verb}: {err.strerror or err}")


def file_sha256(path: str | os.PathLike) -> str:
    """The hex SHA-256 of a file's bytes."""
    digest = hashlib.sha256()
    with open(path, "rb") as stream:
        while block := stream.read(_BLOCK_BYTES):
            digest.update(block)
    return digest.hexdigest()


def character_sha256(character: Character) -> str:
    """The hex SHA-256 of a character: its file's bytes (a GLB target's output is that file,
    rewritten), or for a character made in memory its name, arrays and skeleton."""
    if file := character.metadata.get("file"):
        return file_sha256(file)
    digest = hashlib.sha256(character.name.encode())
    skeleton = character.skeleton
    digest.update(json.dumps([skeleton.joint_names, skeleton.parents]).encode())
    for array in (skeleton.offsets_cm, character.rest_vertices_cm, character.faces,
                  character.skinning_weights):  # fmt: skip
        digest.update(np.ascontiguousarray(array).tobytes())
    return digest.hexdigest()


def name_map_sha256(name_map: NameMap) -> str:
    """The hex SHA-256 of a rig naming's content (``--joint-map``)."""
    fields = {f.name: getattr(name_map, f.name) for f in dataclasses.fields(name_map)}
    plain = {k: dict(v) if isinstance(v, Mapping) else v for k, v in fields.items()}
    return hashlib.sha256(json.dumps(plain, sort_keys=True).encode()).hexdigest()


@dataclass(frozen=True)
class ManifestRecord:
    """One line of the manifest: an item's request and what came of it.

    Attributes:
        input: the clip's path relative to the source folder, with "/".
        target: the target's name (its folder under the output folder with several).
        request: every setting that changes the outputs, each a JSON value: input_sha256,
            target_sha256, source_sha256, method, options, checkpoint_sha256, root, feet,
            clip, frames, joint_map_sha256, star_version (the formats are the outputs).
        outputs: per output, {"path": relative to the output folder, "sha256", "bytes"}.
        frames: frames retargeted (None on error).
        seconds: the item's compute time in its worker, s.
        finished_at: when its line was written, UTC, ISO 8601.
        error: why it failed (one line), or None.
        pen_before_pct: with --pen, Copy's Pen on the target, %.
        pen_after_pct: with --pen, the result's Pen, %.
    """

    input: str
    target: str
    request: dict[str, object]
    outputs: list[dict[str, object]] = field(default_factory=list)
    frames: int | None = None
    seconds: float = 0.0
    finished_at: str = ""
    error: str | None = None
    pen_before_pct: float | None = None
    pen_after_pct: float | None = None

    @property
    def key(self) -> tuple[str, str]:
        """(input, target): an item; its last line is the one that counts."""
        return self.input, self.target

    def is_done(
        self, request: Mapping[str, object], outputs: Iterable[str], out_dir: Path, pen: bool
    ) -> bool:
        """True if this line finished ``request`` with ``outputs`` among its outputs (paths
        relative to ``out_dir``), each still there at its recorded size, and (``pen``) has
        its Pen scores."""
        if self.error is not None or self.request != request:
            return False
        if pen and self.pen_after_pct is None:
            return False
        sizes = {str(o["path"]): o["bytes"] for o in self.outputs}
        for name in outputs:
            try:
                if name not in sizes or (out_dir / name).stat().st_size != sizes[name]:
                    return False
            except OSError:
                return False
        return True

    def to_line(self) -> bytes:
        """The record as one JSON line, newline included."""
        return (json.dumps(dataclasses.asdict(self), sort_keys=True) + "\n").encode()


def _is_number(value: object) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)


def _is_count(value: object) -> bool:
    return isinstance(value, int) and not isinstance(value, bool) and value >= 0


def _is_outputs(value: object) -> bool:
    return isinstance(value, list) and all(
        isinstance(o, dict) and isinstance(o.get("path"), str)
        and isinstance(o.get("sha256"), str) and _is_count(o.get("bytes"))
        for o in value
    )  # fmt: skip


# Field -> (test, what it must be): every line is checked before it is used, so a hand-edited
# or foreign line is one warning and its item is redone.
_FIELDS: dict[str, tuple[Callable[[object], bool], str]] = {
    "input": (lambda v: isinstance(v, str), "a path"),
    "target": (lambda v: isinstance(v, str), "a target name"),
    "request": (lambda v: isinstance(v, dict), "an object"),
    "outputs": (_is_outputs, 'a list of {"path", "sha256", "bytes"}'),
    "frames": (lambda v: v is None or _is_count(v), "a frame count or null"),
    "seconds": (_is_number, "a number"),
    "finished_at": (lambda v: isinstance(v, str), "a time"),
    "error": (lambda v: v is None or isinstance(v, str), "a message or null"),
    "pen_before_pct": (lambda v: v is None or _is_number(v), "a number or null"),
    "pen_after_pct": (lambda v: v is None or _is_number(v), "a number or null"),
}
_REQUIRED = ("input", "target", "request")


def _parse(line: bytes, path: Path) -> ManifestRecord | str:
    """The record of one line, or why it cannot be used."""
    try:
        document = loads_json(line, path, "the line", max_bytes=_MAX_LINE_BYTES)
    except StarInputError as err:
        return err.cause
    if not isinstance(document, dict):
        return "not a JSON object"
    if unknown := sorted(set(document) - set(_FIELDS)):
        return f"unknown key {unknown[0]!r}"
    if missing := [k for k in _REQUIRED if k not in document]:
        return f"no {missing[0]!r}"
    for key, value in document.items():
        test, what = _FIELDS[key]
        if not test(value):
            return f"{key} must be {what}, got {json.dumps(value)[:40]}"
    return ManifestRecord(**document)


def read_manifest(path: Path) -> tuple[dict[tuple[str, str], ManifestRecord], bool]:
    """The last record of each item in a manifest, and whether the file is tidy.

    A line that cannot be used (torn, hand-edited, foreign) is logged as a warning naming
    its line number and why; its item is redone.

    Returns:
        (key -> record, tidy): tidy is False if a line could not be read, the file does not
        end in a newline, or an item has more than one line (then ``ManifestWriter`` rewrites
        it). A missing file is empty and tidy.
    Raises:
        StarInputError: if the manifest exists but is not a regular file or cannot be read.
    """
    if not os.path.lexists(path):
        return {}, True
    check_regular(path)
    try:
        data = path.read_bytes()
    except OSError as err:
        raise _os_error(path, "read", err) from err
    records: dict[tuple[str, str], ManifestRecord] = {}
    tidy = data.endswith(b"\n") or not data
    lines = data.splitlines()
    for number, line in enumerate(lines, 1):
        record = _parse(line, path)
        if isinstance(record, str):
            log.warning("%s line %d: %s; its item is redone", path, number, record)
            tidy = False
            continue
        records[record.key] = record
    return records, tidy and len(records) == len(lines)


# The folder locks this process holds. A forked worker would share them (flock locks belong to
# the open file, which a fork copies) and keep the folder locked after the batch is killed.
_HELD_LOCKS: set[int] = set()


def _drop_locks_in_child() -> None:
    for fd in _HELD_LOCKS:
        with contextlib.suppress(OSError):
            os.close(fd)
    _HELD_LOCKS.clear()


if hasattr(os, "register_at_fork"):
    os.register_at_fork(after_in_child=_drop_locks_in_child)


class ManifestWriter:
    """Appends records to a batch's manifest; only one batch writes a folder at a time.

    Use as a context manager: entering locks the output folder (``flock``, released when the
    process ends however it ends) and, given an untidy manifest, rewrites it atomically from
    ``records``; ``append`` adds one line with one ``os.write``.
    """

    def __init__(
        self, out_dir: Path, records: Mapping[tuple[str, str], ManifestRecord], tidy: bool
    ) -> None:
        self.path = out_dir / MANIFEST_NAME
        self._out_dir = out_dir
        self._records = records
        self._tidy = tidy
        self._stack = contextlib.ExitStack()
        self._fd = -1

    def __enter__(self) -> ManifestWriter:
        with self._stack as stack:
            self._lock(stack)
            if not self._tidy:
                with io.atomic_write(self.path, "wb") as stream:
                    for record in self._records.values():
                        stream.write(record.to_line())
            try:
                self._fd = os.open(self.path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o666)
            except OSError as err:
                raise _os_error(self.path, "write", err) from err
            stack.callback(os.close, self._fd)
            self._stack = stack.pop_all()
        return self

    def __exit__(self, *exc_info: object) -> None:
        self._stack.close()

    def _lock(self, stack: contextlib.ExitStack) -> None:
        try:
            import fcntl
        except ImportError:  # not POSIX: no lock
            return
        fd = os.open(self._out_dir, os.O_RDONLY)
        stack.callback(os.close, fd)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise StarError(f"{self._out_dir}: another star retarget is writing here") from None
        _HELD_LOCKS.add(fd)
        stack.callback(_HELD_LOCKS.discard, fd)

    def append(self, record: ManifestRecord) -> None:
        """Add one line, in one write (see the module docstring)."""
        line = memoryview(record.to_line())
        try:
            while line:
                line = line[os.write(self._fd, line) :]
        except OSError as err:
            raise _os_error(self.path, "write", err) from err


_SUMMARY_COLUMNS = ("input", "target", "status", "frames", "seconds", "pen_before_pct",
                    "pen_after_pct", "outputs", "error")  # fmt: skip


def write_summary(path: Path, rows: Iterable[Mapping[str, object]]) -> None:
    """``summary.csv``: one row per item of the run (status done / skipped / failed), atomically.

    Args:
        path: the file.
        rows: mappings with the keys of ``_SUMMARY_COLUMNS`` (None is written empty;
            ``outputs`` a sequence, joined with " ").
    """
    with io.atomic_write(path, "w") as stream:
        writer = csv.DictWriter(stream, _SUMMARY_COLUMNS, lineterminator="\n")
        writer.writeheader()
        for row in rows:
            cells = {k: " ".join(v) if k == "outputs" else v for k, v in row.items()}
            writer.writerow({k: "" if v is None else v for k, v in cells.items()})
