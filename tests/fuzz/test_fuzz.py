"""A short seeded fuzz run over every reader (the long one is ``python -m tests.fuzz.harness``)."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest

from .harness import Worker, check, run_cases
from .mutators import FORMATS

# Cases per format in the default suite, a few seconds in all: a glTF case takes about 0.1 s,
# an FBX one about 0.5 s (ufbx runs in children of a fork server, five per inspect).
# A joint map's case inspects a CMU clip (0.1 s); a model file's retargets 3 frames with it.
# A config case prints the config a run would use (a few ms).
SHORT_RUN = {"bvh": 30, "bvh.gz": 30, "glb": 8, "gltf": 8, "npz": 30, "fbx": 2, "jointmap": 12,
             "model": 4, "config": 24}  # fmt: skip
# Formats whose case 0 also runs through the real command (a fresh process imports torch).
THROUGH_THE_CLI = {"bvh"}


@pytest.fixture(scope="module")
def worker() -> Iterator[Worker]:
    worker = Worker()
    yield worker
    worker.close()


@pytest.mark.parametrize("fmt", FORMATS)
def test_short_fuzz_run(fmt: str, shared_data: Path, tmp_path: Path, worker: Worker) -> None:
    cli_every = SHORT_RUN[fmt] if fmt in THROUGH_THE_CLI else None
    results = run_cases(
        fmt, SHORT_RUN[fmt], seed=0, folder=tmp_path, worker=worker, cli_every=cli_every
    )
    failures = [f"case {r.case}: {r.failure} [{r.what}]" for r in results if r.failure]
    assert not failures, "\n".join(failures)
    assert len(results) == SHORT_RUN[fmt]
    assert sum(r.cli for r in results) == (fmt in THROUGH_THE_CLI)


def test_check_rejects_what_the_contract_forbids(tmp_path: Path) -> None:
    path = tmp_path / "x.bvh"
    assert check(path, 0, '{"height_cm": 1.5}', "") is None
    assert "strict JSON" in check(path, 0, '{"height_cm": Infinity}', "")
    assert "warning" in check(path, 0, "{}", "x.py:1: RuntimeWarning: overflow\n  y\n")
    assert check(path, 1, "", f"star: error: {path}: bad\n") is None
    assert "names the file" in check(path, 1, "", "star: error: bad\n")
    assert "3 stderr lines" in check(path, 1, "", f"a\nb\nstar: error: {path}: bad\n")
    assert "exit 3" in check(path, 3, "", "star: internal error: KeyError\n")
