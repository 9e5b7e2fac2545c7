"""Batch mode: every clip of a folder, named outputs, bad files skipped, bad calls refused."""

from __future__ import annotations

import gzip

import pytest

from star_retarget.errors import StarError, StarInputError
from star_retarget.io import load_motion
from star_retarget.retarget import motion_files, retarget_folder
from star_retarget.retarget.humanoid import SLIM, STOUT, make_humanoid

from ._files import write_clip


@pytest.fixture(scope="module")
def stout():
    return make_humanoid(STOUT)


def test_a_folder_with_one_bad_file(tmp_path, stout) -> None:
    clips = tmp_path / "clips"
    clips.mkdir()
    write_clip(SLIM, clips / "b_walk.bvh")
    write_clip(STOUT, clips / "a_walk.bvh")
    (clips / "c_broken.bvh").write_text("HIERARCHY\nROOT Hips\n")
    (clips / "notes.txt").write_text("not a motion")
    items = retarget_folder(clips, stout, tmp_path / "out", formats=("bvh", "glb"), progress=False)
    assert [i.motion_path.name for i in items] == ["a_walk.bvh", "b_walk.bvh", "c_broken.bvh"]
    assert [i.error is None for i in items] == [True, True, False]
    assert "c_broken.bvh" in str(items[2].error)
    assert items[0].outputs == (tmp_path / "out" / "a_walk.bvh", tmp_path / "out" / "a_walk.glb")
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == [
        "a_walk.bvh", "a_walk.glb", "b_walk.bvh", "b_walk.glb", "manifest.jsonl", "summary.csv",
    ]  # fmt: skip
    assert load_motion(items[1].outputs[0]).num_frames == 35  # 1.75 s at 20 fps


def test_gzipped_clips_keep_their_clip_name(tmp_path, stout) -> None:
    clips = tmp_path / "clips"
    clips.mkdir()
    plain = write_clip(SLIM, tmp_path / "Angry.bvh")
    (clips / "Angry.bvh.gz").write_bytes(gzip.compress(plain.read_bytes()))
    (item,) = retarget_folder(clips, stout, tmp_path / "out", progress=False)
    assert item.outputs == (tmp_path / "out" / "Angry.bvh",)


def test_bad_calls_are_refused_before_any_work(tmp_path, stout) -> None:
    with pytest.raises(StarInputError, match="not a folder"):
        motion_files(tmp_path / "nowhere")
    with pytest.raises(StarInputError, match="no motion files"):
        motion_files(tmp_path)
    write_clip(SLIM, tmp_path / "walk.bvh")
    (tmp_path / "walk.bvh.gz").write_bytes(b"")
    with pytest.raises(StarInputError, match="would share one output"):
        motion_files(tmp_path)
    with pytest.raises(StarError, match="unknown output format 'fbx'"):
        retarget_folder(tmp_path, stout, tmp_path / "out", formats=("fbx",))
    with pytest.raises(StarError, match="unknown method"):
        retarget_folder(tmp_path, stout, tmp_path / "out", method="magic")
    assert not (tmp_path / "out").exists()
    (tmp_path / "walk.bvh.gz").unlink()
    before = (tmp_path / "walk.bvh").read_bytes()
    with pytest.raises(StarError, match=r"walk\.bvh would overwrite an input"):
        retarget_folder(tmp_path, stout, tmp_path, formats=("glb", "bvh"))
    assert (tmp_path / "walk.bvh").read_bytes() == before
    assert not (tmp_path / "walk.glb").exists()
