"""Imports only go down the layer table of STYLE.md part 2 §1; walk them with ast."""

from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "src" / "star_retarget"

STYLE = PACKAGE.parents[2] / "shared" / "STYLE.md"  # ../shared beside the project

# layer -> the layers it may import (besides itself): STYLE.md part 2 §1, row by row.
# Tensors-in, tensors-out layers (losses, metrics, model) may take constants from core.
_ORDER = ["core", "errors", "config", "geometry", "rig", "io", "losses", "metrics", "model",
          "data", "train", "retarget", "bench", "batch", "render", "cli"]  # fmt: skip


def _above(layer: str) -> set[str]:
    return set(_ORDER[: _ORDER.index(layer)])


ALLOWED: dict[str, set[str]] = {
    "core": set(),
    "errors": set(),
    "config": {"core", "errors"},
    "geometry": {"core"},
    "rig": {"core", "errors", "geometry"},
    "io": {"core", "errors", "config", "geometry", "rig"},
    "losses": {"core", "config", "geometry"},
    "metrics": {"core", "config", "geometry"},
    "model": {"core", "config", "errors", "geometry", "io"},
    "data": _above("data"),
    "train": _above("train"),
    "retarget": _above("retarget") - {"train"},
    "bench": _above("bench") - {"train"},
    "batch": _above("retarget") - {"train"} | {"retarget"},
    "render": _above("retarget") - {"train"} | {"retarget", "bench"},
    "cli": _above("cli"),
}


def _style_table(text: str) -> dict[str, set[str]]:
    """STYLE.md's layer table read back: package -> the packages it may import."""
    rows: list[tuple[list[str], str]] = []
    for line in text.splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if len(cells) == 3 and cells[0].startswith("`"):
            names = [
                n.strip("` ").removesuffix("/").removesuffix(".py") for n in cells[0].split(",")
            ]
            rows.append((names, cells[2]))
    table: dict[str, set[str]] = {}
    seen: list[str] = []
    for names, rule in rows:
        quoted = set(re.findall(r"`(\w+)`", rule))
        for name in names:
            if rule.startswith("nothing"):
                # "nothing (config: core, errors)"
                allowed = (
                    set(re.findall(r"\w+", rule.split(f"{name}:")[1].split(")")[0]))
                    if f"{name}:" in rule
                    else set()
                )
            elif rule.startswith("everything above"):
                allowed = set(seen) - quoted
            elif rule == "everything":
                allowed = set(seen) | {n for n in names if n != name}
            elif rule.endswith("and below"):
                lowest = min(_ORDER.index(q) for q in quoted)
                allowed = set(_ORDER[:lowest]) - {"train"} | quoted
            else:
                allowed = quoted
            table[name] = allowed
        seen.extend(names)
    return table


@pytest.mark.skipif(not STYLE.is_file(), reason=f"{STYLE} not found (../shared beside the repo)")
def test_the_table_is_style_md_s() -> None:
    assert _style_table(STYLE.read_text(encoding="utf-8")) == ALLOWED


def _layer(path: Path) -> str:
    return path.relative_to(PACKAGE).parts[0].removesuffix(".py")


def _imported_layers(path: Path) -> set[str]:
    """First-level package names of star_retarget imported by the module at ``path``."""
    module_parts = path.relative_to(PACKAGE).with_suffix("").parts
    package_parts = module_parts[:-1]  # an __init__.py belongs to its own folder too
    layers = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.ImportFrom):
            if node.level == 0:
                names = [node.module or ""]
            else:
                base = package_parts[: len(package_parts) - node.level + 1]
                target = [*base, *(node.module.split(".") if node.module else [])]
                names = (
                    [".".join(["star_retarget", *target])]
                    if target
                    else [f"star_retarget.{alias.name}" for alias in node.names]
                )
        elif isinstance(node, ast.Import):
            names = [alias.name for alias in node.names]
        else:
            continue
        for name in names:
            parts = name.split(".")
            if parts[0] == "star_retarget" and len(parts) > 1:
                layers.add(parts[1])
    return layers


def test_imports_only_go_down() -> None:
    violations = []
    for path in sorted(PACKAGE.rglob("*.py")):
        layer = _layer(path)
        if layer in {"__init__", "__main__"}:
            continue
        allowed = ALLOWED.get(layer)
        assert allowed is not None, f"{path}: layer {layer!r} is not in the table of STYLE.md"
        for imported in _imported_layers(path) - {layer}:
            if imported not in allowed:
                violations.append(f"{path.relative_to(PACKAGE)} imports {imported}")
    assert not violations, "upward imports:\n" + "\n".join(violations)


def test_the_walker_sees_relative_imports() -> None:
    geometry_fk = PACKAGE / "geometry" / "fk.py"
    assert _imported_layers(geometry_fk) == {"geometry"}
    assert "core" in _imported_layers(PACKAGE / "geometry" / "representation.py")
