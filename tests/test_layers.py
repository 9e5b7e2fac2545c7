"""Imports only go down the layer table of STYLE.md part 2 §1; walk them with ast."""

from __future__ import annotations

import ast
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "src" / "star_retarget"

# layer -> the layers it may import (besides itself).
ALLOWED: dict[str, set[str]] = {
    "core": set(),
    "errors": set(),
    "geometry": {"core"},
    "io": {"core", "errors", "geometry"},
    "data": {"core", "errors", "geometry", "io"},
    "losses": {"geometry"},
    "metrics": {"geometry"},
    "model": {"core", "geometry"},
    "train": {"core", "errors", "geometry", "io", "data", "losses", "metrics", "model"},
    "retarget": {"core", "errors", "geometry", "io", "data", "losses", "metrics", "model", "train"},
    "bench": {"core", "errors", "geometry", "io", "data", "losses", "metrics", "model", "retarget"},
    "cli": {
        "core",
        "errors",
        "geometry",
        "io",
        "data",
        "losses",
        "metrics",
        "model",
        "train",
        "retarget",
        "bench",
    },
}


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
