"""Batch mode: every motion file under a folder onto one or more targets, resumable.

The source tree is mirrored: ``SRC/walks/Angry.bvh.gz`` -> ``OUT/walks/Angry.bvh`` with one
target, ``OUT/<target>/walks/Angry.bvh`` with several (one folder per target's name). Each
(clip, target) is a work item, run here, in worker processes or on Ray
(``batch.executors``); the outputs come back as bytes and this process writes them
atomically, then appends the item's line to ``OUT/manifest.jsonl`` (``batch.manifest``).
A rerun skips what the manifest shows done with the same request (same input bytes,
target, method, options, checkpoint and settings) and outputs still in place, redoes the
rest, and ``force`` redoes all; a run killed at any moment and rerun writes exactly the
outputs of an uninterrupted run. ``OUT/summary.csv`` lists this run's items.

A file that cannot be used (``StarInputError``: unreadable, an unknown rig, a frame range
past its end, a worker that died on it) is recorded in its ``BatchItem`` and the manifest
and the batch goes on; any other error (an unknown method, a method that cannot run) stops it.
"""

from __future__ import annotations

import hashlib
import logging
import os
import stat
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass
from datetime import UTC, datetime
from importlib.metadata import version
from pathlib import Path

from tqdm.contrib.logging import logging_redirect_tqdm

from .. import io
from ..core import Character
from ..data.progress import StepProgress
from ..errors import StarError, StarInputError
from ..retarget.api import OUTPUT_FORMATS
from ..retarget.footlock import check_feet_mode
from ..retarget.methods import build_method, default_checkpoint
from ..retarget.root import DEFAULT_ROOT, check_root_policy
from ..retarget.selection import MotionSelection
from .executors import EXECUTORS, check_ray_address, core_count, local_results, ray_results
from .manifest import (
    MANIFEST_NAME,
    SUMMARY_NAME,
    ManifestRecord,
    ManifestWriter,
    character_sha256,
    file_sha256,
    name_map_sha256,
    read_manifest,
    write_summary,
)
from .worker import BatchSetup, ItemResult, WorkItem

__all__ = ["BatchItem", "motion_files", "retarget_folder"]

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class BatchItem:
    """One (input file, target) of a batch and what became of it.

    Attributes:
        motion_path: the input clip.
        outputs: the files written for it, or found done (empty if it failed).
        error: why it failed, or None.
        target: the target's name.
        status: "done" (retargeted in this run), "skipped" (done before, unchanged) or
            "failed".
        frames: frames retargeted (0 if it failed).
        seconds: compute time, s (of the run that did it, for a skipped item).
        pen_before_pct: with ``pen``, Copy's Pen on the target, %.
        pen_after_pct: with ``pen``, the result's Pen, %.
    """

    motion_path: Path
    outputs: tuple[Path, ...] = ()
    error: StarInputError | None = None
    target: str = ""
    status: str = "done"
    frames: int = 0
    seconds: float = 0.0
    pen_before_pct: float | None = None
    pen_after_pct: float | None = None


def _clip_stem(path: Path) -> str:
    """The file name without its motion suffix (".bvh.gz" before ".gz")."""
    name = path.name
    for suffix in sorted(io.supported_suffixes()["motion"], key=len, reverse=True):
        if name.lower().endswith(suffix):
            return name[: -len(suffix)]
    return path.stem


def motion_files(
    folder: str | os.PathLike, *, exclude: str | os.PathLike | None = None
) -> list[Path]:
    """The motion files under ``folder`` (registered motion suffixes), sorted by path.

    Sub-folders are searched (not through links to folders); hidden files and folders
    (".name") are left out, and so is ``exclude`` (an output folder inside ``folder``). A
    FIFO or device with a motion suffix is listed: its item fails with why, it is never read.

    Raises:
        StarInputError: if ``folder`` is not a folder, a sub-folder cannot be listed, it
            holds no motion file, or two files of one folder would give the same output name
            (``a.bvh`` and ``a.bvh.gz``).
    """
    folder = Path(folder)
    if not folder.is_dir():
        raise StarInputError(folder, "not a folder")
    suffixes = io.supported_suffixes()["motion"]
    skip = None if exclude is None else Path(exclude).resolve()
    files = []

    def unlisted(err: OSError) -> None:  # a silent os.walk would skip the folder's clips
        where = err.filename or folder
        raise StarInputError(where, f"cannot list this folder: {err.strerror or err}") from err

    for parent, dirs, names in os.walk(folder, onerror=unlisted):
        dirs[:] = sorted(d for d in dirs if not d.startswith(".")
                         and (Path(parent) / d).resolve() != skip)  # fmt: skip
        stems: dict[str, str] = {}
        for name in sorted(names):
            path = Path(parent) / name
            if name.startswith(".") or not name.lower().endswith(suffixes) or path.is_dir():
                continue
            if (other := stems.setdefault(_clip_stem(path), name)) != name:
                raise StarInputError(path.parent, f"{other} and {name} would share one output")
            files.append(path)
    if not files:
        raise StarInputError(folder, f"no motion files ({', '.join(suffixes)}) in this folder")
    return sorted(files, key=lambda p: p.relative_to(folder).as_posix())


