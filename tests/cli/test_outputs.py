"""Issue 16: outputs that can never clobber an input or litter a folder, each error one line."""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from star_retarget.cli import ExitStatus, main
from star_retarget.errors import StarInputError
from star_retarget.io._atomic import atomic_write, remove_stale_temporaries

from ..conftest import PROJECT_ROOT

CLIP = "mixamo/motions/r2et_demo/Ortiz/Angry.bvh.gz"
TARGET = "mixamo/characters/Castle_Guard.npz"


@pytest.fixture
def clip(shared_data: Path, tmp_path: Path) -> Path:
    """A real shared clip, copied so that a test may (wrongly) write over it."""
    path = tmp_path / "Angry.bvh.gz"
    shutil.copy(shared_data / CLIP, path)
    return path


def retarget(clip: Path, shared_data: Path, *outputs: Path | str) -> list[str]:
    argv = ["-q", "retarget", str(clip), "--target", str(shared_data / TARGET)]
    for output in outputs:
        argv += ["-o", str(output)]
    return argv


def assert_one_line(capsys: pytest.CaptureFixture[str], path: Path | str, cause: str) -> None:
    err = capsys.readouterr().err
    assert err.count("\n") == 1, err
    assert err.startswith(f"star: error: {path}: ") and cause in err, err


def test_an_output_that_is_the_input_is_refused(
    clip: Path, shared_data: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    before = clip.read_bytes()
    spelled = clip.parent / "sub" / ".." / clip.name  # the same file, resolved
    (clip.parent / "sub").mkdir()
    assert main(retarget(clip, shared_data, spelled)) == ExitStatus.ERROR
    assert_one_line(capsys, spelled, f"refusing to overwrite the input {clip}")
    assert clip.read_bytes() == before


def test_an_output_linked_to_the_input_is_refused(
    clip: Path, shared_data: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    link = tmp_path / "link.bvh.gz"
    os.link(clip, link)
    assert main(retarget(clip, shared_data, link)) == ExitStatus.ERROR
    assert_one_line(capsys, link, "refusing to overwrite the input")


def test_an_output_whose_parent_is_a_file(
    clip: Path, shared_data: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    (tmp_path / "file").write_text("x")
    out = tmp_path / "file" / "out.bvh"
    assert main(retarget(clip, shared_data, out)) == ExitStatus.ERROR
    assert_one_line(capsys, out, "is a file, not a folder")


def test_an_output_that_is_a_folder(
    clip: Path, shared_data: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "x.bvh"
    out.mkdir()
    assert main(retarget(clip, shared_data, out)) == ExitStatus.ERROR
    assert_one_line(capsys, out, "cannot write: it is a folder")


def test_an_unwritable_folder(
    clip: Path, shared_data: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    if os.geteuid() == 0:  # root writes through any mode bits; /proc takes no new files
        out = Path("/proc/star-test.bvh")
    else:
        (tmp_path / "locked").mkdir(mode=0o555)
        out = tmp_path / "locked" / "out.bvh"
    assert main(retarget(clip, shared_data, out)) == ExitStatus.ERROR
    assert_one_line(capsys, out, "cannot write: ")
    assert not out.exists()


def test_several_outputs_nothing_written_unless_all_can_be(
    clip: Path, shared_data: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    (tmp_path / "file").write_text("x")
    good, bad = tmp_path / "out" / "good.bvh", tmp_path / "file" / "bad.glb"
    assert main(retarget(clip, shared_data, good, bad)) == ExitStatus.ERROR
    assert_one_line(capsys, bad, "is a file, not a folder")
    assert not good.exists() and not good.parent.exists()


def test_an_error_during_the_write_is_one_line(tmp_path: Path) -> None:
    with (
        pytest.raises(StarInputError, match="cannot write: No space left"),
        atomic_write(tmp_path / "out.bin") as stream,
    ):
        stream.write(b"half")
        raise OSError(28, "No space left on device")
    assert os.listdir(tmp_path) == []


def _dead_pid() -> int:
    process = subprocess.Popen([sys.executable, "-c", "pass"])
    process.wait()
    return process.pid


def test_stale_temporaries_are_removed_on_the_next_write(tmp_path: Path) -> None:
    stale = tmp_path / f".clip.bvh.{_dead_pid()}.a1b2c3d4.tmp"  # a killed writer's
    live = tmp_path / f".clip.bvh.{os.getppid()}.a1b2c3d4.tmp"  # a running process's
    other = tmp_path / ".notes.tmp"  # not ours
    for path in (stale, live, other):
        path.write_bytes(b"")
    with atomic_write(tmp_path / "other.bvh") as stream:
        stream.write(b"x")
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(
        [live.name, other.name, "other.bvh"]
    )
    assert remove_stale_temporaries(tmp_path) == []


# Runs ``star retarget`` with a BVH writer that writes half a file and then blocks, so the
# test can send SIGTERM in the middle of the write.
_BLOCKING_WRITE = textwrap.dedent(
    """
    import sys, time
    from star_retarget.io import bvh
    from star_retarget.cli import main

    def write(motion, stream, **kwargs):
        stream.write(b"HIERARCHY half a file")
        stream.flush()
        print("writing", flush=True)
        time.sleep(60)

    bvh.write = write
    import star_retarget.io as io
    io._MOTION_WRITERS[".bvh"] = write
    sys.exit(main(sys.argv[1:]))
    """
)


def test_sigterm_during_a_write_removes_the_temporary_and_exits_143(
    clip: Path, shared_data: Path, tmp_path: Path
) -> None:
    out = tmp_path / "out" / "Angry.bvh"
    process = subprocess.Popen(
        [sys.executable, "-c", _BLOCKING_WRITE, *retarget(clip, shared_data, out)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=dict(os.environ, PYTHONPATH=str(PROJECT_ROOT / "src")),
    )
    assert process.stdout is not None
    assert process.stdout.readline() == "writing\n"
    assert next(p.name for p in out.parent.iterdir()).endswith(".tmp")  # mid-write
    process.send_signal(signal.SIGTERM)
    _, err = process.communicate(timeout=30)
    assert process.returncode == ExitStatus.TERMINATED == 143
    assert err == "star: terminated\n"
    assert list(out.parent.iterdir()) == []
