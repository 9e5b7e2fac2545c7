"""``io.output_guard``: the one rule for outputs, on tiny files (issue 35)."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from star_retarget.errors import StarInputError, check_regular
from star_retarget.io import MARKER_NAME, Inputs, OwnedFolder, check_outputs, check_run_folder


def test_inputs_are_found_by_path_link_and_inode(tmp_path: Path) -> None:
    source = tmp_path / "a.bvh"
    source.write_text("x")
    os.link(source, tmp_path / "hard.bvh")
    (tmp_path / "soft.bvh").symlink_to(source)
    (tmp_path / "sub").mkdir()
    inputs = Inputs([source, None])
    for same in ("a.bvh", "hard.bvh", "soft.bvh", "sub/../a.bvh"):
        assert inputs.find(tmp_path / same) == source, same
    assert inputs.find(tmp_path / "other.bvh") is None


def test_check_outputs_refuses_an_input_and_a_special_file(tmp_path: Path) -> None:
    source = tmp_path / "map.json"
    source.write_text("{}")
    with pytest.raises(StarInputError, match="refusing to overwrite the input"):
        check_outputs([tmp_path / "ok.bvh", source], [source])
    fifo = tmp_path / "pipe.bvh"
    os.mkfifo(fifo)
    with pytest.raises(StarInputError, match="cannot write: it is a FIFO"):
        check_outputs([fifo])
    with pytest.raises(StarInputError, match="named twice"):
        check_outputs([tmp_path / "x.bvh", tmp_path / "sub" / ".." / "x.bvh"])
    check_outputs([tmp_path / "new" / "deep" / "x.bvh"])  # a folder to be made is fine
    assert sorted(p.name for p in tmp_path.iterdir()) == ["map.json", "pipe.bvh"]  # no probe


def test_check_outputs_proves_the_folder_writable(tmp_path: Path) -> None:
    if os.geteuid() == 0:  # root writes through any mode bits; /proc takes no new files
        bad = Path("/proc/star-test.glb")
    else:
        (tmp_path / "locked").mkdir(mode=0o555)
        bad = tmp_path / "locked" / "x.glb"
    with pytest.raises(StarInputError, match="cannot write: "):
        check_outputs([tmp_path / "a.bvh", bad])


def test_an_exclusive_folder_must_be_empty_or_ours(tmp_path: Path) -> None:
    folder = tmp_path / "view"
    assert OwnedFolder.open(folder, "star view", exclusive=True).owned == set()  # absent
    folder.mkdir()
    (folder / "notes.txt").write_text("mine")
    with pytest.raises(StarInputError, match="star view did not write"):
        OwnedFolder.open(folder, "star view", exclusive=True)
    shared = OwnedFolder.open(folder, "star retarget", exclusive=False)  # may add files
    with pytest.raises(StarInputError, match="not replacing it"):
        shared.check("notes.txt", Inputs([]))
    shared.check("new.bvh", Inputs([]))


def test_record_check_and_rewrite(tmp_path: Path) -> None:
    owned = OwnedFolder.open(tmp_path / "out", "star view", exclusive=True)
    owned.record(["index.html", "panels/00_copy.glb"])
    owned.record(["index.html"])  # once only
    again = OwnedFolder.open(tmp_path / "out", "star view", exclusive=True)
    assert again.owned == {"index.html", "panels/00_copy.glb"}
    (tmp_path / "out" / "index.html").write_text("ours")
    again.check("index.html", Inputs([]))
    again.rewrite(["scene.json"])
    lines = (tmp_path / "out" / MARKER_NAME).read_text().splitlines()
    assert lines[1:] == ["scene.json"]
    with pytest.raises(StarInputError, match="written by star view, not star retarget"):
        OwnedFolder.open(tmp_path / "out", "star retarget", exclusive=False)


def test_a_link_in_place_of_our_file_is_not_replaced(tmp_path: Path) -> None:
    owned = OwnedFolder.open(tmp_path, "star view", exclusive=True)
    owned.record(["index.html"])
    (tmp_path / "elsewhere.html").write_text("the user's")
    (tmp_path / "index.html").symlink_to(tmp_path / "elsewhere.html")
    with pytest.raises(StarInputError, match="not replacing it"):
        owned.check("index.html", Inputs([]))


def test_a_run_folder(tmp_path: Path) -> None:
    check_run_folder(tmp_path / "new", resume=False)
    run = tmp_path / "run"
    run.mkdir()
    check_run_folder(run, resume=False)  # empty
    (run / "log.csv").write_text("step\n")
    with pytest.raises(StarInputError, match="--resume"):
        check_run_folder(run, resume=False)
    check_run_folder(run, resume=True)
    with pytest.raises(StarInputError, match="is a file"):
        check_run_folder(run / "log.csv", resume=False)
    with pytest.raises(StarInputError, match="is a file, not a folder"):
        check_run_folder(run / "log.csv" / "sub", resume=False)


@pytest.mark.parametrize("special", ["fifo", "/dev/zero", "/dev/urandom", "folder", "missing"])
def test_check_regular_refuses_before_opening(tmp_path: Path, special: str) -> None:
    path = {"fifo": tmp_path / "f", "folder": tmp_path, "missing": tmp_path / "none"}.get(
        special, Path(special)
    )
    if special == "fifo":
        os.mkfifo(path)
    cause = {"fifo": "a FIFO", "folder": "a folder", "missing": "No such file"}.get(
        special, "a character device"
    )
    with pytest.raises(StarInputError, match=cause):
        check_regular(path)
