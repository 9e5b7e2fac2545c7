"""Batch mode: every clip of a folder, named outputs, bad files skipped, bad calls refused."""

from __future__ import annotations

import gzip
import hashlib
import json
import subprocess
import sys

import pytest

from star_retarget.batch import motion_files, retarget_folder
from star_retarget.batch.manifest import ManifestWriter
from star_retarget.data.humanoid import SLIM, STOUT, make_humanoid
from star_retarget.errors import StarError, StarInputError
from star_retarget.io import load_character, load_motion
from star_retarget.retarget.selection import MotionSelection
from tests.retarget._files import write_clip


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


def _tree(root):
    """relative path -> bytes of every file under root."""
    return {p.relative_to(root).as_posix(): p.read_bytes() for p in root.rglob("*") if p.is_file()}


def _lines(out):
    return [json.loads(line) for line in (out / "manifest.jsonl").read_text().splitlines()]


def test_a_library_mirrored_onto_two_targets_and_resumed(tmp_path, stout) -> None:
    clips = tmp_path / "clips"
    (clips / "walks" / "deep").mkdir(parents=True)
    write_clip(SLIM, clips / "a.bvh")
    write_clip(STOUT, clips / "walks" / "b.bvh")
    write_clip(SLIM, clips / "walks" / "deep" / "c.bvh", fps=30.0)
    out = clips / "out"  # inside the source tree: never read back as input
    targets = [stout, make_humanoid(SLIM)]
    items = retarget_folder(clips, targets, out, selection=MotionSelection(frames="2:30"),
                            progress=False)  # fmt: skip
    assert [(i.motion_path.name, i.target, i.status) for i in items] == [
        ("a.bvh", "Stout", "done"), ("a.bvh", "Slim", "done"),
        ("b.bvh", "Stout", "done"), ("b.bvh", "Slim", "done"),
        ("c.bvh", "Stout", "done"), ("c.bvh", "Slim", "done"),
    ]  # fmt: skip
    first = _tree(out)
    assert sorted(first) == [
        "Slim/a.bvh", "Slim/walks/b.bvh", "Slim/walks/deep/c.bvh",
        "Stout/a.bvh", "Stout/walks/b.bvh", "Stout/walks/deep/c.bvh",
        "manifest.jsonl", "summary.csv",
    ]  # fmt: skip
    assert load_motion(out / "Stout" / "walks" / "deep" / "c.bvh").num_frames == 28  # --frames
    line = _lines(out)[0]
    assert line["input"] == "a.bvh" and line["target"] == "Stout" and line["error"] is None
    assert line["request"]["frames"] == "2:30" and line["request"]["method"] == "copy"
    assert line["outputs"][0]["path"] == "Stout/a.bvh"
    assert line["outputs"][0]["sha256"] == hashlib.sha256(first["Stout/a.bvh"]).hexdigest()

    # Unchanged: everything skipped, nothing written, the manifest as it was.
    again = retarget_folder(clips, targets, out, selection=MotionSelection(frames="2:30"),
                            progress=False)  # fmt: skip
    assert {i.status for i in again} == {"skipped"}
    assert _tree(out).keys() == first.keys()
    assert (out / "manifest.jsonl").read_bytes() == first["manifest.jsonl"]
    assert "skipped" in (out / "summary.csv").read_text().splitlines()[1]

    # A changed input, a deleted output, a changed setting: only those are redone.
    write_clip(STOUT, clips / "a.bvh", fps=30.0)
    (out / "Slim" / "walks" / "b.bvh").unlink()
    again = retarget_folder(clips, targets, out, selection=MotionSelection(frames="2:30"),
                            progress=False)  # fmt: skip
    assert [i.status for i in again] == ["done", "done", "skipped", "done", "skipped", "skipped"]
    assert _tree(out)["Slim/walks/b.bvh"] == first["Slim/walks/b.bvh"]
    assert len(_lines(out)) == 6 + 3
    again = retarget_folder(clips, targets, out, progress=False)  # the whole clip now
    assert {i.status for i in again} == {"done"}

    # --force redoes all, to the same bytes.
    before = _tree(out)
    again = retarget_folder(clips, targets, out, force=True, progress=False)
    assert {i.status for i in again} == {"done"}
    after = _tree(out)
    assert {k: v for k, v in after.items() if k.endswith(".bvh")} == {
        k: v for k, v in before.items() if k.endswith(".bvh")
    }


def test_failures_are_recorded_and_retried(tmp_path, stout) -> None:
    clips = tmp_path / "clips"
    clips.mkdir()
    write_clip(SLIM, clips / "good.bvh")
    (clips / "bad.bvh").write_text("HIERARCHY\n")
    out = tmp_path / "out"
    items = retarget_folder(clips, stout, out, pen=True, progress=False)
    assert [(i.motion_path.name, i.status) for i in items] == [("bad.bvh", "failed"),
                                                                ("good.bvh", "done")]  # fmt: skip
    bad, good = _lines(out)  # in the order the items finished: one worker, path order
    assert bad["input"] == "bad.bvh" and "bad.bvh: " in bad["error"] and bad["outputs"] == []
    # Copy's Pen before is its Pen after; both are recorded with --pen.
    assert good["pen_before_pct"] == good["pen_after_pct"] == items[1].pen_after_pct >= 0
    rows = (out / "summary.csv").read_text().splitlines()
    assert rows[0].startswith("input,target,status,frames,seconds,pen_before_pct,pen_after_pct")
    assert rows[1].startswith("bad.bvh,Stout,failed,,") and "HIERARCHY" not in rows[1][:30]
    again = retarget_folder(clips, stout, out, pen=True, progress=False)
    assert [i.status for i in again] == ["failed", "skipped"]


