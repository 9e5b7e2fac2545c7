"""Issue 18: a batch killed with SIGKILL and rerun writes exactly an uninterrupted run's files."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

import star_retarget
from star_retarget.cli import ExitStatus, main
from star_retarget.data.humanoid import SLIM, STOUT, make_humanoid
from tests.retarget._files import write_clip, write_npz

NUM_CLIPS = 16


def _outputs(root: Path) -> dict[str, bytes]:
    return {p.relative_to(root).as_posix(): p.read_bytes() for p in root.rglob("*.bvh")}


def _manifest(out: Path) -> list[bytes]:
    path = out / "manifest.jsonl"
    return path.read_bytes().splitlines(keepends=True) if path.exists() else []


def _processes_naming(path: Path) -> list[int]:
    """Live processes whose command line holds ``path`` (Linux /proc; none elsewhere)."""
    pids = []
    for cmdline in Path("/proc").glob("[0-9]*/cmdline"):
        try:
            arguments = cmdline.read_bytes().split(b"\0")
            status = (cmdline.parent / "stat").read_text().split(") ")[-1]
        except OSError:  # exited meanwhile
            continue
        if str(path).encode() in arguments and not status.startswith("Z"):
            pids.append(int(cmdline.parent.name))
    return pids


# Slow job: whether the kill lands mid-batch depends on the machine's speed (a fast one can
# finish all 16 items between two polls). The deterministic resume cases (torn manifest lines,
# outputs removed, a changed request) are in tests/batch/test_folder.py.
@pytest.mark.slow
def test_kill_9_and_resume(tmp_path: Path, capsys) -> None:
    clips = tmp_path / "clips"
    for i in range(NUM_CLIPS):
        (clips / f"set{i % 2}").mkdir(parents=True, exist_ok=True)
        write_clip(SLIM if i % 3 else STOUT, clips / f"set{i % 2}" / f"clip{i:02d}.bvh")
    target = write_npz(make_humanoid(STOUT), tmp_path / "stout.npz")
    argv = ["-q", "retarget", str(clips), "--target", str(target), "--pen"]
    assert main([*argv, "-o", str(tmp_path / "whole"), "--jobs", "1"]) == ExitStatus.OK
    whole = _outputs(tmp_path / "whole")
    assert len(whole) == NUM_CLIPS

    out = tmp_path / "out"
    env = {**os.environ, "PYTHONPATH": str(Path(star_retarget.__file__).parents[1])}
    killed = subprocess.Popen(
        [sys.executable, "-m", "star_retarget", *argv, "-o", str(out), "--jobs", "2"],
        env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
    )  # fmt: skip
    deadline = time.monotonic() + 120
    while not _manifest(out) and killed.poll() is None and time.monotonic() < deadline:
        time.sleep(0.005)
    killed.send_signal(signal.SIGKILL)
    killed.wait()
    # Its orphaned workers see their pipes close and exit after the item they are on.
    orphans = _processes_naming(out)
    while orphans and time.monotonic() < deadline:
        time.sleep(0.05)
        orphans = _processes_naming(out)
    assert not orphans, f"worker processes {orphans} outlived the killed batch"
    finished = _manifest(out)
    assert 1 <= len(finished) < NUM_CLIPS, "the run was not killed part-way"

    capsys.readouterr()
    assert main([*argv[1:], "-o", str(out), "--jobs", "1"]) == ExitStatus.OK  # with its summary
    summary = capsys.readouterr().out
    assert f"{NUM_CLIPS - len(finished)} done, {len(finished)} skipped (done before)" in summary
    assert _outputs(out) == whole  # byte for byte
    lines = _manifest(out)
    assert lines[: len(finished)] == finished  # nothing finished was redone
    assert sorted(json.loads(line)["input"] for line in lines) == sorted(
        p.relative_to(clips).as_posix() for p in clips.rglob("*.bvh")
    )  # each clip once
    assert not [p for p in out.rglob("*") if p.name.endswith(".tmp")]