def _target_names(targets: Sequence[Character]) -> list[str]:
    names = [t.name for t in targets]
    if repeated := sorted({n for n in names if names.count(n) > 1}):
        raise StarError(f"two targets are named {repeated[0]!r}; each needs its own folder")
    return names


def _plan(
    files: Sequence[Path],
    folder: Path,
    names: Sequence[str],
    formats: Sequence[str],
) -> list[tuple[str, WorkItem]]:
    """(input relative to ``folder``, item) per file and target, outputs named."""
    plan = []
    for path in files:
        relative = path.relative_to(folder)
        for index, name in enumerate(names):
            base = Path(name) if len(names) > 1 else Path()
            stem = base / relative.parent / _clip_stem(path)
            outputs = tuple((stem.parent / f"{stem.name}.{fmt}").as_posix() for fmt in formats)
            item = WorkItem(Path(os.path.abspath(path)), index, outputs)  # links kept
            plan.append((relative.as_posix(), item))
    return plan


def _claim_out_dir(
    folder: Path,
    out_dir: Path,
    plan: Sequence[tuple[str, WorkItem]],
    records: Mapping[tuple[str, str], ManifestRecord],
    inputs: io.Inputs,
) -> io.OwnedFolder:
    """OUT_DIR as ours to write (``io.output_guard``), every planned file checked first.

    OUT_DIR inside the source folder must be empty or a batch's; anywhere, no planned file
    may be an input or a file this command did not write. A folder a batch wrote before
    markers existed is known by its manifest: its outputs count as ours.
    """
    legacy = [str(o["path"]) for r in records.values() for o in r.outputs]
    legacy += [MANIFEST_NAME, SUMMARY_NAME] if records else []
    owned = io.OwnedFolder.open(out_dir, "star retarget", exclusive=io.is_inside(out_dir, folder),
                                also_owned=legacy)  # fmt: skip
    for name in (MANIFEST_NAME, SUMMARY_NAME, *(o for _, item in plan for o in item.outputs)):
        owned.check(name, inputs)
    return owned


def _request(setup: BatchSetup, checkpoint_file: Path | None) -> dict[str, object]:
    """The settings every item shares, as they go into each manifest line's request."""
    selection = setup.selection
    return {
        "source_sha256": None if setup.source is None else character_sha256(setup.source),
        "method": setup.method,
        "options": {str(k): str(v) for k, v in sorted(setup.options.items())},
        "checkpoint_sha256": None if checkpoint_file is None else file_sha256(checkpoint_file),
        "root": setup.root,
        "feet": setup.feet,
        "clip": selection.clip,
        "frames": selection.frames,
        "joint_map_sha256": None if selection.joint_map is None
        else name_map_sha256(selection.joint_map),
        # Only when given, so that the requests of earlier manifests still match.
        **{k: v for k, v in (("up", selection.up), ("forward", selection.forward)) if v},
        "star_version": version("star-retarget"),
    }  # fmt: skip


def _requests(
    plan: Sequence[tuple[str, WorkItem]], shared: dict[str, object], target_hashes: Sequence[str]
) -> list[dict[str, object]]:
    """Each item's request: its input's and target's hashes and the shared settings. An
    input that cannot be read has no hash (its worker reports why)."""
    input_hashes: dict[Path, str | None] = {}
    requests = []
    for _, item in plan:
        path = item.motion_path
        if path not in input_hashes:
            try:  # a FIFO or device is never opened (it would block or never end)
                is_regular = stat.S_ISREG(path.stat().st_mode)
                input_hashes[path] = file_sha256(path) if is_regular else None
            except OSError:
                input_hashes[path] = None
        requests.append({"input_sha256": input_hashes[path],
                         "target_sha256": target_hashes[item.target_index], **shared})  # fmt: skip
    return requests


