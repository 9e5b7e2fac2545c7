"""Issue 34's messages: one line each, naming the fix (not found, units, roles, did you mean)."""

from __future__ import annotations

import pytest

from star_retarget.cli import _COMMANDS, ExitStatus, build_parser, main
from star_retarget.cli.parser import did_you_mean
from star_retarget.data.humanoid import SLIM, STOUT, make_humanoid

from ..retarget._files import write_clip, write_npz


@pytest.fixture(scope="module")
def files(tmp_path_factory) -> dict:
    root = tmp_path_factory.mktemp("messages")
    return {
        "clip": write_clip(SLIM, root / "walk.bvh"),  # 35 frames at 20 fps: 1.70 s
        "stout": write_npz(make_humanoid(STOUT), root / "stout.npz"),
    }


def _one_error_line(capsys) -> str:
    err = capsys.readouterr().err
    assert err.count("\n") == 1, err
    return err.strip()


def _usage_error(capsys, argv: list[str]) -> str:
    with pytest.raises(SystemExit) as exit_info:
        main(argv)
    assert exit_info.value.code == ExitStatus.USAGE
    return _one_error_line(capsys)


@pytest.mark.parametrize("command", ["inspect", "retarget"])
def test_a_missing_path_is_not_found(files, tmp_path, capsys, command) -> None:
    missing = tmp_path / "nosuchdir"
    argv = [command, f"{missing}/"]
    if command == "retarget":
        argv += ["--target", str(files["stout"]), "-o", str(tmp_path / "out/")]
    assert main(argv) == ExitStatus.ERROR
    assert _one_error_line(capsys) == f"star: error: {missing}: not found"


def test_a_missing_target_is_not_found(files, tmp_path, capsys) -> None:
    argv = ["retarget", str(files["clip"]), "--target", str(tmp_path / "no.glb")]
    assert main([*argv, "-o", str(tmp_path / "o.bvh")]) == ExitStatus.ERROR
    assert _one_error_line(capsys).endswith("no.glb: not found")


def test_frames_in_seconds_are_answered_in_seconds(files, tmp_path, capsys) -> None:
    argv = ["retarget", str(files["clip"]), "--target", str(files["stout"])]
    assert main([*argv, "-o", str(tmp_path / "o.bvh"), "--frames", "1s:3s"]) == 1
    line = _one_error_line(capsys)
    assert "--frames '1s:3s': the clip is 1.70 s long (35 frames at 20 fps)" in line
    assert line.endswith("give a range within 0s:1.70s")
    assert main([*argv, "-o", str(tmp_path / "o.bvh"), "--frames", "30:40"]) == 1
    assert _one_error_line(capsys).endswith("the clip has 35 frames; give a range within 0:35")


def test_a_motion_as_the_target_says_which_goes_where(files, tmp_path, capsys) -> None:
    argv = ["retarget", str(files["clip"]), "--target", str(files["clip"])]
    assert main([*argv, "-o", str(tmp_path / "o.bvh")]) == ExitStatus.ERROR
    line = _one_error_line(capsys)
    assert f"{files['clip']}: a motion file; --target takes a character (" in line
    assert line.endswith("the motion goes first: star retarget MOTION --target CHARACTER -o OUT")


def test_a_character_as_the_motion_says_which_goes_where(files, tmp_path, capsys) -> None:
    argv = ["retarget", str(files["stout"]), "--target", str(files["stout"])]
    assert main([*argv, "-o", str(tmp_path / "o.bvh")]) == ExitStatus.ERROR
    line = _one_error_line(capsys)
    assert f"{files['stout']}: a character file, not a motion; the motion goes first" in line
    assert not (tmp_path / "o.bvh").exists()


def test_a_motion_as_the_source_names_source(files, tmp_path, capsys) -> None:
    argv = ["retarget", str(files["clip"]), "--target", str(files["stout"])]
    argv += ["--source", str(files["clip"]), "-o", str(tmp_path / "o.bvh")]
    assert main(argv) == ExitStatus.ERROR
    assert "a motion file; --source takes a character" in _one_error_line(capsys)


def test_a_mistyped_method_gets_did_you_mean(files, capsys) -> None:
    line = _usage_error(
        capsys, ["retarget", str(files["clip"]), "--target", "t.npz", "-o", "o.bvh", "--method",
                 "stra"],
    )  # fmt: skip
    assert line.startswith("star retarget: error: argument --method: 'stra': did you mean 'star'?")
    assert "(choose from copy, optimize, star, star_optimize)" in line


def test_a_mistyped_flag_and_command_get_did_you_mean(files, capsys) -> None:
    argv = ["retarget", str(files["clip"]), "--target", "t.npz", "-o", "o.bvh", "--metircs"]
    line = _usage_error(capsys, argv)
    assert line.startswith("star retarget: error: unrecognized argument '--metircs':")
    assert "did you mean '--metrics'?" in line
    line = _usage_error(capsys, ["retrget"])
    assert "'retrget': did you mean 'retarget'?" in line and "usage:" not in line


def test_a_missing_argument_is_one_line(capsys) -> None:
    line = _usage_error(capsys, ["retarget", "x.bvh"])
    assert "the following arguments are required: --target, -o/--output" in line
    assert line.endswith("(star retarget --help lists every option)")


def test_did_you_mean_is_empty_without_a_close_word() -> None:
    assert did_you_mean("zzzz", ["copy", "star"]) == ""
    assert did_you_mean("optimse", ["copy", "optimize", "star_optimize"]).startswith(
        " did you mean 'optimize'"
    )


@pytest.mark.parametrize("command", sorted(_COMMANDS))
def test_every_help_text_is_plain_text(command) -> None:
    parser = build_parser(command)
    subparsers = next(a for a in parser._actions if a.dest == "command")
    text = subparsers.choices[command].format_help()
    assert "``" not in text
    assert command in text  # the help is there at all


def test_render_says_which_goes_where_too(files, tmp_path, capsys) -> None:
    argv = ["render", str(tmp_path / "o.png"), "--motion", str(files["stout"])]
    assert main([*argv, "--source", str(files["stout"]), "--target", str(files["stout"])]) == 1
    line = _one_error_line(capsys)
    assert "a character file, not a motion; the motion goes after --motion" in line


def test_other_packages_info_lines_stay_out_of_stderr(files, monkeypatch, capsys) -> None:
    import logging

    from star_retarget.cli import inspect_cmd

    real = inspect_cmd.run

    def noisy(args):
        logging.getLogger("matplotlib.font_manager").info("generated new fontManager")
        logging.getLogger("star_retarget.cli").info("ours")
        return real(args)

    monkeypatch.setattr(inspect_cmd, "run", noisy)
    root = logging.getLogger()
    monkeypatch.setattr(root, "handlers", [])  # main's basicConfig runs anew
    monkeypatch.setattr(root, "level", root.level)
    assert main(["inspect", str(files["clip"]), "--json"]) == 0
    err = capsys.readouterr().err
    assert "ours" in err and "fontManager" not in err
