"""A run's finished pairs on disk, so that ``star evaluate --resume`` runs only the rest.

A full benchmark of a slow method takes hours; a killed run (Ctrl-C, a closed laptop, a
batch system's time limit) would otherwise start again from nothing. Each pair's result is
written as it finishes, atomically, to ``OUT/finished_pairs/``: one ``.npz`` per pair (its
arrays, and its numbers as JSON, read back without pickle, so a folder from elsewhere runs no
code). Floats go through JSON's shortest round-trip form and arrays keep their dtype, so a
resumed run's report is the uninterrupted run's, number for number. ``settings.json`` beside
them records what decides the numbers (methods, options, model file, protocol); a resume
with other settings stops with one line instead of mixing two runs.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import shutil
import zipfile
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import StarError, StarInputError
from ..io._atomic import atomic_write
from ..metrics.self_contacts import SelfContactScore
from ..retarget.feet import FootReport
from .definition import Pair
from .runner import PairResult, WindowResult

__all__ = ["FINISHED_PAIRS", "PairStore"]

FINISHED_PAIRS = "finished_pairs"
_SETTINGS = "settings.json"
_NESTED = {cls.__name__: cls for cls in (FootReport, SelfContactScore)}


def _pair_key(pair: Pair) -> str:
    """A file name for ``pair``: readable, and unique by every field of it."""
    fields = json.dumps([str(v) if v is not None else None for v in dataclasses.astuple(pair)])
    digest = hashlib.blake2b(fields.encode(), digest_size=8).hexdigest()
    motion = Path(pair.source_motion)
    clip = motion.name.split(".")[0]
    return f"{pair.subset}-{motion.parent.name}-{clip}-{pair.target_name}-{digest}"


def _encode(window: WindowResult, prefix: str, arrays: dict[str, np.ndarray]) -> dict[str, Any]:
    """``window``'s numbers as JSON values; its arrays into ``arrays`` under ``prefix``."""
    out: dict[str, Any] = {}
    for field in dataclasses.fields(window):
        value = getattr(window, field.name)
        if isinstance(value, np.ndarray):
            arrays[f"{prefix}{field.name}"] = value
            out[field.name] = {"array": f"{prefix}{field.name}"}
        elif dataclasses.is_dataclass(value):
            out[field.name] = {"type": type(value).__name__, **dataclasses.asdict(value)}
        else:
            out[field.name] = value
    return out


def _decode(fields: Mapping[str, Any], arrays: Mapping[str, np.ndarray]) -> WindowResult:
    values = {}
    for name, value in fields.items():
        if isinstance(value, dict) and "array" in value:
            values[name] = arrays[value["array"]]
        elif isinstance(value, dict):
            kind = value.pop("type")
            values[name] = _NESTED[kind](**value)
        else:
            values[name] = value
    return WindowResult(**values)


class PairStore:
    """``OUT/finished_pairs/``: each finished pair's result, and the settings they came from.

    Args:
        out_dir: the run's output folder.
        settings: what decides the numbers (JSON values); compared with the stored ones.
        resume: keep the pairs a run with the same settings finished; False starts afresh.
    Raises:
        StarError: with ``resume``, when the folder holds pairs of other settings.
    """

    def __init__(self, out_dir: Path, settings: Mapping[str, Any], resume: bool) -> None:
        self.folder = Path(out_dir) / FINISHED_PAIRS
        settings = json.loads(json.dumps(settings))  # as it reads back: tuples are lists
        stored = self.folder / _SETTINGS
        if resume and stored.is_file():
            try:
                before = json.loads(stored.read_text(encoding="utf-8"))
            except (OSError, ValueError) as err:
                raise StarInputError(stored, f"cannot read it ({err})") from None
            changed = sorted(k for k in before.keys() | settings.keys()
                             if before.get(k) != settings.get(k))  # fmt: skip
            if changed:
                key = changed[0]
                raise StarError(
                    f"{self.folder}: its pairs were run with {key}={before.get(key)!r}, not"
                    f" {settings.get(key)!r}; give another --out, or leave out --resume to"
                    " start again"
                )
        try:
            if not resume and self.folder.exists():
                shutil.rmtree(self.folder)  # a fresh run: no pair of an older one may mix in
            self.folder.mkdir(parents=True, exist_ok=True)
        except OSError as err:
            raise StarInputError(self.folder, f"cannot write: {err.strerror or err}") from None
        with atomic_write(stored, "w") as stream:
            json.dump(settings, stream, indent=2)

    def _path(self, pair: Pair) -> Path:
        return self.folder / f"{_pair_key(pair)}.npz"

    def load(self, pair: Pair) -> PairResult | None:
        """The stored result of ``pair``, or None if it has not finished.

        Raises:
            StarInputError: naming the file, when it cannot be read back.
        """
        path = self._path(pair)
        if not path.is_file():
            return None
        try:
            with np.load(path, allow_pickle=False) as data:
                arrays = {name: data[name] for name in data.files}
            meta = json.loads(str(arrays.pop("meta")))
            source = [_decode(w, arrays) for w in meta["source"]]
            methods = {name: [_decode(w, arrays) for w in windows]
                       for name, windows in meta["methods"].items()}  # fmt: skip
        except (OSError, ValueError, KeyError, TypeError, EOFError, zipfile.BadZipFile) as err:
            raise StarInputError(path, f"cannot read a finished pair back ({err}); delete it"
                                 " to run that pair again") from None  # fmt: skip
        return PairResult(pair, source, methods)

    def save(self, result: PairResult) -> None:
        """Write ``result`` (atomically: a killed run leaves the pair missing, not broken)."""
        arrays: dict[str, np.ndarray] = {}
        meta = {
            "source": [_encode(w, f"source/{k}/", arrays) for k, w in enumerate(result.source)],
            "methods": {
                name: [_encode(w, f"{name}/{k}/", arrays) for k, w in enumerate(windows)]
                for name, windows in result.methods.items()
            },
        }
        arrays["meta"] = np.array(json.dumps(meta))
        with atomic_write(self._path(result.pair), "wb") as stream:
            np.savez_compressed(stream, **arrays)
