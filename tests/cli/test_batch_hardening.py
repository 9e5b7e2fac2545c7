"""Issue 35, Deliver 3: a batch survives a hand-edited manifest, a clip too short to measure,
special files, an unreadable sub-folder and a Ray address where nothing listens."""

from __future__ import annotations

import json
import os
import shutil
import socket
import time
from pathlib import Path

import pytest

from star_retarget.cli import ExitStatus, main
from star_retarget.io import load_motion, save_motion

CLIP = "mixamo/motions/r2et_demo/Ortiz/Angry.bvh.gz"
TARGET = "mixamo/characters/Castle_Guard.npz"


def batch(shared_data: Path, src: Path, out: Path, *extra: str) -> list[str]:
    return ["retarget", str(src), "--target", str(shared_data / TARGET), "--frames=0:4",
            "--jobs", "1", "-o", str(out), *extra]  # fmt: skip


@pytest.fixture(scope="module")
def done(shared_data: Path, tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """A finished one-clip batch: (source folder, output folder)."""
    root = tmp_path_factory.mktemp("batch")
    src, out = root / "src", root / "out"
    src.mkdir()
    shutil.copy(shared_data / CLIP, src / "Angry.bvh.gz")
    assert main(["-q", *batch(shared_data, src, out)]) == ExitStatus.OK
    return src, out


def _record(out: Path) -> dict:
    (line,) = (out / "manifest.jsonl").read_text().splitlines()
    return json.loads(line)


EDITS = {
    "outputs_null": ("outputs", None),
    "outputs_string": ("outputs", "Angry.bvh"),
    "outputs_ints": ("outputs", [1, 2]),
    "outputs_without_bytes": ("outputs", [{"path": "Angry.bvh", "sha256": "0" * 64}]),
    "input_list": ("input", ["Angry.bvh.gz"]),
    "target_dict": ("target", {"name": "Castle_Guard"}),
    "seconds_string": ("seconds", "fast"),
    "pen_string": ("pen_after_pct", "low"),
    "frames_negative": ("frames", -3),
    "request_list": ("request", []),
    "unknown_key": ("colour", "red"),
}


@pytest.mark.parametrize("case", sorted(EDITS))
def test_a_hand_edited_manifest_line_is_reported_and_redone(
    shared_data: Path, done: tuple[Path, Path], tmp_path: Path, capsys, caplog, case: str
) -> None:
    src, finished = done
    out = tmp_path / "out"
    shutil.copytree(finished, out)
    key, value = EDITS[case]
    record = {**_record(out), key: value}
    (out / "manifest.jsonl").write_text(json.dumps(record) + "\n")
    assert main(["-q", *batch(shared_data, src, out)]) == ExitStatus.OK
    assert capsys.readouterr().err == ""
    (warning,) = [r.getMessage() for r in caplog.records]  # one line per unusable line
    assert "manifest.jsonl line 1: " in warning and key in warning, warning
    redone = _record(out)  # the line rewritten by a fresh run of the item
    assert redone["error"] is None and redone["outputs"][0]["path"] == "Angry.bvh"
    assert (out / "Angry.bvh").read_bytes() == (finished / "Angry.bvh").read_bytes()


def test_a_torn_and_a_foreign_line_are_each_reported(
    shared_data: Path, done: tuple[Path, Path], tmp_path: Path, caplog
) -> None:
    src, finished = done
    out = tmp_path / "out"
    shutil.copytree(finished, out)
    good = (out / "manifest.jsonl").read_text()
    (out / "manifest.jsonl").write_text("[" * 5000 + "\n" + good + '{"input": "x"\n')
    assert main(["-q", *batch(shared_data, src, out)]) == ExitStatus.OK
    first, third = [r.getMessage() for r in caplog.records]
    assert "manifest.jsonl line 1: the line: nested deeper than" in first, first
    assert "manifest.jsonl line 3: the line is not JSON" in third, third
    assert (out / "manifest.jsonl").read_text() == good  # the rewritten, tidy manifest


def _short_clip(shared_data: Path, path: Path, num_frames: int) -> Path:
    save_motion(load_motion(shared_data / CLIP, canonical=False).slice(0, num_frames), path)
    return path


def test_a_two_frame_clip_with_pen_is_recorded_not_fatal(
    shared_data: Path, tmp_path: Path, capsys
) -> None:
    src = tmp_path / "src"
    src.mkdir()
    for name, frames in (("a", 6), ("b", 2), ("c", 6)):
        _short_clip(shared_data, src / f"{name}.bvh", frames)
    out = tmp_path / "out"
    argv = ["-q", "retarget", str(src), "--target", str(shared_data / TARGET), "--pen"]
    assert main([*argv, "--jobs", "1", "-o", str(out)]) == ExitStatus.OK
    assert sorted(p.name for p in out.glob("*.bvh")) == ["a.bvh", "b.bvh", "c.bvh"]
    lines = {
        d["input"]: d for d in map(json.loads, (out / "manifest.jsonl").read_text().splitlines())
    }
    assert lines["b.bvh"]["frames"] == 2 and lines["b.bvh"]["pen_after_pct"] >= 0


@pytest.mark.parametrize("special", ["fifo", "dev_zero"])
def test_a_special_file_among_the_motions_fails_alone(
    shared_data: Path, tmp_path: Path, capsys, special: str
) -> None:
    src = tmp_path / "src"
    src.mkdir()
    shutil.copy(shared_data / CLIP, src / "Angry.bvh.gz")
    bad = src / "pipe.bvh"
    if special == "fifo":
        os.mkfifo(bad)
    else:
        bad.symlink_to("/dev/zero")
    started = time.monotonic()
    code = main(["-q", *batch(shared_data, src, tmp_path / "out")])
    assert time.monotonic() - started < 120  # no hang (a FIFO read blocks forever)
    assert code == ExitStatus.ERROR  # the batch's "some items failed"
    err = capsys.readouterr().err
    assert f"{bad}: cannot read: it is a" in err and "not a regular file" in err, err
    assert (tmp_path / "out" / "Angry.bvh").is_file()


def test_an_unreadable_sub_folder_is_reported(
    shared_data: Path, tmp_path: Path, capsys, monkeypatch: pytest.MonkeyPatch
) -> None:
    src = tmp_path / "src"
    (src / "locked").mkdir(parents=True)
    shutil.copy(shared_data / CLIP, src / "Angry.bvh.gz")
    shutil.copy(shared_data / CLIP, src / "locked" / "Other.bvh.gz")
    real_scandir = os.scandir

    def scandir(path=".", *args, **kwargs):  # chmod 000 stops no root: refuse as it would
        if Path(path) == src / "locked":
            raise PermissionError(13, "Permission denied", str(path))
        return real_scandir(path, *args, **kwargs)

    monkeypatch.setattr(os, "scandir", scandir)
    assert main(["-q", *batch(shared_data, src, tmp_path / "out")]) == ExitStatus.ERROR
    err = capsys.readouterr().err
    assert err.count("\n") == 1, err
    assert f"{src / 'locked'}: cannot list this folder: Permission denied" in err
    assert not (tmp_path / "out").exists()


def test_a_ray_address_where_nothing_listens_fails_in_seconds(
    shared_data: Path, done: tuple[Path, Path], tmp_path: Path, capsys
) -> None:
    pytest.importorskip("ray", reason="Ray is not installed (pip install 'star-retarget[ray]')")
    src, _ = done
    with socket.socket() as probe:  # a port that was free a moment ago: nothing listens
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    started = time.monotonic()
    argv = batch(shared_data, src, tmp_path / "out", "--executor", "ray")
    assert main([*argv, "--address", f"127.0.0.1:{port}"]) == ExitStatus.ERROR
    assert time.monotonic() - started < 30
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and f"--address 127.0.0.1:{port}: nothing answers there" in err
    assert not (tmp_path / "out").exists()
