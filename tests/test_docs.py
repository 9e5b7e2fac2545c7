"""The documentation site's API reference lists exactly each package's ``__all__``.

mkdocs.yml renders ``docs/reference/NAME.md``'s ``::: MODULE`` with mkdocstrings'
``filters: public``, which keeps a module's names in its ``__all__`` (griffe decides, as
here). ``.ci/run`` builds the site with ``mkdocs build --strict``.
"""

from __future__ import annotations

import importlib
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
# reference page -> the package it documents
PAGES = {
    "star_retarget": "star_retarget",
    **{
        name: f"star_retarget.{name}"
        for name in ("retarget", "io", "rig", "geometry", "losses", "metrics", "model", "batch")
    },
}


def _page(name: str) -> str:
    return (ROOT / "docs" / "reference" / f"{name}.md").read_text(encoding="utf-8")


def _public_names(module: str) -> set[str]:
    return set(importlib.import_module(module).__all__)


@pytest.mark.parametrize("name", sorted(PAGES))
def test_each_reference_page_renders_its_package(name: str) -> None:
    assert f"::: {PAGES[name]}\n" in _page(name)


@pytest.mark.parametrize("name", sorted(PAGES))
def test_what_the_reference_renders_is_the_packages_all(name: str) -> None:
    griffe = pytest.importorskip("griffe", reason="griffe comes with mkdocstrings (dev extra)")
    module = PAGES[name]
    loaded = griffe.load(module, search_paths=[str(ROOT / "src")])
    names = _public_names(module)
    rendered = {n for n, m in loaded.members.items() if m.is_public and not m.is_module}
    # A public function named like its own submodule (metrics.curvature) is a module to
    # griffe: its page must render it by its full path.
    shadowed = {n for n in names if n in loaded.members and loaded.members[n].is_module}
    for n in shadowed:
        assert f"::: {module}.{n}.{n}\n" in _page(name), n
    assert rendered == names - shadowed


@pytest.mark.slow
def test_the_built_reference_has_an_anchor_for_every_public_name(tmp_path: Path) -> None:
    pytest.importorskip("mkdocs", reason="mkdocs is in the dev extra")
    subprocess.run(
        [
            sys.executable,
            "-m",
            "mkdocs",
            "build",
            "--strict",
            "--quiet",
            "--site-dir",
            str(tmp_path),
        ],
        cwd=ROOT,
        check=True,
    )
    for name, module in PAGES.items():
        html = (tmp_path / "reference" / name / "index.html").read_text(encoding="utf-8")
        anchors = set(re.findall(r'id="' + re.escape(module) + r'\.(\w+)"', html))
        assert anchors == _public_names(module), module
