"""--clip, --frames, --joint-map and the summary line of ``star retarget``; inspect's listing."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from star_retarget.cli import ExitStatus, main
from star_retarget.data.humanoid import SLIM, STOUT, make_humanoid
from star_retarget.errors import StarError
from star_retarget.io import gltf_write, load_character, load_motion
from star_retarget.retarget.selection import frame_range

from ..retarget._files import write_clip, write_npz


@pytest.fixture(scope="module")
def files(tmp_path_factory) -> dict[str, Path]:
    root = tmp_path_factory.mktemp("clips")
    clip = write_clip(SLIM, root / "walk.bvh")  # 35 frames at 20 fps
    glb = root / "slim.glb"
    gltf_write.write_glb(make_humanoid(SLIM), load_motion(clip), glb)
    return {
        "clip": clip,
        "glb": glb,
        "stout": write_npz(make_humanoid(STOUT), root / "stout.npz"),
    }


def _retarget(files: dict[str, Path], out: Path, *extra: str, motion: str = "clip") -> int:
    return main(["retarget", str(files[motion]), "--target", str(files["stout"]), "-o", str(out),
                 *extra])  # fmt: skip


def test_frame_range_in_frames_and_seconds() -> None:
    assert frame_range("10:20", 100, 30.0) == (10, 20)
    assert frame_range(":20", 100, 30.0) == (0, 20)
    assert frame_range("90:", 100, 30.0) == (90, 100)
    assert frame_range("1s:2.5s", 100, 30.0) == (30, 75)
    assert frame_range(".5s:", 100, 30.0) == (15, 100)
    for bad, cause in (("10", "expected A:B"), ("a:b", "expected A:B"), ("5:5", "no frames"),
                       ("0:101", "the clip has 100 frames")):  # fmt: skip
        with pytest.raises(StarError, match=cause):
            frame_range(bad, 100, 30.0)


def test_summary_line_and_frames(files, tmp_path, capsys) -> None:
    out = tmp_path / "part.bvh"
    assert _retarget(files, out, "--frames", "5:20") == ExitStatus.OK
    line = capsys.readouterr().out.strip()
    assert line.startswith("walk: 15 frames at 20 fps (0.70 s) -> Stout by star in ")  # the default
    assert line.endswith(f"; wrote {out}")
    assert load_motion(out).num_frames == 15
    assert _retarget(files, tmp_path / "s.bvh", "--frames", "0.5s:1s", "--quiet") == 0
    assert capsys.readouterr().out == ""
    assert load_motion(tmp_path / "s.bvh").num_frames == 10


def test_json_and_metrics(files, tmp_path, capsys) -> None:
    argv = ("--json", "--metrics", "--frames", ":8", "--method", "copy")
    assert _retarget(files, tmp_path / "m.bvh", *argv) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["frames"] == 8 and summary["method"] == "copy"
    assert summary["pen_pct"] == summary["copy_pen_pct"]  # the method is copy
    assert 0.0 <= summary["pen_pct"] <= 100.0 and summary["curv"] > 0.0
    assert _retarget(files, tmp_path / "m2.bvh", "--metrics", "--frames", ":8") == 0
    assert "Pen " in capsys.readouterr().out


def test_clip_of_a_glb_by_name_and_index(files, tmp_path, capsys) -> None:
    assert _retarget(files, tmp_path / "a.bvh", "--clip", "walk", motion="glb") == 0
    assert _retarget(files, tmp_path / "b.bvh", "--clip", "0", motion="glb") == 0
    capsys.readouterr()
    assert _retarget(files, tmp_path / "c.bvh", "--clip", "3", motion="glb") == ExitStatus.ERROR
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "animation index 3 out of range" in err
    assert _retarget(files, tmp_path / "d.bvh", "--clip", "run") == ExitStatus.ERROR
    assert "holds one clip (0); no clip 'run'" in capsys.readouterr().err


def test_folder_output_that_looks_like_a_file_is_refused(files, tmp_path, capsys) -> None:
    argv = ["retarget", str(files["clip"].parent), "--target", str(files["stout"])]
    assert main([*argv, "-o", str(tmp_path / "bandai.glb")]) == ExitStatus.ERROR
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "looks like a file" in err
    assert not (tmp_path / "bandai.glb").exists()
    assert main([*argv, "-o", str(tmp_path / "out"), "--metrics"]) == ExitStatus.ERROR
    assert "--metrics: for one motion file; a folder records --pen" in capsys.readouterr().err


def test_a_folder_takes_clip_frames_and_joint_map(files, tmp_path, capsys) -> None:
    """Each file of a batch is chosen as one file is (issue 15's gap, fixed in issue 18)."""
    clips = tmp_path / "clips"
    clips.mkdir()
    shutil.copy(files["glb"], clips)
    shutil.copy(files["clip"], clips)
    out = tmp_path / "out"
    argv = ["-q", "retarget", str(clips), "--target", str(files["stout"]), "-o", str(out),
            "--jobs", "1", "--clip", "walk", "--frames", "1:3"]  # fmt: skip
    assert main(argv) == ExitStatus.OK
    one = tmp_path / "one.bvh"
    assert _retarget(files, one, "--clip", "walk", "--frames", "1:3", motion="glb") == 0
    assert (out / "slim.bvh").read_bytes() == one.read_bytes()  # the same bytes as one file
    assert load_motion(out / "walk.bvh").num_frames == 2
    assert main([*argv[:-2], "--frames", "30:40", "--force"]) == ExitStatus.ERROR
    err = capsys.readouterr().err
    assert "walk.bvh: --frames '30:40': the clip has 35 frames" in err


def _inspect(path: Path, capsys, *extra: str) -> dict:
    assert main(["inspect", "--json", str(path), *extra]) == 0
    return json.loads(capsys.readouterr().out)


def test_inspect_lists_the_clip_and_mapping_of_bvh_and_glb(files, capsys) -> None:
    report = _inspect(files["clip"], capsys)
    assert report["clips"] == [
        {"index": 0, "name": "walk", "frames": 35, "fps": 20.0, "duration_s": 1.7}
    ]
    assert report["joint_map"] == "mixamo" and report["mapping"]["LeftArm"] == "LeftArm"
    assert report["bone_sum_height_cm"] == pytest.approx(make_humanoid(SLIM).height_cm)
    report = _inspect(files["glb"], capsys)
    assert report["kind"] == "character" and report["clips"][0]["name"] == "walk"
    slim = make_humanoid(SLIM)
    assert report["mesh_height_cm"] == pytest.approx(
        float(np.ptp(slim.rest_vertices_cm[:, 1])), 1e-5
    )
    assert report["bone_sum_height_cm"] == pytest.approx(slim.height_cm, 1e-5)


def test_inspect_folder(files, capsys) -> None:
    assert main(["inspect", str(files["clip"].parent)]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert [line.split(":")[0] for line in lines] == ["slim.glb", "stout.npz", "walk.bvh"]
    assert "walk.bvh: motion, 22 joints (mixamo), 35 frames at 20 fps, h " in lines[2]


def test_real_multi_clip_files(shared_data: Path, tmp_path: Path, capsys) -> None:
    xbot = shared_data / "gltf" / "Xbot.glb"
    report = _inspect(xbot, capsys, "--clip", "walk")
    assert [c["name"] for c in report["clips"]] == [
        "agree", "headShake", "idle", "run", "sad_pose", "sneak_pose", "walk"
    ]  # fmt: skip
    assert report["clip"] == "walk" and report["frames"] == 30
    assert report["source_joints"] == 67 and "LeftHandIndex1" in report["unmapped"]
    # Standing height against Decision 2's h: different numbers, both labelled.
    assert report["mesh_height_cm"] > 170.0 and report["bone_sum_height_cm"] < 165.0
    samba = _inspect(shared_data / "fbx" / "samba_dancing.fbx", capsys, "--clip", "mixamo.com")
    assert [c["frames"] for c in samba["clips"]] == [30, 547] and samba["frames"] == 547
    cmu = _inspect(shared_data / "mocap" / "cmu" / "02_01.bvh", capsys)
    assert cmu["clips"][0]["frames"] == 344 and cmu["frames"] == 343
    assert cmu["dropped_frames"][0]["frame"] == 0
    kaya = load_character(shared_data / "mixamo" / "characters" / "Kaya.npz")
    out = tmp_path / "walk.bvh"
    argv = ["retarget", str(xbot), "--clip", "walk", "--frames", "10:", "--target"]
    assert main([*argv, str(shared_data / "mixamo/characters/Kaya.npz"), "-o", str(out)]) == 0
    assert load_motion(out).num_frames == 20 and kaya.name == "Kaya"
