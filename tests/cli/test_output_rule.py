"""Issue 35, Deliver 1: the nine ways a command once destroyed a user's file, each refused.

Each test replays one case of the issue on shared data and checks that the user's files are
byte for byte what they were (a refusal is exit 1 and one line naming the file).
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from star_retarget.cli import ExitStatus, main
from star_retarget.io import MARKER_NAME
from star_retarget.retarget.star import default_model
from star_retarget.rig.joint_maps import NAME_MAPS

CLIP = "mixamo/motions/r2et_demo/Ortiz/Angry.bvh.gz"
TARGET = "mixamo/characters/Castle_Guard.npz"
GLB_TARGET = "gltf/Xbot.glb"
FRAMES = "--frames=0:6"  # short clips: the point is what is written, not the motion


def snapshot(folder: Path) -> dict[str, bytes | None]:
    """Every path under ``folder`` and its bytes (None for a folder)."""
    return {
        p.relative_to(folder).as_posix(): None if p.is_dir() else p.read_bytes()
        for p in sorted(folder.rglob("*"))
    }


def assert_one_line(capsys: pytest.CaptureFixture[str], path: Path, cause: str) -> None:
    err = capsys.readouterr().err
    assert err.count("\n") == 1, err
    assert err.startswith(f"star: error: {path}: ") and cause in err, err


@pytest.fixture
def clip(shared_data: Path, tmp_path: Path) -> Path:
    path = tmp_path / "Angry.bvh.gz"
    shutil.copy(shared_data / CLIP, path)
    return path


def one_clip(shared_data: Path, clip: Path, *extra: str) -> list[str]:
    return ["-q", "retarget", str(clip), "--target", str(shared_data / TARGET), FRAMES, *extra]


@pytest.fixture(scope="module")
def result_glb(shared_data: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A short retargeted GLB of shared data, to view."""
    out = tmp_path_factory.mktemp("glb") / "result.glb"
    argv = ["-q", "retarget", str(shared_data / CLIP), "--target", str(shared_data / TARGET)]
    assert main([*argv, FRAMES, "-o", str(out)]) == ExitStatus.OK
    return out


def view(glb: Path, folder: Path) -> int:
    return main(["-q", "view", str(glb), "-o", str(folder), "--no-serve"])


