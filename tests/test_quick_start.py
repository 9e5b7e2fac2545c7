"""The README's ``## Quick start``: its first bash block runs as written on a fresh install.

In an empty folder, with a fresh HOME (no shape-code cache) and no ../shared beside it: the
block may use only what the install brings (``star demo`` writes the packaged samples).
``star`` is this checkout's command (``python -m star_retarget``), whatever is installed.
"""

from __future__ import annotations

import re
import shutil
import subprocess
from pathlib import Path

import pytest

from .conftest import PROJECT_ROOT, fresh_user_env


def quick_start_block(readme: str) -> str:
    """The first ```bash block after the ``## Quick start`` heading."""
    section = re.search(r"^## Quick start\n(.*?)(?=^## |\Z)", readme, re.M | re.S)
    if section is None:
        raise AssertionError("README.md has no '## Quick start' section")
    block = re.search(r"```bash\n(.*?)```", section.group(1), re.S)
    if block is None:
        raise AssertionError("the Quick start section has no bash block")
    return block.group(1)


def test_the_block_is_found() -> None:
    text = "# x\n\n## Quick start\n\nSay.\n\n```bash\nstar demo\n```\n\n## Next\n```bash\nno\n```"
    assert quick_start_block(text) == "star demo\n"
    with pytest.raises(AssertionError, match="no '## Quick start'"):
        quick_start_block("# x\n")


@pytest.mark.slow
def test_the_quick_start_runs_as_written(tmp_path: Path) -> None:
    block = quick_start_block((PROJECT_ROOT / "README.md").read_text(encoding="utf-8"))
    assert "../shared" not in block  # it needs nothing but the install
    folder = tmp_path / "empty"
    folder.mkdir()
    env = fresh_user_env(tmp_path)
    assert not (folder.parent / "shared").exists()
    done = subprocess.run(
        [shutil.which("bash") or "/bin/bash", "-euo", "pipefail", "-c", block],
        cwd=folder,
        env=env,
        capture_output=True,
        text=True,
        timeout=900,
    )
    assert done.returncode == 0, done.stdout + done.stderr
    assert (folder / "star-demo" / "compare.png").is_file()
    assert "Traceback" not in done.stderr
