"""``star demo`` on a fresh checkout: no ../shared, nothing read from it, files and table out."""

from __future__ import annotations

import subprocess
import sys
import textwrap

import pytest

from star_retarget.cli import ExitStatus, main

from ..conftest import SHARED_DATA

# Run in a child process from an empty folder, with an audit hook that fails any attempt
# to open or list a path inside the shared data folder (whether or not it exists here).
_CHILD = textwrap.dedent(
    """
    import os, sys
    shared = os.path.realpath(sys.argv[1])
    def guard(event, args):
        if event in ("open", "os.listdir", "os.scandir") and args and isinstance(
            args[0], (str, bytes, os.PathLike)
        ):
            path = os.path.realpath(os.fsdecode(args[0]))
            if path == shared or path.startswith(shared + os.sep):
                raise RuntimeError(f"star demo touched {path}")
    sys.addaudithook(guard)
    from star_retarget.cli import main
    sys.exit(main(["demo", "--fps", "15"]))
    """
)


def test_demo_runs_without_shared_data(tmp_path) -> None:
    child = subprocess.run(
        [sys.executable, "-c", _CHILD, str(SHARED_DATA.parent)],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert child.returncode == 0, child.stderr
    out = child.stdout.splitlines()
    assert out[0].startswith("Slim (h 158.5 cm, ") and "-> Stout (h 106.3 cm, " in out[0]
    assert out[1].split() == ["Pen", "%", "Curv", "MSE_lc"]
    assert [line.split()[0] for line in out[2:4]] == ["source", "copy"]
    assert out[4:] == [
        f"wrote {p}"
        for p in (
            "star-demo/Slim_walk_and_clap.bvh",
            "star-demo/Slim_walk_and_clap.glb",
            "star-demo/Stout_walk_and_clap_copy.bvh",
            "star-demo/Stout_walk_and_clap_copy.glb",
        )
    ]
    written = sorted(p.name for p in (tmp_path / "star-demo").iterdir())
    assert written == sorted(line.rsplit("/", 1)[1] for line in out[4:])


def test_demo_refuses_an_unknown_method(tmp_path) -> None:
    with pytest.raises(SystemExit) as exit_info:
        main(["demo", "-o", str(tmp_path / "out"), "--method", "magic"])
    assert exit_info.value.code == ExitStatus.USAGE
    assert not (tmp_path / "out").exists()