# 1. -o equal to the --joint-map file
def test_an_output_that_is_the_joint_map_is_refused(
    shared_data: Path, clip: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    mixamo = next(m for m in NAME_MAPS if m.name == "mixamo")
    joint_map = tmp_path / "map.bvh"  # a valid map, under a name an output may have
    joint_map.write_text(json.dumps({"joints": {k: list(v) for k, v in mixamo.joints.items()}}))
    before = joint_map.read_bytes()
    argv = one_clip(shared_data, clip, "--joint-map", str(joint_map), "-o", str(joint_map))
    assert main(argv) == ExitStatus.ERROR
    assert_one_line(capsys, joint_map, f"refusing to overwrite the input {joint_map}")
    assert joint_map.read_bytes() == before


# 2. -o equal to the --checkpoint file
def test_an_output_that_is_the_checkpoint_is_refused(
    shared_data: Path, clip: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    checkpoint = tmp_path / "model.bvh"
    shutil.copy(default_model(), checkpoint)
    before = checkpoint.read_bytes()
    argv = one_clip(shared_data, clip, "--method", "star", "--checkpoint", str(checkpoint))
    assert main([*argv, "-o", str(checkpoint)]) == ExitStatus.ERROR
    assert_one_line(capsys, checkpoint, "refusing to overwrite the input")
    assert checkpoint.read_bytes() == before


# 3. a batch whose OUT_DIR is inside SRC_DIR, holding a user's clip
def test_a_batch_into_a_user_folder_inside_the_sources_is_refused(
    shared_data: Path, clip: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    src = clip.parent
    keep = src / "keep"
    keep.mkdir()
    shutil.copy(
        shared_data
        / "mocap"
        / "bandai"
        / sorted(p.name for p in (shared_data / "mocap" / "bandai").glob("*.bvh"))[0],
        keep / "Angry.bvh",
    )
    before = snapshot(src)
    argv = ["-q", "retarget", str(src), "--target", str(shared_data / TARGET), FRAMES]
    assert main([*argv, "-o", str(keep)]) == ExitStatus.ERROR
    assert_one_line(capsys, keep, "did not write")
    assert snapshot(src) == before
    # Empty, or a batch folder of ours, it is fine, and a rerun skips what it did.
    fresh = src / "out"
    assert main([*argv, "-o", str(fresh)]) == ExitStatus.OK
    assert (fresh / "Angry.bvh").is_file() and (fresh / MARKER_NAME).is_file()
    assert main([*argv, "-o", str(fresh)]) == ExitStatus.OK


# 4. a batch writing over a GLB target that sits in OUT_DIR under a clip's output name
def test_a_batch_never_writes_over_a_target_or_a_file_in_out_dir(
    shared_data: Path, clip: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    src, out = clip.parent / "src", tmp_path / "out"
    src.mkdir()
    clip.rename(src / clip.name)
    out.mkdir()
    target = out / "Angry.glb"
    shutil.copy(shared_data / GLB_TARGET, target)
    before = snapshot(out)
    argv = ["-q", "retarget", str(src), FRAMES, "--format", "glb", "-o", str(out)]
    assert main([*argv, "--target", str(target)]) == ExitStatus.ERROR
    assert_one_line(capsys, target, "refusing to overwrite the input")
    assert snapshot(out) == before
    # A file of the user's under an output name, not an input, is not replaced either.
    argv = ["-q", "retarget", str(src), FRAMES, "--target", str(shared_data / TARGET)]
    assert main([*argv, "-o", str(out), "--format", "glb"]) == ExitStatus.ERROR
    assert_one_line(capsys, target, "not replacing it")
    assert snapshot(out) == before


# 5. star view -o DIR into a user's folder that holds a scene.json
def test_view_into_a_user_folder_is_refused(
    result_glb: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    folder = tmp_path / "mine"
    (folder / "src").mkdir(parents=True)
    (folder / "scene.json").write_text('{"mine": true}')
    (folder / "src" / "main.py").write_text("print('mine')")
    (folder / "notes.txt").write_text("keep me")
    before = snapshot(folder)
    assert view(result_glb, folder) == ExitStatus.ERROR
    assert_one_line(capsys, folder, "did not write")
    assert snapshot(folder) == before


# 6. a rerun into a viewer folder, which the user added files to
def test_a_rerun_into_a_viewer_folder_keeps_the_users_files(
    result_glb: Path, tmp_path: Path
) -> None:
    folder = tmp_path / "page"
    assert view(result_glb, folder) == ExitStatus.OK
    written = snapshot(folder)
    (folder / "notes.txt").write_text("keep me")
    (folder / "panels" / "mine.bin").write_bytes(b"mine")
    assert view(result_glb, folder) == ExitStatus.OK
    after = snapshot(folder)
    assert after.pop("notes.txt") == b"keep me" and after.pop("panels/mine.bin") == b"mine"
    assert after == written


def test_a_rerun_removes_only_its_own_stale_files(result_glb: Path, tmp_path: Path) -> None:
    folder = tmp_path / "page"
    second = tmp_path / "second.glb"
    shutil.copy(result_glb, second)
    assert main(["-q", "view", str(result_glb), str(second), "-o", str(folder), "--no-serve"]) == 0
    panels = sorted(p.name for p in (folder / "panels").iterdir())
    assert len(panels) == 6  # per panel a GLB, its penetration masks and its contact marks
    (folder / "notes.txt").write_text("keep me")
    assert view(result_glb, folder) == ExitStatus.OK
    assert len(list((folder / "panels").iterdir())) == 3  # our second panel's files went
    assert (folder / "notes.txt").read_text() == "keep me"
    scene = json.loads((folder / "scene.json").read_text())
    assert len(scene["panels"]) == 1


# 7. star view DIR/mine.glb -o DIR: its own input inside DIR
def test_view_of_a_glb_inside_the_folder_never_deletes_it(
    result_glb: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    folder = tmp_path / "dir"
    folder.mkdir()
    mine = folder / "mine.glb"
    shutil.copy(result_glb, mine)
    before = snapshot(folder)
    assert view(mine, folder) == ExitStatus.ERROR  # a folder of the user's files
    assert_one_line(capsys, folder, "did not write")
    assert snapshot(folder) == before
    # In a viewer folder of ours, the input is kept and is not replaced.
    page = tmp_path / "page"
    assert view(result_glb, page) == ExitStatus.OK
    inside = page / "mine.glb"
    shutil.copy(result_glb, inside)
    assert view(inside, page) == ExitStatus.OK
    assert inside.read_bytes() == result_glb.read_bytes()
    # Our own panel as the input: a stale file of ours, but an input, so it stays.
    panel = next(p for p in (page / "panels").iterdir() if p.suffix == ".glb")
    data = panel.read_bytes()
    assert view(panel, page) == ExitStatus.OK
    assert panel.read_bytes() == data


def test_view_through_a_link_to_a_viewer_folder(result_glb: Path, tmp_path: Path) -> None:
    page, link = tmp_path / "page", tmp_path / "link"
    assert view(result_glb, page) == ExitStatus.OK
    link.symlink_to(page, target_is_directory=True)
    (page / "notes.txt").write_text("keep me")
    assert view(result_glb, link) == ExitStatus.OK
    assert link.is_symlink() and (page / "scene.json").is_file()
    assert (page / "notes.txt").read_text() == "keep me"


# 8. -o a.bvh -o /proc/x.glb: the first output replaced before the second fails
def test_no_output_is_replaced_unless_every_one_can_be_written(
    shared_data: Path, clip: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    existing = tmp_path / "a.bvh"
    existing.write_text("the user's a.bvh")
    if os.geteuid() == 0:  # root writes through any mode bits; /proc takes no new files
        bad = Path("/proc/x.glb")
    else:
        (tmp_path / "locked").mkdir(mode=0o555)
        bad = tmp_path / "locked" / "x.glb"
    assert main(one_clip(shared_data, clip, "-o", str(existing), "-o", str(bad))) == 1
    assert_one_line(capsys, bad, "cannot write: ")
    assert existing.read_text() == "the user's a.bvh"


# 9. star train --out RUN without --resume into a finished run's folder
def test_train_into_an_existing_run_without_resume_is_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    run = tmp_path / "run"
    run.mkdir()
    for name, text in (("log.csv", "step,loss\n0,1.0\n"), ("val.csv", "step\n0\n"),
                       ("config.json", "{}")):  # fmt: skip
        (run / name).write_text(text)
    before = snapshot(run)
    assert main(["train", "--out", str(run)]) == ExitStatus.ERROR
    assert_one_line(capsys, run, "--resume")
    assert snapshot(run) == before


@pytest.mark.parametrize(
    ("kind", "cause"),
    [("file", "is a file"), ("under_a_file", "is a file, not a folder"), ("proc", "cannot write")],
)
def test_train_out_that_cannot_be_a_run_folder(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], kind: str, cause: str
) -> None:
    (tmp_path / "file").write_text("mine")
    out = {"file": tmp_path / "file", "under_a_file": tmp_path / "file" / "run"}.get(
        kind, Path("/proc/star-run")
    )
    if kind == "proc" and os.geteuid() != 0:
        (tmp_path / "locked").mkdir(mode=0o555)  # where no file can be made, as /proc for root
        out = tmp_path / "locked" / "run"
    assert main(["train", "--out", str(out)]) == ExitStatus.ERROR
    assert_one_line(capsys, out, cause)
    assert (tmp_path / "file").read_text() == "mine"


def test_resume_removes_the_stale_temporaries_of_a_killed_checkpoint_write(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    run = tmp_path / "run"
    run.mkdir()
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    stale = run / f".last.safetensors.{dead.pid}.a1b2c3d4.tmp"  # kill -9 mid-write
    stale.write_bytes(b"half a checkpoint")
    (run / "log.csv").write_text("step\n0\n")
    # Fails later (no data here), but the run folder is tidied first.
    argv = ["train", "--out", str(run), "--resume", "--set", f"data={tmp_path / 'none'}"]
    assert main(argv) == ExitStatus.ERROR
    capsys.readouterr()
    assert not stale.exists() and (run / "log.csv").read_text() == "step\n0\n"