def retarget_folder(
    folder: str | os.PathLike,
    target: Character | Sequence[Character],
    out_dir: str | os.PathLike,
    *,
    source: Character | None = None,
    method: str = "copy",
    checkpoint: str | os.PathLike | None = None,
    options: Mapping[str, object] | None = None,
    root: str = DEFAULT_ROOT,
    feet: str | None = None,
    formats: tuple[str, ...] = ("bvh",),
    selection: MotionSelection | None = None,
    pen: bool = False,
    force: bool = False,
    jobs: int | None = 1,
    executor: str = "local",
    address: str | None = None,
    progress: bool = True,
    inputs: Sequence[str | os.PathLike] = (),
) -> list[BatchItem]:
    """Retarget every motion file under ``folder`` onto each target (module docstring).

    Args:
        folder: the folder of source clips, searched recursively (``motion_files``).
        target: the target character, or several (canonical skeletons).
        out_dir: where the outputs, ``manifest.jsonl`` and ``summary.csv`` go; created.
        source: the source character shared by all clips, or None (mesh-less rig).
        method: a registered method name.
        checkpoint: a trained model file, for the methods that need one.
        options: method settings (see ``retarget``).
        root: the root-motion policy (see ``retarget``).
        feet: None or "lock" (see ``retarget``).
        formats: output formats per clip, from ``OUTPUT_FORMATS``.
        selection: the clip, frames and rig naming of every file (default: all of the
            first clip, the packaged conventions).
        pen: score each result's Pen and Copy's (a skinning pass each per clip).
        force: redo every item, whatever the manifest says.
        jobs: worker processes (Ray: actors); None: the cores (Ray: the cluster's CPUs).
        executor: "local" or "ray" (the ``ray`` extra).
        address: the Ray cluster to use, or None to start a local one.
        progress: show the clips done on stderr (a bar on a terminal, else a line every 30 s).
        inputs: other files read (a ``--joint-map``), which no output may replace.
    Returns:
        One ``BatchItem`` per input file and target, in path order, targets in turn.
    Raises:
        StarInputError: if ``folder`` has no usable listing (see ``motion_files``), an
            output would replace an input or a file no batch wrote, or ``out_dir`` inside
            ``folder`` holds files no batch wrote (``io.output_guard``).
        StarError: for an unknown method, format or executor, another batch writing
            ``out_dir``, or a method that cannot run.
    """
    if unknown := [f for f in formats if f not in OUTPUT_FORMATS]:
        raise StarError(f"unknown output format {unknown[0]!r}; known: {', '.join(OUTPUT_FORMATS)}")
    if not formats:
        raise StarError("no output format given")
    if executor not in EXECUTORS:
        raise StarError(f"unknown executor {executor!r}; known: {', '.join(EXECUTORS)}")
    if executor == "ray" and address is not None:
        check_ray_address(address)
    targets = (target,) if isinstance(target, Character) else tuple(target)
    names = _target_names(targets)
    check_root_policy(root)
    check_feet_mode(feet)
    options = dict(options or {})
    build_method(method, checkpoint, options)  # a bad method fails here, before any work
    folder, out_dir = Path(folder), Path(out_dir)
    files = motion_files(folder, exclude=out_dir)
    plan = _plan(files, folder, names, formats)
    checkpoint_file = Path(checkpoint) if checkpoint is not None else default_checkpoint(method)
    setup = BatchSetup(method, options, checkpoint_file, None, source, targets, root, feet,
                       selection or MotionSelection(), pen)  # fmt: skip
    shared = _request(setup, checkpoint_file)
    target_hashes = [character_sha256(t) for t in targets]
    records, tidy = read_manifest(out_dir / MANIFEST_NAME)
    characters = [c.metadata.get("file") for c in (*targets, source) if c is not None]
    owned = _claim_out_dir(folder, out_dir, plan, records,
                           io.Inputs([*files, *characters, checkpoint_file, *inputs]))  # fmt: skip
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise StarInputError(out_dir, f"cannot write: {err.strerror or err}") from err
    owned.record([MANIFEST_NAME, SUMMARY_NAME])
    for folder_path in {out_dir, *((out_dir / o).parent for _, i in plan for o in i.outputs)}:
        io.remove_stale_temporaries(folder_path)  # of a batch killed while writing
    requests = _requests(plan, shared, target_hashes)
    todo, done = [], {}
    for position, ((relative, item), request) in enumerate(zip(plan, requests, strict=True)):
        record = records.get((relative, names[item.target_index]))
        if not force and record is not None and record.is_done(request, item.outputs, out_dir, pen):
            done[position] = _skipped(item, record, names, out_dir)
        else:
            todo.append(position)
    work = [plan[p][1] for p in todo]
    jobs = core_count() if jobs is None and executor == "local" else jobs
    if not work:
        results: Iterator[tuple[int, ItemResult]] = iter(())
    elif executor == "local":
        results = local_results(setup, work, jobs or 1)
    else:
        results = ray_results(setup, work, jobs, address)
    with ManifestWriter(out_dir, records, tidy) as manifest:
        for index, result in _progress(results, len(todo), len(done), progress):
            position = todo[index]
            relative, item = plan[position]
            done[position] = _finish(relative, item, result, requests[position], names,
                                     out_dir, manifest, owned)  # fmt: skip
    items = [done[p] for p in range(len(plan))]
    write_summary(out_dir / SUMMARY_NAME, (_summary_row(plan[p][0], i, out_dir)
                                           for p, i in enumerate(items)))  # fmt: skip
    return items


