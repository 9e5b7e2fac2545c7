"""Batch mode: every motion file of a folder onto one target, with a progress bar.

Outputs are named after the clip (``Angry.bvh.gz`` -> ``OUT/Angry.bvh``, ``OUT/Angry.glb``)
and written atomically one by one. A file that cannot be used (``StarInputError``: unreadable,
an unknown rig, a rotating intermediate joint) is recorded in its ``BatchItem`` and the batch
goes on; any other error (an unknown method, a method that cannot run) stops it.
"""

from __future__ import annotations

import logging
import os
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

from tqdm import tqdm
from tqdm.contrib.logging import logging_redirect_tqdm

from .. import io
from ..core import Character
from ..errors import StarError, StarInputError
from .api import OUTPUT_FORMATS, retarget, save_result
from .footlock import check_feet_mode
from .methods import build_method
from .root import DEFAULT_ROOT, check_root_policy

__all__ = ["BatchItem", "motion_files", "retarget_folder"]

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class BatchItem:
    """One input file of a batch and what became of it.

    Attributes:
        motion_path: the input clip.
        outputs: the files written for it (empty if it failed).
        error: why it failed, or None.
    """

    motion_path: Path
    outputs: tuple[Path, ...] = ()
    error: StarInputError | None = None


def _clip_stem(path: Path) -> str:
    """The file name without its motion suffix (".bvh.gz" before ".gz")."""
    name = path.name
    for suffix in sorted(io.supported_suffixes()["motion"], key=len, reverse=True):
        if name.lower().endswith(suffix):
            return name[: -len(suffix)]
    return path.stem


def motion_files(folder: str | os.PathLike) -> list[Path]:
    """The motion files directly in ``folder`` (registered motion suffixes), sorted by name.

    Raises:
        StarInputError: if ``folder`` is not a folder, holds no motion file, or two files
            would give the same output name (``a.bvh`` and ``a.bvh.gz``).
    """
    folder = Path(folder)
    if not folder.is_dir():
        raise StarInputError(folder, "not a folder")
    suffixes = io.supported_suffixes()["motion"]
    files = sorted(p for p in folder.iterdir() if p.is_file() and p.name.lower().endswith(suffixes))
    if not files:
        raise StarInputError(folder, f"no motion files ({', '.join(suffixes)}) in this folder")
    stems: dict[str, Path] = {}
    for path in files:
        if (other := stems.setdefault(_clip_stem(path), path)) is not path:
            raise StarInputError(folder, f"{other.name} and {path.name} would share one output")
    return files


def retarget_folder(
    folder: str | os.PathLike,
    target: Character,
    out_dir: str | os.PathLike,
    *,
    source: Character | None = None,
    method: str = "copy",
    checkpoint: str | os.PathLike | None = None,
    options: Mapping[str, object] | None = None,
    root: str = DEFAULT_ROOT,
    feet: str | None = None,
    formats: tuple[str, ...] = ("bvh",),
    progress: bool = True,
) -> list[BatchItem]:
    """Retarget every motion file of ``folder`` onto ``target`` (see ``retarget``).

    Args:
        folder: the folder of source clips (not searched recursively).
        target: the target character (canonical skeleton).
        out_dir: where the outputs go; created if needed.
        source: the source character shared by all clips, or None (mesh-less rig).
        method: a registered method name.
        checkpoint: a trained model file, for the methods that need one.
        options: method settings (see ``retarget``).
        root: the root-motion policy (see ``retarget``).
        feet: None or "lock" (see ``retarget``).
        formats: output formats per clip, from ``OUTPUT_FORMATS``.
        progress: show a tqdm bar on stderr (only when stderr is a terminal).
    Returns:
        One ``BatchItem`` per input file, in name order.
    Raises:
        StarInputError: if ``folder`` has no usable listing (see ``motion_files``).
        StarError: for an unknown method or format, an output that would overwrite an
            input, or a method that cannot run.
    """
    if unknown := [f for f in formats if f not in OUTPUT_FORMATS]:
        raise StarError(f"unknown output format {unknown[0]!r}; known: {', '.join(OUTPUT_FORMATS)}")
    if not formats:
        raise StarError("no output format given")
    run = build_method(method, checkpoint, options)  # once; a bad method fails before any work
    check_root_policy(root)
    check_feet_mode(feet)
    files = motion_files(folder)
    out_dir = Path(out_dir)
    inputs = {path.resolve() for path in files}
    for path in files:
        for fmt in formats:
            if (out_dir / f"{_clip_stem(path)}.{fmt}").resolve() in inputs:
                raise StarError(
                    f"{out_dir}: the output {_clip_stem(path)}.{fmt} would overwrite an input"
                )
    items = []
    with logging_redirect_tqdm():
        for path in tqdm(files, desc="retarget", unit="clip", disable=None if progress else True):
            try:
                motion = io.load_motion(path)
                result = retarget(motion, source, target, run, root=root, feet=feet)
                outputs = tuple(
                    save_result(result, target, out_dir / f"{_clip_stem(path)}.{fmt}")
                    for fmt in formats
                )
            except StarInputError as err:
                log.warning("skipped %s", err)
                items.append(BatchItem(path, error=err))
                continue
            items.append(BatchItem(path, outputs))
    return items
