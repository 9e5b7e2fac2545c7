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
    sys.exit(main(["demo", *sys.argv[2:]]))
    """
)


def _run_demo_in(folder, *argv: str) -> tuple[list[str], list[str]]:
    """stdout and stderr lines of ``star demo ARGV`` run from ``folder``, guarded against
    ../shared (stderr is a pipe: the progress is a line per stage)."""
    child = subprocess.run(
        [sys.executable, "-c", _CHILD, str(SHARED_DATA.parent), *argv],
        cwd=folder,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert child.returncode == 0, child.stderr
    return child.stdout.splitlines(), child.stderr.splitlines()


def _check_output(out: list[str], err: list[str], folder, methods: tuple[str, ...]) -> None:
    assert out[0].startswith("Slim (h 158.5 cm, ") and "-> Stout (h 106.3 cm, " in out[0]
    assert out[1].split() == ["Pen", "%", "Curv", "MSE_lc"]
    rows = [line.split() for line in out[2 : 3 + len(methods)]]
    assert [row[0] for row in rows] == ["source", *methods]
    assert [row[3] == "-" for row in rows] == [True, True] + [False] * (len(methods) - 1)
    files = ["star-demo/Slim.glb", "star-demo/Stout.glb", "star-demo/walk.bvh.gz"]
    files += ["star-demo/Slim_walk_and_clap.bvh", "star-demo/Slim_walk_and_clap.glb"]
    for method in methods:
        files += [f"star-demo/Stout_walk_and_clap_{method}.{s}" for s in ("bvh", "glb")]
    files.append("star-demo/compare.png")
    legend = out[3 + len(methods) : 6 + len(methods)]
    assert [line.split()[0] for line in legend] == ["Pen", "Curv", "MSE_lc"]
    assert all("lower is" in line or "0 = Copy" in line for line in legend)  # which way
    assert out[6 + len(methods) : -1] == [f"wrote {p}" for p in files]
    assert out[-1].startswith("try: star retarget star-demo/walk.bvh.gz --target")
    written = sorted(p.name for p in (folder / "star-demo").iterdir())
    assert written == sorted(p.rsplit("/", 1)[1] for p in files)
    # Piped, the progress is one line per stage as it starts, numbered, with the time.
    stages = [line for line in err if line.startswith("star demo: [")]
    assert len(stages) == 4 + len(methods) + 1
    assert [line.split("]")[0] for line in stages] == [
        f"star demo: [{k}/{len(stages)}" for k in range(1, len(stages) + 1)
    ]
    assert stages[-1].startswith(f"star demo: [{len(stages)}/{len(stages)}] drawing compare.png")


def test_demo_runs_without_shared_data(tmp_path) -> None:
    # Copy only at 15 fps keeps this under 10 s; the full default run is the slow test.
    out, err = _run_demo_in(tmp_path, "--fps", "15", "--method", "copy")
    _check_output(out, err, tmp_path, ("copy",))


@pytest.mark.slow
def test_the_default_demo_runs_without_shared_data(tmp_path) -> None:
    out, err = _run_demo_in(tmp_path)
    _check_output(out, err, tmp_path, ("copy", "star"))
    pen = {line.split()[0]: float(line.split()[1]) for line in out[2:5]}
    assert pen["star"] < pen["copy"]  # the point of the demo


def test_demo_help_gives_the_real_checkpoint_default_and_the_method_table(capsys) -> None:
    with pytest.raises(SystemExit):
        main(["demo", "--help"])
    text = capsys.readouterr().out
    assert "default: the model shipped in the package, star_v3.safetensors" in " ".join(
        text.split()
    )
    assert "(default: none)" not in text
    assert "star_optimize  5.49" in text and "star is the default" in text


def test_demo_refuses_an_unknown_method(tmp_path) -> None:
    with pytest.raises(SystemExit) as exit_info:
        main(["demo", "-o", str(tmp_path / "out"), "--method", "magic"])
    assert exit_info.value.code == ExitStatus.USAGE
    assert not (tmp_path / "out").exists()


def test_demo_star_with_a_missing_checkpoint_writes_nothing(tmp_path, capsys) -> None:
    out = tmp_path / "out"
    argv = ["demo", "-o", str(out), "--fps", "15", "--method", "star"]
    assert main([*argv, "--checkpoint", str(tmp_path / "model.pt")]) == ExitStatus.ERROR
    err = capsys.readouterr().err.splitlines()
    # One error line, after the progress line of the stage it stopped in.
    assert err[0].startswith("star demo: [1/") and len(err) == 2
    assert err[-1].startswith("star: error: ") and "model.pt: checkpoint not found" in err[-1]
    assert not out.exists()
