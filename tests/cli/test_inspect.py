"""``star inspect``: the JSON report, and one clean error line per kind of bad file."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from star_retarget import io
from star_retarget.cli import main
from star_retarget.data.humanoid import SLIM, make_humanoid
from star_retarget.errors import StarInputError

from ..io._bvh_samples import (
    MIXAMO_LIKE_RIG,
    ROOT_CHANNELS,
    bvh_text,
    canonical_bvh_text,
    without_joints,
)
from ..retarget._files import write_clip, write_npz

JSON_KEYS = {
    "kind", "source_joints", "canonical_joints_mapped", "missing_canonical", "frames", "fps",
    "file", "joint_names", "joint_map", "mapping", "added", "unmapped",
    "mapping_error", "bone_sum_height_cm", "mesh_height_cm", "clips", "clip", "dropped_frames",
    "vertices",
}  # fmt: skip
# The 22 canonical joints alone: 6 + 21 x 3 = 69 values a frame.
CANONICAL_RIG = without_joints(MIXAMO_LIKE_RIG, {"Pelvis", "Spine1_split", "HeadTop_End"})
CHANNELS = [ROOT_CHANNELS] + ["Xrotation Yrotation Zrotation"] * (len(CANONICAL_RIG) - 1)


def canonical_lines(num_frames: int = 3) -> list[str]:
    rng = np.random.default_rng(0)
    values = rng.uniform(-30.0, 30.0, (num_frames, 69))
    return bvh_text(CANONICAL_RIG, CHANNELS, values).splitlines()


def write_lines(tmp_path: Path, lines: list[str], name: str = "bad.bvh") -> Path:
    path = tmp_path / name
    path.write_text("\n".join(lines) + "\n")
    return path


def inspect_json(path: Path, capsys: pytest.CaptureFixture[str]) -> dict:
    assert main(["inspect", "--json", str(path)]) == 0
    out = capsys.readouterr().out
    report = json.loads(out)
    assert set(report) == JSON_KEYS
    return report


def assert_one_line_error(
    path: Path, cause: str, capsys: pytest.CaptureFixture[str], *extra: str
) -> None:
    assert main(["inspect", *extra, str(path)]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1, err
    assert err.startswith(f"star: error: {path}: "), err
    assert cause in err, err
    assert "Traceback" not in err


def frame_line(lines: list[str], frame: int) -> int:
    """0-based index of a frame's line."""
    return lines.index("MOTION") + 3 + frame


