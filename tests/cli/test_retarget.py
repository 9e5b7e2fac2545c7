"""``star retarget``: one clip to BVH + GLB, a folder, bad input, atomic outputs, real data."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest
import torch

import star_retarget.io as star_io
from star_retarget.cli import ExitStatus, main
from star_retarget.core import Motion, Skeleton
from star_retarget.data.humanoid import SLIM, STOUT
from star_retarget.geometry.posing import motion_fk
from star_retarget.io import MARKER_NAME, gltf, gltf_write, load_motion, save_motion
from star_retarget.io._stream import open_binary
from star_retarget.rig import to_canonical

from ..retarget._files import write_clip


def _positions(motion: Motion) -> torch.Tensor:
    return motion_fk(motion)[1]


def _glb_positions(path: Path) -> torch.Tensor:
    return _positions(to_canonical(gltf.read_motion(open_binary(path), path), path))


def assert_glb_matches_bvh(glb: Path, bvh: Path) -> None:
    """World joint positions of the GLB read back equal the BVH's to 1e-3 cm."""
    from_glb, from_bvh = _glb_positions(glb), _positions(load_motion(bvh))
    assert from_glb.shape == from_bvh.shape
    # glTF keeps float32 metres (~1e-5 cm here); BVH 6 decimals of cm and degrees.
    torch.testing.assert_close(from_glb, from_bvh, atol=1e-3, rtol=0)


@pytest.fixture(scope="module")
def files(humanoid_files: dict[str, Path]) -> dict[str, Path]:
    return humanoid_files


def test_one_clip_to_bvh_and_glb(files, tmp_path, capsys) -> None:
    out_bvh, out_glb = tmp_path / "out" / "walk.bvh", tmp_path / "out" / "walk.glb"
    argv = ["retarget", str(files["clip"]), "--source", str(files["slim"])]
    argv += ["--target", str(files["stout"]), "-o", str(out_bvh), "-o", str(out_glb)]
    assert main([*argv, "--method", "copy"]) == ExitStatus.OK
    lines = capsys.readouterr().out.splitlines()
    assert len(lines) == 1 and lines[0].startswith("walk: 35 frames at 20 fps (1.70 s) -> Stout")
    assert lines[0].endswith(f"; wrote {out_bvh}, {out_glb}")
    assert " by copy in " in lines[0] and ", root legs; " in lines[0]
    # The summary gives the feet against the source's contacts.
    assert re.search(r"; foot skate \d+\.\d cm/s, floor penetration \d+\.\d cm mean", lines[0])
    assert_glb_matches_bvh(out_glb, out_bvh)
    # Copy does not use the source mesh: without --source the result is the same.
    out2 = tmp_path / "meshless.bvh"
    assert (
        main(["retarget", str(files["clip"]), "--target", str(files["stout"]), "-o", str(out2),
              "--method", "copy"])
        == 0
    )  # fmt: skip
    assert out2.read_bytes() == out_bvh.read_bytes()


def test_unknown_rig_lists_the_joints_it_could_not_map(files, tmp_path, capsys) -> None:
    clip = load_motion(files["clip"])
    renamed = {"LeftHand": "LeftPaw", "RightHand": "RightPaw", "Spine2": "Chest"}
    names = tuple(renamed.get(n, n) for n in clip.skeleton.joint_names)
    rig = Skeleton(names, clip.skeleton.parents, clip.skeleton.offsets_cm)
    bad = tmp_path / "paws.bvh"
    save_motion(Motion(rig, clip.rotations, clip.root_positions_cm, clip.fps), bad)
    out = tmp_path / "out.bvh"
    code = main(["retarget", str(bad), "--target", str(files["stout"]), "-o", str(out)])
    assert code == ExitStatus.ERROR
    err = capsys.readouterr().err
    assert err.startswith(f"star: error: {bad}: ") and err.count("\n") == 1
    # Spine2 is found from the tree (the chest above both arms); the hands are not.
    assert "canonical joints missing: LeftHand, RightHand (closest joint map: mixamo" in err
    assert not out.exists()


def _interrupt_midway(motion, stream, **kwargs) -> None:
    stream.write(b"HIERARCHY\nROOT Hips\n")  # half a file, then Ctrl-C
    raise KeyboardInterrupt


