"""Plurals in what the commands print (issue 34: "(1 pairs)", "(1 frames")."""

from __future__ import annotations

from star_retarget.cli import main
from star_retarget.cli.text import count
from star_retarget.data.humanoid import SLIM, STOUT, make_humanoid

from ..retarget._files import write_clip, write_npz


def test_count_is_plural_unless_one() -> None:
    assert [count(n, "frame") for n in (0, 1, 2)] == ["0 frames", "1 frame", "2 frames"]


def test_a_one_frame_clip_is_one_frame(tmp_path, capsys) -> None:
    clip = write_clip(SLIM, tmp_path / "walk.bvh")
    target = write_npz(make_humanoid(STOUT), tmp_path / "stout.npz")
    argv = ["retarget", str(clip), "--target", str(target), "-o", str(tmp_path / "o.bvh")]
    assert main([*argv, "--frames", "0:1"]) == 0
    assert capsys.readouterr().out.startswith("walk: 1 frame at 20 fps (0.00 s) -> Stout")