def test_truncated_motion_block(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    lines = canonical_lines(3)
    cut = lines[: frame_line(lines, 1)] + [lines[frame_line(lines, 1)][:40]]
    path = write_lines(tmp_path, cut)
    assert_one_line_error(
        path, "Frames: 3 but the file has 2 frame lines (file truncated?)", capsys
    )


def test_truncated_hierarchy(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = write_lines(tmp_path, canonical_lines()[:40])
    assert_one_line_error(path, "unexpected end of file in HIERARCHY", capsys)


def test_too_few_values_on_a_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    lines = canonical_lines(3)
    k = frame_line(lines, 1)
    lines[k] = lines[k].rsplit(" ", 1)[0]
    path = write_lines(tmp_path, lines)
    assert_one_line_error(path, f"line {k + 1}: expected 69 values, got 68", capsys)


def test_non_numeric_value(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    lines = canonical_lines(3)
    k = frame_line(lines, 2)
    lines[k] = lines[k].replace(" ", " abc ", 1).rsplit(" ", 1)[0]
    path = write_lines(tmp_path, lines)
    assert_one_line_error(path, f"line {k + 1} (frame 2): 'abc' is not a number", capsys)


def test_nan_value(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    lines = canonical_lines(3)
    k = frame_line(lines, 0)
    lines[k] = "nan " + lines[k].split(" ", 1)[1]
    path = write_lines(tmp_path, lines)
    assert_one_line_error(path, f"line {k + 1} (frame 0): non-finite value 'nan'", capsys)


def test_zero_frames(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    lines = canonical_lines(1)
    lines = lines[: lines.index("MOTION")] + ["MOTION", "Frames: 0", "Frame Time: 0.016667"]
    path = write_lines(tmp_path, lines)
    assert_one_line_error(path, "Frames: 0", capsys)


def test_unknown_channel(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    lines = [line.replace("Zrotation", "Wrotation", 1) for line in canonical_lines()]
    path = write_lines(tmp_path, lines)
    assert_one_line_error(path, "joint 'Hips': unknown channel 'Wrotation'", capsys)


def missing_joint_file(tmp_path: Path) -> Path:
    rig = without_joints(CANONICAL_RIG, {"LeftForeArm"})
    values = np.zeros((2, 3 + 3 * len(rig)))
    return write_lines(tmp_path, bvh_text(rig, CHANNELS[: len(rig)], values).splitlines())


def test_missing_joint_is_reported_not_fatal(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # Design: inspect is a diagnostic, so it reports missing joints and exits 0 (with or
    # without --json); --strict, and every loader that needs the mapping, fail instead.
    path = missing_joint_file(tmp_path)
    report = inspect_json(path, capsys)
    assert report["missing_canonical"] == ["LeftForeArm"]
    assert report["canonical_joints_mapped"] == 21
    assert report["source_joints"] == 21
    assert report["bone_sum_height_cm"] is None
    assert main(["inspect", str(path)]) == 0
    assert "LeftForeArm" in capsys.readouterr().out


def test_missing_joint_fails_where_the_mapping_is_needed(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = missing_joint_file(tmp_path)
    assert_one_line_error(path, "canonical joints missing: LeftForeArm", capsys, "--strict")
    with pytest.raises(StarInputError, match="canonical joints missing: LeftForeArm"):
        io.load_motion(path)


def test_unreadable_npz(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "broken.npz"
    path.write_bytes(b"this is not a zip archive")
    assert_one_line_error(path, "not a readable npz file", capsys)


def test_npz_missing_field(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "partial.npz"
    np.savez(path, rest_vertices=np.zeros((3, 3)), rest_faces=np.zeros((1, 3), dtype=np.int32))
    assert_one_line_error(path, "missing npz field 'skinning_weights', 'skeleton'", capsys)


def test_missing_file(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert_one_line_error(tmp_path / "nowhere.bvh", "not found", capsys)


def test_unsupported_suffix(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "notes.txt"
    path.write_text("hello")
    assert_one_line_error(path, "unsupported file type", capsys)


def test_synthetic_motion_report(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = write_lines(tmp_path, canonical_bvh_text(num_frames=5).splitlines(), "ok.bvh")
    report = inspect_json(path, capsys)
    assert report["kind"] == "motion"
    assert report["source_joints"] == len(MIXAMO_LIKE_RIG)
    assert report["canonical_joints_mapped"] == 22
    assert report["frames"] == 5
    assert report["fps"] == 1.0 / 0.016667
    assert report["vertices"] is None


def test_real_files(shared_data: Path, capsys: pytest.CaptureFixture[str]) -> None:
    mixamo = shared_data / "mixamo"
    report = inspect_json(mixamo / "motions/r2et_demo/Mousey/Angry.bvh.gz", capsys)
    assert report["frames"] == 1151
    # Decision 1 point 4: h = 0.768004 m.
    assert report["bone_sum_height_cm"] == pytest.approx(76.8004, abs=1e-4)
    report = inspect_json(mixamo / "motions/san/Goblin_m/Baseball Pitching.bvh.gz", capsys)
    assert report["canonical_joints_mapped"] == 22 and report["missing_canonical"] == []
    report = inspect_json(mixamo / "characters/AJ.npz", capsys)
    assert report["kind"] == "character"
    assert report["vertices"] > 0 and report["frames"] is None and report["fps"] is None
    assert report["source_joints"] == 22


@pytest.mark.slow
def test_every_shared_mixamo_file(shared_data: Path, capsys: pytest.CaptureFixture[str]) -> None:
    mixamo = shared_data / "mixamo"
    paths = sorted(
        [*mixamo.glob("motions/r2et_demo/*/*.bvh.gz"), *mixamo.glob("motions/san/*/*.bvh.gz")]
    ) + sorted(mixamo.glob("characters/*.npz"))
    assert len(paths) == 32 + 752 + 13  # data README says 751 SAN clips; 752 on disk
    for path in paths:
        report = inspect_json(path, capsys)
        assert report["canonical_joints_mapped"] == 22, path


def test_inspect_animation_only_fbx_exits_cleanly(shared_data: Path) -> None:
    """An FBX clip is tried as a character first; that failure must not crash the process later
    (ufbx wrappers outliving their scene segfaulted here, exit 139, before the reader was
    isolated in a child process). Run in a subprocess so a crash is an exit code, not a dead
    test run."""
    clip = shared_data / "mixamo" / "fbx" / "clips" / "Ortiz" / "Situp To Idle.fbx"
    done = subprocess.run(
        [sys.executable, "-m", "star_retarget", "inspect", str(clip), "--json"],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert done.returncode == 0, done.stderr
    assert '"canonical_joints_mapped": 22' in done.stdout


def test_contacts_of_a_walk(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = write_clip(SLIM, tmp_path / "walk.bvh")
    assert main(["inspect", "--json", "--contacts", str(path)]) == 0
    report = json.loads(capsys.readouterr().out)
    assert set(report) == JSON_KEYS | {"contacts", "self_contacts"}
    own = report["self_contacts"]
    assert own["body"] == "proxy" and own["threshold_cm"] == pytest.approx(
        0.02 * report["bone_sum_height_cm"]
    )
    assert "left_hand-head" not in own["pairs"]  # a walk and a clap never reach the head
    for pair in own["pairs"].values():
        assert 0.0 < pair["fraction"] <= 1.0 and pair["segments"]
    for foot in ("left", "right"):
        contact = report["contacts"][foot]
        labels = contact["labels"]
        assert len(labels) == report["frames"] and set(labels) <= {"0", "1"}
        # Segments are the runs of 1s, and the fraction their share of the frames.
        runs = [[a, b] for a, b in contact["segments"]]
        assert (
            "".join("1" if any(a <= t < b for a, b in runs) else "0" for t in range(len(labels)))
            == labels
        )
        assert contact["fraction"] == labels.count("1") / len(labels)
    # A walk: each foot is down for a while and up for a while.
    for foot in ("left", "right"):
        assert 0.0 < report["contacts"][foot]["fraction"] < 1.0
    assert main(["inspect", "--contacts", str(path)]) == 0
    assert "left foot contact" in capsys.readouterr().out


def test_contacts_of_a_character_is_one_error_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = write_npz(make_humanoid(SLIM), tmp_path / "slim.npz")
    assert_one_line_error(path, "a character file has no foot contacts", capsys, "--contacts")


@pytest.mark.parametrize("argv", [["--help"], ["inspect", "--help"]])
def test_help_does_not_import_torch(argv: list[str]) -> None:
    # torch takes seconds to import; `star --help` and `star inspect --help` do not need it.
    code = (
        "import sys\nfrom star_retarget.cli import main\n"
        f"try:\n    main({argv!r})\nexcept SystemExit:\n    pass\n"
        "sys.exit(3 if 'torch' in sys.modules else 0)"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert done.returncode == 0, "torch was imported"
    assert "usage: star" in done.stdout


def _no_constant(name: str) -> None:
    raise AssertionError(f"{name} in the JSON")


def test_folder_json_is_strict(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    # A report with a non-finite number (none of our readers lets one through) becomes that
    # file's error line in the folder's JSON, never a bare NaN.
    from star_retarget.cli import inspect_report

    write_clip(SLIM, tmp_path / "a.bvh")
    write_clip(SLIM, tmp_path / "b.bvh")
    real = inspect_report.inspect_file

    def inspect_file(path: Path, args: object) -> dict[str, object]:
        report = real(path, args)
        return {**report, "fps": float("nan")} if path.name == "b.bvh" else report

    monkeypatch.setattr(inspect_report, "inspect_file", inspect_file)
    assert main(["inspect", "--json", str(tmp_path)]) == 0
    files = json.loads(capsys.readouterr().out, parse_constant=_no_constant)["files"]
    assert "error" not in files[0]
    assert files[1]["file"].endswith("b.bvh") and "JSON" in files[1]["error"]


def test_the_two_heights_say_why_they_differ(tmp_path: Path, capsys) -> None:
    # Issue 34: "mesh height 133.5 cm" beside "h 76.80 cm" with no word on why.
    from star_retarget.data.humanoid import STOUT, make_humanoid

    from ..retarget._files import write_npz

    path = write_npz(make_humanoid(STOUT), tmp_path / "stout.npz")
    assert main(["inspect", str(path)]) == 0
    text = " ".join(capsys.readouterr().out.split())
    assert "cm: the standing height, floor to the top of the bind-pose mesh" in text
    assert "cm: Decision 2's bone-length sum" in text and "not a standing height" in text
    assert main(["inspect", str(tmp_path)]) == 0  # a folder's line names h's kind too
    line = capsys.readouterr().out
    assert "cm tall, h " in line and " cm (bone-length sum)" in line


def test_an_inserted_joint_is_listed_as_added(shared_data: Path, capsys) -> None:
    # Issue 34: Bandai's Spine=(inserted) beside "added joints -".
    path = shared_data / "mocap" / "bandai" / "dataset-1_walk_normal_001.bvh"
    assert main(["inspect", "--json", str(path)]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["mapping"]["Spine"] == "(inserted)"
    assert report["added"] == {
        "Spine": "inserted at 0.5 of the bone from Hips, by the bandai convention"
    }