@pytest.mark.parametrize("suffix", ["bvh", "glb"])
def test_ctrl_c_while_writing_leaves_no_file(files, tmp_path, monkeypatch, capsys, suffix):
    if suffix == "bvh":
        monkeypatch.setitem(star_io._MOTION_WRITERS, ".bvh", _interrupt_midway)
    else:
        monkeypatch.setattr(gltf_write, "write", lambda c, m, s: _interrupt_midway(m, s))
    out_dir = tmp_path / "out"
    out_dir.mkdir()
    out = out_dir / f"walk.{suffix}"
    code = main(["retarget", str(files["clip"]), "--target", str(files["stout"]), "-o", str(out)])
    assert code == ExitStatus.INTERRUPTED
    assert "interrupted" in capsys.readouterr().err
    assert list(out_dir.iterdir()) == []  # no file, no temporary file


def test_a_folder_with_a_progress_bar_and_a_bad_file(files, tmp_path, capsys) -> None:
    clips = tmp_path / "clips"
    clips.mkdir()
    write_clip(SLIM, clips / "one.bvh")
    write_clip(STOUT, clips / "two.bvh")
    out = tmp_path / "out"
    argv = ["retarget", str(clips), "--target", str(files["stout"]), "-o", str(out), "--jobs", "1"]
    assert main([*argv, "--format", "bvh", "--format", "glb"]) == ExitStatus.OK
    assert sorted(p.name for p in out.iterdir()) == [
        MARKER_NAME, "manifest.jsonl", "one.bvh", "one.glb", "summary.csv", "two.bvh", "two.glb",
    ]  # fmt: skip
    lines = capsys.readouterr().out.splitlines()
    assert lines[0] == f"retargeted 2 of 2 clips onto Stout into {out}"
    assert lines[1].startswith("  2 done, 0 skipped (done before), 0 failed; 70 frames in ")
    assert lines[1].endswith(" clips/s, local, 1 jobs)")
    assert_glb_matches_bvh(out / "two.glb", out / "two.bvh")
    (clips / "three.bvh").write_text("HIERARCHY\n")
    assert main(argv) == ExitStatus.ERROR  # the BVH outputs are done: only three.bvh is tried
    captured = capsys.readouterr()
    assert f"star: skipped {clips / 'three.bvh'}: " in captured.err
    lines = captured.out.splitlines()
    assert lines[0] == f"retargeted 2 of 3 clips onto Stout into {out}"
    assert lines[1].startswith("  0 done, 2 skipped (done before), 1 failed; 0 frames in ")


def test_a_library_onto_two_targets_with_pen(files, tmp_path, capsys) -> None:
    clips = tmp_path / "clips"
    (clips / "sub").mkdir(parents=True)
    write_clip(SLIM, clips / "sub" / "one.bvh")
    out = tmp_path / "out"
    argv = ["retarget", str(clips), "--target", str(files["stout"]), "--target",
            str(files["slim"]), "-o", str(out), "--jobs", "1", "--pen",
            "--frames", "5:25"]  # fmt: skip
    assert main(argv) == ExitStatus.OK
    lines = capsys.readouterr().out.splitlines()
    assert lines[0] == f"retargeted 2 of 2 clips onto Stout, Slim into {out}"
    assert lines[1].startswith("  2 done, 0 skipped (done before), 0 failed; 40 frames in ")
    assert lines[2] == "  worst Pen after retargeting (of 2):"
    worst = r" +\d+\.\d\d %  sub/one\.bvh -> (Stout|Slim) \(Copy \d+\.\d\d %\)"
    assert re.fullmatch(worst, lines[3])
    assert load_motion(out / "Slim" / "sub" / "one.bvh").num_frames == 20
    assert (out / "Stout" / "sub" / "one.bvh").is_file()


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (["--format", "glb"], "--format is for a folder of motions"),
        (["--method", "star", "--checkpoint", "model.pt"], "model.pt: checkpoint not found"),
        (["--option", "lambda_lp"], "--option: expected KEY=VALUE, got 'lambda_lp'"),
        (["--method", "copy", "--option", "lambda_lp=30"], "method 'copy' takes no options"),
        (["--option", "lambda_lp=30"], "--option: unknown key 'lambda_lp'"),  # star, the default
        (["--method", "optimize", "--option", "step=3"], "did you mean 'steps'?"),
        (["--jobs", "2"], "--jobs: for a folder of motions"),
        (["--pen", "--force"], "--force, --pen: for a folder of motions"),
        (["--executor", "ray"], "--executor: for a folder of motions"),
        (["--target", "other.npz"], "several --target need a folder of motions"),
    ],
)
def test_bad_calls(files, tmp_path, capsys, extra, message) -> None:
    out = tmp_path / "out.bvh"
    argv = ["retarget", str(files["clip"]), "--target", str(files["stout"]), "-o", str(out)]
    assert main(argv + extra) == ExitStatus.ERROR
    err = capsys.readouterr().err
    assert err.startswith("star: error: ") and message in err and err.count("\n") == 1
    assert not out.exists()