def test_a_torn_last_line_is_dropped_and_the_rest_kept(tmp_path, stout) -> None:
    clips = tmp_path / "clips"
    clips.mkdir()
    write_clip(SLIM, clips / "a.bvh")
    write_clip(STOUT, clips / "b.bvh")
    out = tmp_path / "out"
    retarget_folder(clips, stout, out, progress=False)
    manifest = out / "manifest.jsonl"
    first, second = manifest.read_bytes().splitlines(keepends=True)
    manifest.write_bytes(first + second[:40])  # b's line cut short
    (out / ".a.bvh.999999999.abcdefgh.tmp").write_bytes(b"half")  # a dead writer's
    items = retarget_folder(clips, stout, out, progress=False)
    assert [i.status for i in items] == ["skipped", "done"]
    assert manifest.read_bytes().splitlines(keepends=True)[0] == first
    assert len(manifest.read_bytes().splitlines()) == 2
    assert not list(out.glob("*.tmp"))


def test_worker_processes_write_the_same_bytes(tmp_path, stout) -> None:
    clips = tmp_path / "clips"
    clips.mkdir()
    for name, build in (("a", SLIM), ("b", STOUT), ("c", SLIM)):
        write_clip(build, clips / f"{name}.bvh")
    retarget_folder(clips, stout, tmp_path / "one", formats=("bvh", "glb"), progress=False)
    items = retarget_folder(clips, stout, tmp_path / "two", formats=("bvh", "glb"), jobs=2,
                            progress=False)  # fmt: skip
    assert [i.status for i in items] == ["done"] * 3
    one, two = _tree(tmp_path / "one"), _tree(tmp_path / "two")
    outputs = [k for k in one if k.endswith((".bvh", ".glb"))]
    assert len(outputs) == 6 and all(one[k] == two[k] for k in outputs)
    strip = ("finished_at", "seconds")
    lines = {(d["input"], d["target"]): {k: v for k, v in d.items() if k not in strip}
             for d in _lines(tmp_path / "two")}  # fmt: skip
    assert lines == {(d["input"], d["target"]): {k: v for k, v in d.items() if k not in strip}
                     for d in _lines(tmp_path / "one")}  # fmt: skip


def test_one_batch_at_a_time_writes_a_folder(tmp_path, stout) -> None:
    write_clip(SLIM, tmp_path / "a.bvh")
    out = tmp_path / "out"
    out.mkdir()
    holder = ManifestWriter(out, {}, tidy=True)  # another batch, holding the folder
    with holder, pytest.raises(StarError, match="another star retarget is writing here"):
        retarget_folder(tmp_path, stout, out, progress=False)
    assert not (out / "a.bvh").exists()


_AFTER_OPENMP = """
import sys, numpy as np, torch
from pathlib import Path
from pykdtree.kdtree import KDTree
from star_retarget.batch import retarget_folder
from star_retarget.data.humanoid import STOUT, make_humanoid
torch.set_num_threads(2)
x = torch.randn(512, 512)
(x @ x).sum()  # this process's OpenMP pools have run threads: a fork inherits their state
KDTree(np.random.rand(20000, 3)).query(np.random.rand(20000, 3))
items = retarget_folder(sys.argv[1], make_humanoid(STOUT), sys.argv[2], jobs=2, pen=True,
                        progress=False)
print(",".join(i.status for i in items))
"""


def test_forked_workers_after_this_process_ran_openmp_threads(tmp_path) -> None:
    """GNU OpenMP hangs in a fork whose parent ran its threads, unless the child stays on one."""
    clips = tmp_path / "clips"
    clips.mkdir()
    for name, build in (("a", SLIM), ("b", STOUT)):
        write_clip(build, clips / f"{name}.bvh")
    script = tmp_path / "after_openmp.py"
    script.write_text(_AFTER_OPENMP)
    run = subprocess.run([sys.executable, str(script), str(clips), str(tmp_path / "out")],
                         capture_output=True, text=True, timeout=300)  # fmt: skip
    assert run.returncode == 0, run.stderr
    assert run.stdout.split() == ["done,done"]


def test_fbx_clips_onto_an_fbx_target_with_two_jobs(tmp_path, shared_data) -> None:
    # The FBX reader runs in a child process: a worker must be allowed children, and a forked
    # worker must start its own fork server (the batch's already read the FBX target).
    pytest.importorskip("ufbx")
    clips = tmp_path / "clips"
    clips.mkdir()
    for name in ("Situp To Idle", "Removing Driver"):
        (clips / f"{name}.fbx").symlink_to(shared_data / f"mixamo/fbx/clips/Ortiz/{name}.fbx")
    target = load_character(shared_data / "fbx" / "x_bot.fbx")
    one = retarget_folder(clips, target, tmp_path / "one", progress=False)
    two = retarget_folder(clips, target, tmp_path / "two", jobs=2, progress=False)
    assert [i.status for i in two] == [i.status for i in one] == ["done", "done"]
    for item in one:
        name = item.outputs[0].name
        assert (tmp_path / "two" / name).read_bytes() == item.outputs[0].read_bytes()
