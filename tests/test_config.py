"""The one config loader: nested dataclasses, conversion, finiteness, unknown keys."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

import pytest

from star_retarget.config import config_from_dict, config_to_dict, load_config, parse_overrides
from star_retarget.errors import StarInputError


@dataclass(frozen=True)
class Inner:
    heads: int = 4
    dropout: float = 0.2


@dataclass(frozen=True)
class Outer:
    name: str
    lr: float = 1e-3
    device: Literal["cpu", "cuda"] = "cpu"
    resume: Path | None = None
    steps: tuple[int, ...] = (30,)
    model: Inner = field(default_factory=Inner)
    flags: dict[str, bool] = field(default_factory=dict)
    betas: tuple[float, float] = (0.5, 0.9)

    def __post_init__(self) -> None:
        if self.lr <= 0:
            raise ValueError(f"lr must be > 0, got {self.lr}")


def test_strings_are_converted_into_nested_sections() -> None:
    config = config_from_dict(
        Outer,
        {"name": "run", "lr": "0.01", "steps": "10,20", "model": {"heads": "2"}, "resume": "a"},
        "--set",
    )
    assert config == Outer("run", 0.01, "cpu", Path("a"), (10, 20), Inner(2, 0.2))
    assert config_from_dict(Outer, {"name": "x", "resume": "none"}, "s").resume is None
    assert config_from_dict(Outer, {"name": "x", "flags": {"a": "yes"}}, "s").flags == {"a": True}


@pytest.mark.parametrize(
    ("values", "message"),
    [
        ({"name": "x", "lr": "nan"}, "run.yaml: lr: expected a finite number, got 'nan'"),
        ({"name": "x", "lr": "inf"}, "lr: expected a finite number"),
        ({"name": "x", "lrr": 1.0}, "unknown key 'lrr'; did you mean 'lr'?"),
        (
            {"name": "x", "model": {"head": 2}},
            "unknown key 'model.head'; did you mean 'model.heads'?",
        ),
        ({"name": "x", "model": {"heads": 2.5}}, "model.heads: expected an integer, got 2.5"),
        ({"name": "x", "model": {"heads": True}}, "model.heads: expected an integer, got True"),
        ({"name": "x", "device": "tpu"}, "device: expected one of 'cpu', 'cuda', got 'tpu'"),
        ({"lr": 1.0}, "missing key 'name'"),
        ({"name": "x", "lr": -1.0}, "run.yaml: lr must be > 0, got -1.0"),
        ({"name": "x", "model": 3}, "model: expected a mapping or a preset name, got 3"),
        ({"name": "x", "betas": "0.5"}, "betas: expected a list of 2 values, got ['0.5']"),
        ({"name": "x", "betas": [0.5, 0.9, 0.9]}, "betas: expected a list of 2 values"),
    ],
)
def test_bad_values_are_one_line(values: dict, message: str) -> None:
    with pytest.raises(StarInputError) as caught:
        config_from_dict(Outer, values, "run.yaml")
    assert message in str(caught.value) and "\n" not in str(caught.value)


def test_yaml_file_with_overrides_round_trips(tmp_path: Path) -> None:
    path = tmp_path / "run.yaml"
    path.write_text("name: run\nmodel:\n  heads: 8\n")
    config = load_config(Outer, path, ["model.dropout=0.1", "lr=0.5", "steps=[10, 20]"])
    assert config.model == Inner(8, 0.1) and config.lr == 0.5 and config.steps == (10, 20)
    with pytest.raises(StarInputError, match=r"run\.yaml with --set lr=-2: lr must be > 0"):
        load_config(Outer, path, ["lr=-2"])
    assert config_from_dict(Outer, config_to_dict(config), "dict") == config
    path.write_text("- a list\n")
    with pytest.raises(StarInputError, match=r"run\.yaml: expected a mapping"):
        load_config(Outer, path)
    path.write_text("name: [unclosed\n")
    with pytest.raises(StarInputError, match=r"run\.yaml: cannot read config"):
        load_config(Outer, path)
    with pytest.raises(StarInputError, match="--set: expected KEY=VALUE, got 'lr'"):
        parse_overrides(["lr"])


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("!!python/object/apply:os.system ['true']\n", "could not determine a constructor"),
        ("a: [" * 3000 + "]" * 3000 + "\n", "cannot read config"),
    ],
)
def test_unsafe_or_deep_yaml_is_one_line(tmp_path, text: str, message: str) -> None:
    path = tmp_path / "run.yaml"
    path.write_text(text, encoding="utf-8")
    with pytest.raises(StarInputError, match=message) as info:
        load_config(Inner, path)
    assert "\n" not in str(info.value)