def test_bad_outputs(files, tmp_path, capsys) -> None:
    argv = ["retarget", str(files["clip"]), "--target", str(files["stout"])]
    assert main([*argv, "-o", str(tmp_path / "out.fbx")]) == ExitStatus.ERROR
    assert "unsupported output type; name a file ending in .bvh, .bvh.gz, .glb" in (
        capsys.readouterr().err
    )
    argv = ["retarget", str(files["clip"].parent), "--target", str(files["stout"])]
    assert main([*argv, "-o", str(tmp_path / "a"), "-o", str(tmp_path / "b")]) == ExitStatus.ERROR
    assert "exactly one -o OUTDIR" in capsys.readouterr().err
    with pytest.raises(SystemExit) as exit_info:
        main(["retarget", str(files["clip"]), "--target", "t.npz", "-o", "o.bvh", "--method", "x"])
    assert exit_info.value.code == ExitStatus.USAGE
    assert (
        main(["retarget", str(files["clip"]), "--target", str(tmp_path / "no.npz"), "-o", "o.bvh"])
        == 1
    )
    assert "no.npz" in capsys.readouterr().err


def _ground_truth_pairs(shared_data: Path) -> list[str]:
    demo = shared_data / "mixamo" / "motions" / "r2et_demo"
    mousey = {p.name for p in (demo / "Mousey").glob("*.bvh.gz")}
    return sorted(p.name for p in (demo / "Ortiz").glob("*.bvh.gz") if p.name in mousey)


def _retarget_pair(shared_data: Path, name: str, out: Path) -> tuple[Path, Path]:
    characters = shared_data / "mixamo" / "characters"
    clip = shared_data / "mixamo" / "motions" / "r2et_demo" / "Mousey" / name
    stem = name.removesuffix(".bvh.gz")
    bvh, glb = out / f"{stem}.bvh", out / f"{stem}.glb"
    argv = ["retarget", str(clip), "--source", str(characters / "Mousey.npz")]
    argv += ["--target", str(characters / "Ortiz.npz"), "-o", str(bvh), "-o", str(glb)]
    assert main([*argv, "--method", "copy"]) == ExitStatus.OK
    return bvh, glb


def test_mousey_to_ortiz_one_pair(shared_data, tmp_path) -> None:
    bvh, glb = _retarget_pair(shared_data, "Angry.bvh.gz", tmp_path)
    assert_glb_matches_bvh(glb, bvh)
    # Copy: the Ortiz clip turns its joints exactly as Mousey's does (up to the quaternion
    # sign of the BVH Euler round trip; 6 decimals of degrees are ~2e-8 rad).
    source = load_motion(shared_data / "mixamo/motions/r2et_demo/Mousey/Angry.bvh.gz")
    dot = np.abs((load_motion(bvh).rotations * source.rotations).sum(axis=-1))
    assert dot.min() > 1 - 1e-12


@pytest.mark.slow
def test_every_mousey_to_ortiz_pair(shared_data, tmp_path) -> None:
    names = _ground_truth_pairs(shared_data)
    assert len(names) == 9
    for name in names:
        bvh, glb = _retarget_pair(shared_data, name, tmp_path)
        assert_glb_matches_bvh(glb, bvh)


def test_root_and_feet_flags(files, tmp_path, capsys) -> None:
    out = tmp_path / "locked.bvh"
    argv = ["retarget", str(files["clip"]), "--target", str(files["stout"]), "-o", str(out)]
    assert main([*argv, "--root", "height", "--feet", "lock"]) == ExitStatus.OK
    line = capsys.readouterr().out
    assert ", root height, feet locked; foot skate " in line
    assert "floor penetration 0.0 cm mean / 0.0 cm max" in line
    with pytest.raises(SystemExit) as exit_info:
        main([*argv, "--root", "hips"])
    assert exit_info.value.code == ExitStatus.USAGE
