"""The pairs a benchmark definition yields (Decision 12).

A ``Benchmark`` is read from a versioned YAML file (``mixamo_v1.yaml`` beside this module) by
``data.protocol``, which training shares; ``benchmark_pairs`` enumerates every valid
(source rig, clip, target) triple of each subset on the data and draws the subset's pairs
with a fixed seed. A pair names files only, so any list
of pairs (``read_pairs_csv``) runs through the same evaluation.
"""

from __future__ import annotations

import csv
import gzip
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..data.protocol import DEFAULT_BENCHMARK, Benchmark, load_benchmark
from ..errors import StarInputError
from ..geometry.windows import window_starts
from ..io._atomic import atomic_write

__all__ = [
    "DEFAULT_BENCHMARK",
    "Benchmark",
    "Pair",
    "benchmark_pairs",
    "load_benchmark",
    "read_pairs_csv",
    "write_pairs_csv",
]

CUSTOM_SUBSET = "pairs"  # subset name of a CSV row without a ``subset`` column
_CSV_COLUMNS = ("source_motion", "source_character", "target_character", "gt_motion")
_GZIP_MAGIC = b"\x1f\x8b"


@dataclass(frozen=True)
class Pair:
    """One retargeting test: a source clip onto a target character.

    Attributes:
        subset: the subset it belongs to ("SC+SM", ...; "pairs" for a CSV without subsets).
        source_motion: the source clip (BVH).
        source_character: the source's character file, None for a mesh-less rig.
        target_character: the target's character file.
        gt_motion: Mixamo's own clip of the motion on the target, None when there is none.
    """

    subset: str
    source_motion: Path
    source_character: Path | None
    target_character: Path
    gt_motion: Path | None = None

    @property
    def target_name(self) -> str:
        """The target character's name, its file stem (as ``exclude_from_pen`` names it)."""
        return self.target_character.stem


def _bvh_header(path: Path) -> tuple[int, float] | None:
    """(frames, frame time s) from a BVH header, reading only the header; None if absent.

    Pair enumeration needs the length of all ~800 clips: this reads a few kB of each instead
    of parsing it (a full parse is io's job, done once per clip used).
    """
    if not path.is_file():
        return None
    with path.open("rb") as raw:
        is_gzip = raw.read(2) == _GZIP_MAGIC
        raw.seek(0)
        lines = gzip.GzipFile(fileobj=raw) if is_gzip else raw
        frames = None
        for line in lines:
            text = line.decode("utf-8", "replace").strip()
            if text.startswith("Frames:"):
                frames = int(text.split()[1])
            elif text.startswith("Frame Time:"):
                return (frames, float(text.split()[2])) if frames is not None else None
    return None


def benchmark_pairs(benchmark: Benchmark, data_root: str | os.PathLike) -> dict[str, list[Pair]]:
    """Every subset's pairs, drawn with the benchmark's seed (Decision 12).

    Candidates: each group's (source rig, clip, target) triples whose source clip exists, has
    at least ``window_frames`` frames at ``fps``, whose source character is not the target,
    and, for ground-truth groups, whose target has its own clip of the same length. Up to
    ``pairs_per_subset`` are drawn from the GT candidates, the rest from the GT-less ones.

    Args:
        benchmark: the definition.
        data_root: the shared data folder.
    Returns:
        subset name -> pairs, in the file's subset order; deterministic for given data.
    Raises:
        StarInputError: if the data folder lacks a motion set or the names list.
    """
    root = Path(data_root)
    headers: dict[Path, tuple[int, float] | None] = {}

    def header(path: Path) -> tuple[int, float] | None:
        if path not in headers:
            headers[path] = _bvh_header(path)
        return headers[path]

    def usable(path: Path) -> int | None:
        info = header(path)
        if info is None or abs(1.0 / info[1] - benchmark.fps) > 1e-2 * benchmark.fps:
            return None  # Decision 12: no resampling inside the benchmark
        return info[0] if window_starts(info[0], benchmark.window_frames) else None

    characters = root / benchmark.characters_dir
    result: dict[str, list[Pair]] = {}
    for subset_index, (subset, groups) in enumerate(benchmark.subsets.items()):
        with_gt: list[Pair] = []
        without_gt: list[Pair] = []
        for group in groups:
            motion_set = benchmark.motion_sets[group.motions]
            names = motion_set.clip_names(root)
            unseen = group.split == "UM"
            clips = sorted(n for n in names if (n in motion_set.unseen_motions) == unseen)
            gt_rigs = {
                spec.character: rig
                for rig, spec in motion_set.rigs.items()
                if spec.ground_truth and spec.character is not None
            }
            for rig in benchmark.sources_of(group):
                character = motion_set.rigs[rig].character
                for clip in clips:
                    source = root / motion_set.dir / rig / f"{clip}.bvh.gz"
                    if (frames := usable(source)) is None:
                        continue
                    for target in group.targets:
                        if target == character:
                            continue
                        gt = None
                        if group.ground_truth:
                            if target not in gt_rigs:
                                continue
                            gt = root / motion_set.dir / gt_rigs[target] / f"{clip}.bvh.gz"
                            if usable(gt) != frames:  # [C] drops unequal lengths
                                continue
                        pair = Pair(
                            subset,
                            source,
                            None if character is None else characters / f"{character}.npz",
                            characters / f"{target}.npz",
                            gt,
                        )
                        (with_gt if gt is not None else without_gt).append(pair)
        rng = np.random.default_rng([benchmark.seed, subset_index])
        drawn: list[Pair] = []
        for candidates in (with_gt, without_gt):
            budget = benchmark.pairs_per_subset - len(drawn)
            if budget <= 0 or not candidates:
                continue
            take = min(budget, len(candidates))
            idx = np.sort(rng.choice(len(candidates), size=take, replace=False))
            drawn.extend(candidates[i] for i in idx)
        result[subset] = drawn
    return result


