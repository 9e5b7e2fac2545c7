"""What a plain ``pip install .`` brings: FBX reading (issue 34) and the sample files."""

from __future__ import annotations

import tomllib

from .conftest import PROJECT_ROOT


def _project() -> dict:
    return tomllib.loads((PROJECT_ROOT / "pyproject.toml").read_text(encoding="utf-8"))["project"]


def test_fbx_is_read_in_the_default_install() -> None:
    # The field's users have FBX: ufbx is a dependency, not an extra.
    assert any(d.startswith("ufbx") for d in _project()["dependencies"])
    assert not any(d.startswith("ufbx") for d in _project()["optional-dependencies"]["fbx"])


def test_build_outputs_are_ignored_by_git() -> None:
    ignored = (PROJECT_ROOT / ".gitignore").read_text(encoding="utf-8").splitlines()
    assert "/build/" in ignored and "/dist/" in ignored  # pip install . / python -m build
