"""Issue 35: render sizes and rates bounded, and the documented
``star render ... --method optimize --option lambda_lp=30`` works."""

from __future__ import annotations

from pathlib import Path

import pytest

from star_retarget.cli import ExitStatus, main
from star_retarget.data.humanoid import SLIM, STOUT, make_humanoid

from ..retarget._files import write_clip, write_npz


@pytest.fixture(scope="module")
def small(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    root = tmp_path_factory.mktemp("values")
    return {
        "clip": write_clip(SLIM, root / "walk.bvh"),
        "slim": write_npz(make_humanoid(SLIM), root / "slim.npz"),
        "stout": write_npz(make_humanoid(STOUT), root / "stout.npz"),
    }


def _render(small: dict[str, Path], out: Path, *extra: str) -> list[str]:
    return ["-q", "render", str(out), "--motion", str(small["clip"]), "--source",
            str(small["slim"]), "--target", str(small["stout"]), *extra]  # fmt: skip


@pytest.mark.parametrize(
    ("extra", "cause"),
    [
        (["--size", "20000x20000"], "each side must be from 16 to 4096 pixels"),
        (["--size", "8x8"], "each side must be from 16 to 4096 pixels"),
        (["--fps", "nan"], "--fps nan: expected a frame rate from 0.1 to 240"),
        (["--fps", "inf"], "--fps inf: expected a frame rate"),
        (["--fps", "1e-300"], "--fps 1e-300: expected a frame rate"),
        (["--fps", "1e300"], "--fps 1e+300: expected a frame rate"),
        (["--fps", "0"], "--fps 0: expected a frame rate"),
    ],
    ids=["huge", "tiny", "nan", "inf", "fps_tiny", "fps_huge", "fps_zero"],
)
def test_render_sizes_and_rates_are_bounded(
    small: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str], extra, cause
) -> None:
    out = tmp_path / "out.mp4"
    assert main(_render(small, out, *extra)) == ExitStatus.ERROR
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("star: error: ") and cause in err, err
    assert list(tmp_path.iterdir()) == []


def test_the_documented_optimize_option_renders(
    gl: None, small: dict[str, Path], tmp_path: Path
) -> None:
    out = tmp_path / "still.png"
    argv = _render(small, out, "--method", "optimize", "--option", "lambda_lp=30")
    assert main([*argv, "--option", "steps=2", "--frames", "0"]) == ExitStatus.OK
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
