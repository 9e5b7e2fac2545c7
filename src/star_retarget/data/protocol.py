"""The Decision 12 protocol: characters, motion sets and their seen / unseen split.

A ``Benchmark`` is read from a versioned YAML file (``bench/mixamo_v1.yaml`` in the package)
through the one config loader (``config``), so a bad file gives one line naming it and the
key. The training set (``data.clips``) and the benchmark's pairs (``bench.definition``) both
read the split from here: training never sees a UM motion or a UC character.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Literal

from ..config import load_config
from ..errors import StarInputError

__all__ = [
    "DEFAULT_BENCHMARK",
    "Benchmark",
    "MotionSet",
    "PairGroup",
    "RigSpec",
    "load_benchmark",
    "unseen_motion_names",
]

DEFAULT_BENCHMARK = Path(str(resources.files("star_retarget").joinpath("bench/mixamo_v1.yaml")))


def unseen_motion_names(names: tuple[str, ...] | list[str]) -> frozenset[str]:
    """Decision 12's UM motions: in sorted order, every 5th name (indices 4, 9, ...)."""
    return frozenset(n for i, n in enumerate(sorted(names)) if i % 5 == 4)


@dataclass(frozen=True)
class RigSpec:
    """A rig folder of a motion set: its character name (or None) and whether it is GT."""

    character: str | None
    ground_truth: bool


@dataclass(frozen=True)
class MotionSet:
    """A folder of rigs sharing clip names, split into seen and unseen motions.

    Attributes:
        dir: the folder, relative to the data root (``RIG/NAME.bvh.gz`` inside).
        rigs: rig folder -> its character and whether its clips are ground truth.
        unseen_motions: the UM names; checked against Decision 12's every-5th rule.
        names: the clip names, or empty when ``names_file`` lists them.
        names_file: a file of clip names (one ``NAME.bvh`` per line), relative to the root.
    """

    dir: str
    rigs: dict[str, RigSpec]
    unseen_motions: frozenset[str]
    names: tuple[str, ...] = ()
    names_file: str | None = None

    def __post_init__(self) -> None:
        if bool(self.names) == (self.names_file is not None):
            raise ValueError("needs exactly one of 'names' and 'names_file'")
        if self.names:
            _check_split(self.names, self.unseen_motions)

    def clip_names(self, data_root: Path) -> tuple[str, ...]:
        """The clip names: listed inline, or read from ``names_file`` under ``data_root``.

        Raises:
            StarInputError: if the names file is unreadable, or the listed unseen motions
                are not every 5th sorted name (Decision 12).
        """
        if self.names_file is None:
            return self.names
        names_path = data_root / self.names_file
        try:
            text = names_path.read_text(encoding="utf-8")
        except (OSError, UnicodeDecodeError) as err:
            raise StarInputError(names_path, f"cannot read clip names: {err}") from err
        names = tuple(Path(line.strip()).stem for line in text.splitlines() if line.strip())
        try:
            _check_split(names, self.unseen_motions)
        except ValueError as err:
            raise StarInputError(names_path, str(err)) from err
        return names

    def is_unseen(self, name: str) -> bool:
        return name in self.unseen_motions


def _check_split(names: tuple[str, ...], unseen: frozenset[str]) -> None:
    rule = unseen_motion_names(names)
    if rule != unseen:
        raise ValueError(
            f"unseen_motions disagree with the every-5th rule: {sorted(rule ^ unseen)}"
        )


@dataclass(frozen=True)
class PairGroup:
    """One row of Decision 12's table: candidate pairs of a subset.

    Attributes:
        motions: the motion set's name.
        split: "SM" (seen motions) or "UM" (unseen).
        targets: target character names.
        ground_truth: True: the target's own clip is required; False: it has none.
        sources: rigs of the motion set; empty means all of them.
    """

    motions: str
    split: Literal["SM", "UM"]
    targets: tuple[str, ...]
    ground_truth: bool
    sources: tuple[str, ...] = ()


@dataclass(frozen=True)
class Benchmark:
    """A fixed benchmark: characters, motion splits and subset rules (see mixamo_v1.yaml)."""

    name: str
    version: int
    seed: int
    fps: float
    window_frames: int
    pairs_per_subset: int
    characters_dir: str
    seen_characters: tuple[str, ...]
    unseen_characters: tuple[str, ...]
    exclude_from_pen: frozenset[str]
    motion_sets: dict[str, MotionSet]
    subsets: dict[str, tuple[PairGroup, ...]]
    source: Path = field(default=DEFAULT_BENCHMARK, init=False, compare=False)

    def __post_init__(self) -> None:
        if self.version < 1 or self.window_frames < 3 or self.pairs_per_subset < 1:
            raise ValueError("version, pairs_per_subset must be >= 1 and window_frames >= 3")
        if not self.fps > 0:
            raise ValueError(f"fps must be > 0, got {self.fps}")
        if both := set(self.seen_characters) & set(self.unseen_characters):
            raise ValueError(f"characters both seen and unseen: {sorted(both)}")
        for subset, groups in self.subsets.items():
            for i, group in enumerate(groups):
                where = f"subsets.{subset}[{i}]"
                if group.motions not in self.motion_sets:
                    raise ValueError(f"{where}: unknown motion set {group.motions!r}")
                rigs = self.motion_sets[group.motions].rigs
                if unknown := [r for r in group.sources if r not in rigs]:
                    raise ValueError(f"{where}: unknown source rig {unknown[0]!r}")

    def sources_of(self, group: PairGroup) -> tuple[str, ...]:
        """The group's source rigs (all rigs of its motion set when it names none)."""
        return group.sources or tuple(self.motion_sets[group.motions].rigs)


def load_benchmark(path: str | os.PathLike = DEFAULT_BENCHMARK) -> Benchmark:
    """Read and check a benchmark definition.

    Args:
        path: the YAML file; default the packaged mixamo_v1.yaml.
    Returns:
        the benchmark; its ``source`` is ``path``.
    Raises:
        StarInputError: on a missing file, an unknown or missing key, a wrong type or an
            inconsistent split, naming the file and the key.
    """
    benchmark = load_config(Benchmark, path)
    object.__setattr__(benchmark, "source", Path(path))
    return benchmark
