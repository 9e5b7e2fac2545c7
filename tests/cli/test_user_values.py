"""Issue 35, Deliver 2: --frames from the end and --metrics on 1-2 frames, each clean."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from star_retarget.cli import ExitStatus, _attach_dash_values, main
from star_retarget.errors import StarError
from star_retarget.retarget.selection import frame_range

CLIP = "mixamo/motions/r2et_demo/Ortiz/Angry.bvh.gz"  # 1151 frames at 60 fps
TARGET = "mixamo/characters/Castle_Guard.npz"


def _one_line(capsys: pytest.CaptureFixture[str], cause: str) -> None:
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("star: error: ") and cause in err, err


def test_frame_ranges_from_the_end() -> None:
    assert frame_range("-5:", 100, 30.0) == (95, 100)
    assert frame_range("-5:-1", 100, 30.0) == (95, 99)
    assert frame_range(":-10", 100, 30.0) == (0, 90)
    assert frame_range("-1s:", 100, 30.0) == (70, 100)
    assert frame_range("-0:", 100, 30.0) == (0, 100)  # as a slice: -0 is 0
    for bad, cause in (("-101:", "counting back to -100"), ("-5:10", r"no frames in \[95, 10\)")):
        with pytest.raises(StarError, match=cause):
            frame_range(bad, 100, 30.0)


def test_a_dash_value_is_attached_to_its_option() -> None:
    assert _attach_dash_values(["retarget", "x", "--frames", "-5:10", "-o", "y"]) == [
        "retarget", "x", "--frames=-5:10", "-o", "y",
    ]  # fmt: skip
    assert _attach_dash_values(["--frames", "-1s:"]) == ["--frames=-1s:"]
    kept = ["--frames", "--help"], ["--frames"], ["--", "--frames", "-5:"], ["--frames", "0:5"]
    for argv in kept:
        assert _attach_dash_values(list(argv)) == list(argv)


@pytest.mark.parametrize(
    ("spelling", "num_frames"),
    [(["--frames=-5:"], 5), (["--frames", "-5:"], 5), (["--frames", "-0.1s:"], 6)],  # 59.9988 fps
)
def test_negative_frames_through_the_cli(
    shared_data: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str], spelling, num_frames
) -> None:
    argv = ["retarget", str(shared_data / CLIP), "--target", str(shared_data / TARGET), "--json"]
    assert main([*argv, *spelling, "-o", str(tmp_path / "out.bvh")]) == ExitStatus.OK
    assert json.loads(capsys.readouterr().out)["frames"] == num_frames


def test_frames_past_the_start_is_one_line(
    shared_data: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    argv = ["retarget", str(shared_data / CLIP), "--target", str(shared_data / TARGET)]
    assert main([*argv, "--frames", "-5:10", "-o", str(tmp_path / "o.bvh")]) == ExitStatus.ERROR
    _one_line(capsys, "no frames in [1146, 10)")
    assert not (tmp_path / "o.bvh").exists()


@pytest.mark.parametrize("num_frames", [1, 2])
def test_metrics_of_one_or_two_frames(
    shared_data: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str], num_frames: int
) -> None:
    argv = ["retarget", str(shared_data / CLIP), "--target", str(shared_data / TARGET)]
    argv += [f"--frames=0:{num_frames}", "--metrics", "-o", str(tmp_path / "o.bvh")]
    argv += ["--method", "copy"]
    assert main([*argv, "--json"]) == ExitStatus.OK
    summary = json.loads(capsys.readouterr().out)
    assert summary["frames"] == num_frames
    assert summary["curv"] is None and summary["copy_curv"] is None  # needs 3 frames
    assert summary["pen_pct"] >= 0 and summary["copy_pen_pct"] == summary["pen_pct"]
    assert main(argv) == ExitStatus.OK
    assert "Curv - (under 3 frames)" in capsys.readouterr().out


def test_view_of_a_clip_too_long_for_memory_is_one_line(
    shared_data: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch
) -> None:
    from star_retarget.render import scene

    monkeypatch.setattr(scene, "PANEL_BUDGET_BYTES", 4 << 20)  # 12 frames of Ortiz
    mixamo = shared_data / "mixamo"
    argv = ["view", "--motion", str(shared_data / CLIP), "--source",
            str(mixamo / "characters/Ortiz.npz"), "--target", str(shared_data / TARGET),
            "-o", str(tmp_path / "page"), "--no-serve"]  # fmt: skip
    assert main(argv) == ExitStatus.ERROR
    _one_line(
        capsys,
        "1,151 frames of 'Ortiz' (24,798 vertices) need 0.4 GiB per panel; at most 12 frames"
        " fit in 4 MiB: choose a part with --frames",
    )
    assert not (tmp_path / "page").exists()
    assert main(["-q", *argv, "--frames", "-5:"]) == ExitStatus.OK
    scene_json = json.loads((tmp_path / "page" / "scene.json").read_text())
    assert scene_json["num_frames"] == 5