def read_pairs_csv(path: str | os.PathLike) -> list[Pair]:
    """Pairs from a CSV file with a header row.

    Columns: ``source_motion`` (a BVH), ``source_character`` (a character file, or empty for
    a mesh-less source), ``target_character`` (a character file) and optionally ``gt_motion``
    (the target's own clip, a BVH) and ``subset`` (a label; default "pairs"). Every path is
    absolute or relative to the CSV file's folder.

    Raises:
        StarInputError: if the file is unreadable, lacks a required column, has no rows, or
            names a file that does not exist.
    """
    path = Path(path)
    try:
        with path.open(newline="", encoding="utf-8") as stream:
            rows = list(csv.DictReader(stream))
            columns = set(rows[0]) if rows else set()
    except (OSError, csv.Error, UnicodeDecodeError) as err:
        raise StarInputError(path, f"cannot read pairs: {err}") from err
    if not rows:
        raise StarInputError(path, "no pairs (a header row and at least one row are needed)")
    for column in ("source_motion", "source_character", "target_character"):
        if column not in columns:
            raise StarInputError(path, f"missing column {column!r}; columns: {_CSV_COLUMNS}")

    def file(row_number: int, text: str | None, column: str) -> Path | None:
        if text is None or not text.strip():
            return None
        resolved = Path(text.strip())
        resolved = resolved if resolved.is_absolute() else path.parent / resolved
        if not resolved.is_file():
            raise StarInputError(path, f"row {row_number}: {column} {resolved} does not exist")
        return resolved

    pairs = []
    for n, row in enumerate(rows, start=2):  # row 1 is the header
        source = file(n, row["source_motion"], "source_motion")
        target = file(n, row["target_character"], "target_character")
        if source is None or target is None:
            raise StarInputError(path, f"row {n}: source_motion and target_character are required")
        pairs.append(
            Pair(
                (row.get("subset") or CUSTOM_SUBSET).strip(),
                source,
                file(n, row["source_character"], "source_character"),
                target,
                file(n, row.get("gt_motion"), "gt_motion"),
            )
        )
    return pairs


def write_pairs_csv(pairs: list[Pair], path: str | os.PathLike) -> None:
    """Write pairs (absolute paths, with their subset) as ``read_pairs_csv`` reads them."""
    with atomic_write(path, "w") as stream:
        writer = csv.writer(stream, lineterminator="\n")
        writer.writerow(("subset",) + _CSV_COLUMNS)
        for pair in pairs:
            writer.writerow(
                (
                    pair.subset,
                    pair.source_motion.resolve(),
                    "" if pair.source_character is None else pair.source_character.resolve(),
                    pair.target_character.resolve(),
                    "" if pair.gt_motion is None else pair.gt_motion.resolve(),
                )
            )
