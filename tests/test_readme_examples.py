"""Every example of the README runs as written on the shared data (the slow job).

The bash blocks after the set-up block (the Quick start has its own test, with no shared data)
and the Python blocks run in an empty project folder whose ``../shared`` is the real shared
data, so their relative paths resolve as from the project root and their outputs land in the
test's folder. ``star`` is this checkout's command.
"""

from __future__ import annotations

import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from .conftest import PROJECT_ROOT, fresh_user_env
from .test_quick_start import quick_start_block

README = PROJECT_ROOT / "README.md"


def example_blocks(readme: str) -> list[tuple[str, str]]:
    """(language, code) of every bash and python block but the set-up one and Quick start's."""
    blocks = re.findall(r"```(bash|python)\n(.*?)```", readme, re.S)
    quick = quick_start_block(readme)
    return [(lang, code) for lang, code in blocks[1:] if code != quick]


def test_the_examples_are_found() -> None:
    text = (
        "```bash\npip install\n```\n## Quick start\n```bash\nstar demo\n```\n"
        "## More\n```bash\nstar inspect x\n```\n```python\nimport x\n```\n"
    )
    assert example_blocks(text) == [("bash", "star inspect x\n"), ("python", "import x\n")]


@pytest.mark.slow
def test_every_readme_example_runs_on_the_shared_data(shared_data: Path, tmp_path: Path) -> None:
    blocks = example_blocks(README.read_text(encoding="utf-8"))
    assert {lang for lang, _ in blocks} == {"bash", "python"}
    project = tmp_path / "project"
    project.mkdir()
    (tmp_path / "shared").symlink_to(shared_data.parent)
    env = fresh_user_env(tmp_path)
    for lang, code in blocks:
        command = (
            [shutil.which("bash") or "/bin/bash", "-euo", "pipefail", "-c", code]
            if lang == "bash"
            else [sys.executable, "-c", code]
        )
        done = subprocess.run(command, cwd=project, env=env, capture_output=True, text=True,
                              timeout=1200)  # fmt: skip
        assert done.returncode == 0, f"{code}\n{done.stdout}\n{done.stderr}"
        assert "Traceback" not in done.stderr, done.stderr
    written = {p.relative_to(project).as_posix() for p in project.rglob("*") if p.is_file()}
    expected = ("michelle_samba.glb", "xbot_walk.bvh", "michelle_samba.mp4", "Mousey_Angry.glb",
                "Mousey_Gangnam Style.glb", "Mousey_Salsa Dancing.glb")  # fmt: skip
    assert set(expected) <= written, sorted(written)
    clips = {p.stem for p in (shared_data / "mocap" / "bandai").glob("*.bvh")}
    assert {Path(p).stem for p in written if p.startswith("out/") and p.endswith(".glb")} == clips
