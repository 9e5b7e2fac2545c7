"""Atomic writes: all or nothing, with the permissions a plain open() would give."""

from __future__ import annotations

import os
import stat
from pathlib import Path

import pytest

from star_retarget.errors import StarInputError
from star_retarget.io._atomic import atomic_write


def test_success_renames_and_follows_the_umask(tmp_path: Path) -> None:
    old = os.umask(0o022)
    try:
        with atomic_write(tmp_path / "out.bin") as stream:
            stream.write(b"done")
    finally:
        os.umask(old)
    assert (tmp_path / "out.bin").read_bytes() == b"done"
    assert stat.S_IMODE((tmp_path / "out.bin").stat().st_mode) == 0o644
    assert os.listdir(tmp_path) == ["out.bin"]


@pytest.mark.parametrize(
    ("error", "raised"),
    [(OSError("disk full"), StarInputError), (KeyboardInterrupt(), KeyboardInterrupt)],
)
def test_failure_leaves_the_old_file_and_no_temporary(
    tmp_path: Path, error: BaseException, raised: type[BaseException]
) -> None:
    target = tmp_path / "out.bin"
    target.write_bytes(b"old")
    with pytest.raises(raised), atomic_write(target) as stream:
        stream.write(b"half")
        raise error
    assert target.read_bytes() == b"old"
    assert os.listdir(tmp_path) == ["out.bin"]