def _progress(results: Iterator, total: int, skipped: int, show: bool) -> Iterator:
    """The results, with the clips done, clips/s and ETA; skipped and failed clips beside."""
    failed = 0
    with logging_redirect_tqdm():
        bar = StepProgress(total, desc="retarget", enabled=show, unit="clip")
        try:
            for index, result in results:
                yield index, result
                failed += result.error is not None
                counts = {"skipped": skipped} if skipped else {}
                bar.update(counts | ({"failed": failed} if failed else {}))
        finally:
            bar.close()


def _skipped(
    item: WorkItem, record: ManifestRecord, names: Sequence[str], out_dir: Path
) -> BatchItem:
    return BatchItem(
        item.motion_path,
        tuple(out_dir / o for o in item.outputs),
        target=names[item.target_index],
        status="skipped",
        frames=record.frames or 0,
        seconds=record.seconds,
        pen_before_pct=record.pen_before_pct,
        pen_after_pct=record.pen_after_pct,
    )


def _finish(
    relative: str,
    item: WorkItem,
    result: ItemResult,
    request: dict[str, object],
    names: Sequence[str],
    out_dir: Path,
    manifest: ManifestWriter,
    owned: io.OwnedFolder,
) -> BatchItem:
    """Write an item's outputs, then its manifest line (in that order: module docstring);
    the outputs are recorded as ours (``io.OwnedFolder``) before they are written."""
    error = result.error
    outputs = []
    if error is None:
        try:
            owned.record(item.outputs)
            for name, data in zip(item.outputs, result.data, strict=True):
                # Stale temporaries were removed from every output folder before the run:
                # a scan per write would cost a batch time quadratic in a folder's clips.
                with io.atomic_write(out_dir / name, "wb", remove_stale=False) as stream:
                    stream.write(data)
                digest = hashlib.sha256(data).hexdigest()
                outputs.append({"path": name, "sha256": digest, "bytes": len(data)})
        except StarInputError as err:  # an output that cannot be written (a full disk)
            error = err
    if error is not None:
        log.warning("skipped %s", error)
        outputs = []
    manifest.append(ManifestRecord(
        relative, names[item.target_index], request, outputs,
        None if error is not None else result.frames, round(result.seconds, 6),
        datetime.now(UTC).isoformat(timespec="milliseconds"), None if error is None else str(error),
        result.pen_before_pct, result.pen_after_pct,
    ))  # fmt: skip
    return BatchItem(
        item.motion_path,
        tuple(out_dir / o["path"] for o in outputs),
        error,
        names[item.target_index],
        "failed" if error is not None else "done",
        result.frames if error is None else 0,
        result.seconds,
        result.pen_before_pct,
        result.pen_after_pct,
    )


def _summary_row(relative: str, item: BatchItem, out_dir: Path) -> dict[str, object]:
    return {
        "input": relative,
        "target": item.target,
        "status": item.status,
        "frames": item.frames if item.error is None else None,
        "seconds": f"{item.seconds:.3f}",
        "pen_before_pct": None if item.pen_before_pct is None else f"{item.pen_before_pct:.4f}",
        "pen_after_pct": None if item.pen_after_pct is None else f"{item.pen_after_pct:.4f}",
        "outputs": [p.relative_to(out_dir).as_posix() for p in item.outputs],
        "error": None if item.error is None else str(item.error),
    }
