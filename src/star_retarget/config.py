"""One loader for every settings file and option (STYLE §7): YAML or key=value to a dataclass.

A config is a frozen dataclass whose fields are typed ``bool``, ``int``, ``float``, ``str``,
a ``Literal``, ``X | None``, ``tuple[X, ...]``, ``frozenset[X]``, ``dict[str, X]`` or another
config dataclass (a nested section). ``config_from_dict`` converts a mapping, as YAML gives it
or as typed on a command line (strings), and checks it:

- an unknown key is refused with the closest known name (``did you mean 'lambda_lp'?``);
- a value is converted to its field's type ("30" -> 30.0 for a float), and a wrong type,
  a non-finite number or a value outside a ``Literal`` is refused, naming the key;
- a missing key keeps the field's default, or is refused when the field has none;
- the dataclass's own ``__post_init__`` checks run, and their ``ValueError`` becomes the error.

A nested section may also be given as the name of a preset: ``losses: paper`` reads the
packaged ``configs/losses_paper.yaml`` into that section, and ``--set losses.lambda_lp=30``
then changes one value of it. Presets are plain YAML files read by this same loader
(``load_preset``).

Every refusal is one ``StarInputError`` line naming the file (or the option) and the key.
Used by the loss, optimize, benchmark, model and training configs.
"""

from __future__ import annotations

import dataclasses
import difflib
import math
import os
import types
import typing
from collections.abc import Mapping, Sequence
from functools import cache
from importlib import resources
from pathlib import Path
from typing import Any, Literal, TypeVar, get_args, get_origin

from .errors import StarInputError, check_regular

__all__ = [
    "config_from_dict",
    "config_to_dict",
    "load_config",
    "load_preset",
    "parse_overrides",
    "preset_names",
    "preset_path",
]

T = TypeVar("T")

MAX_CONFIG_BYTES = 1 << 20  # the packaged presets are under 2 KiB

_TRUE, _FALSE = ("true", "yes", "on", "1"), ("false", "no", "off", "0")


@cache
def _field_types(cls: type) -> dict[str, Any]:
    return typing.get_type_hints(cls)


def _convert(value: Any, kind: Any, key: str, source: str) -> Any:
    def fail(expected: str) -> StarInputError:
        return StarInputError(source, f"{key}: expected {expected}, got {value!r}")

    origin, args = get_origin(kind), get_args(kind)
    if origin in (typing.Union, types.UnionType):
        is_none = value is None or (isinstance(value, str) and value.lower() in ("none", "null"))
        if is_none and type(None) in args:
            return None
        options = [a for a in args if a is not type(None)]
        errors = []
        for option in options:
            try:
                return _convert(value, option, key, source)
            except StarInputError as err:
                errors.append(err)
        raise errors[0]
    if origin is Literal:
        for allowed in args:
            if value == allowed or (isinstance(value, str) and str(allowed) == value):
                return allowed
        raise fail(f"one of {', '.join(repr(a) for a in args)}")
    if origin in (tuple, frozenset, list):
        if isinstance(value, str):  # --set k=1,2 or k=[1, 2]
            inner = value.strip().removeprefix("[").removesuffix("]")
            value = [v.strip() for v in inner.split(",") if v.strip()]
        if not isinstance(value, list | tuple):
            raise fail("a list")
        fixed = origin is tuple and args and args[-1] is not Ellipsis
        if fixed and len(value) != len(args):
            raise fail(f"a list of {len(args)} values")
        kinds = args if fixed else [args[0] if args else Any] * len(value)
        pairs = enumerate(zip(value, kinds, strict=True))
        items = [_convert(v, k, f"{key}[{i}]", source) for i, (v, k) in pairs]
        return frozenset(items) if origin is frozenset else tuple(items)
    if origin is dict:
        if not isinstance(value, Mapping):
            raise fail("a mapping")
        return {str(k): _convert(v, args[1], f"{key}.{k}", source) for k, v in value.items()}
    if dataclasses.is_dataclass(kind):
        if isinstance(value, str):
            value = _preset_values(key.rsplit(".", 1)[-1], value, source)
        if not isinstance(value, Mapping):
            raise fail("a mapping or a preset name")
        return _build(kind, value, source, prefix=f"{key}.")
    if kind is Any:
        return value
    if kind is bool:
        if isinstance(value, bool):
            return value
        if isinstance(value, str) and value.lower() in _TRUE + _FALSE:
            return value.lower() in _TRUE
        raise fail("true or false")
    if kind is int:
        # bool is an int subclass: "true" must not pass as a count, nor 1.5 as an int.
        if isinstance(value, int) and not isinstance(value, bool):
            return value
        if isinstance(value, float) and value.is_integer():
            return int(value)
        if isinstance(value, str):
            try:
                return int(value)
            except ValueError:
                raise fail("an integer") from None
        raise fail("an integer")
    if kind is float:
        number: float
        if isinstance(value, int | float) and not isinstance(value, bool):
            number = float(value)
        elif isinstance(value, str):
            try:
                number = float(value)
            except ValueError:
                raise fail("a number") from None
        else:
            raise fail("a number")
        if not math.isfinite(number):
            raise fail("a finite number")
        return number
    if kind is str:
        if isinstance(value, str):
            return value
        if isinstance(value, int | float) and not isinstance(value, bool):
            return str(value)
        raise fail("a string")
    if kind is Path:
        if isinstance(value, str | os.PathLike):
            return Path(value)
        raise fail("a path")
    raise TypeError(f"config field {key} has an unsupported type {kind!r}")


def _build(cls: type[T], values: Mapping[str, Any], source: str, prefix: str = "") -> T:
    hints = _field_types(cls)
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init}
    kwargs = {}
    for key, value in values.items():
        if key not in fields:
            close = difflib.get_close_matches(str(key), list(fields), n=1, cutoff=0.5)
            hint = f"; did you mean '{prefix}{close[0]}'?" if close else ""
            known = "" if close else f"; known: {', '.join(fields)}"
            raise StarInputError(source, f"unknown key '{prefix}{key}'{hint}{known}")
        kwargs[key] = _convert(value, hints[key], f"{prefix}{key}", source)
    for name, f in fields.items():
        if (
            name not in kwargs
            and f.default is dataclasses.MISSING
            and (f.default_factory is dataclasses.MISSING)
        ):
            raise StarInputError(source, f"missing key '{prefix}{name}'")
    try:
        return cls(**kwargs)
    except ValueError as err:
        where = f"{prefix.rstrip('.')}: " if prefix else ""
        raise StarInputError(source, f"{where}{err}") from err


def config_from_dict(cls: type[T], values: Mapping[str, Any] | None, source: str) -> T:
    """Build the config dataclass ``cls`` from a mapping, converting and checking every value.

    Args:
        cls: a dataclass whose fields have the types listed in the module docstring.
        values: field values by name, nested mappings for nested sections; strings are
            converted to the field's type. None is an empty mapping.
        source: the file or option the values came from, named in every error.
    Returns:
        The config.
    Raises:
        StarInputError: on an unknown or missing key, a wrong type, a non-finite number or
            a value the dataclass refuses; one line naming ``source`` and the key.
    """
    if values is None:
        values = {}
    if not isinstance(values, Mapping):
        raise StarInputError(source, f"expected a mapping of settings, got {type(values).__name__}")
    return _build(cls, values, source)


def config_to_dict(config: Any) -> dict[str, Any]:
    """A config as plain YAML/JSON-able values (tuples and frozensets become lists)."""

    def plain(value: Any) -> Any:
        if dataclasses.is_dataclass(value):
            return {f.name: plain(getattr(value, f.name)) for f in dataclasses.fields(value)}
        if isinstance(value, dict):
            return {k: plain(v) for k, v in value.items()}
        if isinstance(value, frozenset):
            return sorted(plain(v) for v in value)
        if isinstance(value, tuple | list):
            return [plain(v) for v in value]
        if isinstance(value, Path):
            return str(value)
        return value

    return plain(config)


def parse_overrides(items: Sequence[str], source: str = "--set") -> dict[str, Any]:
    """``["a=1", "model.heads=4"]`` -> ``{"a": "1", "model": {"heads": "4"}}``.

    Raises:
        StarInputError: for an item without ``=``.
    """
    values: dict[str, Any] = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key.strip():
            raise StarInputError(source, f"expected KEY=VALUE, got {item!r}")
        *parents, leaf = key.strip().split(".")
        node = values
        for part in parents:
            node = node.setdefault(part, {})
            if not isinstance(node, dict):
                raise StarInputError(source, f"{key}: {part} is set to a value and a section")
        node[leaf] = value
    return values


def _merge(base: dict[str, Any], extra: Mapping[str, Any]) -> dict[str, Any]:
    merged = dict(base)
    for key, value in extra.items():
        if isinstance(value, Mapping) and isinstance(merged.get(key), Mapping):
            merged[key] = _merge(dict(merged[key]), value)
        else:
            merged[key] = value
    return merged


def preset_names(kind: str) -> tuple[str, ...]:
    """The packaged presets of a kind ("train", "losses"): ``configs/<kind>_<name>.yaml``."""
    folder = resources.files("star_retarget") / "configs"
    prefix = f"{kind}_"
    return tuple(
        sorted(
            entry.name[len(prefix) : -len(".yaml")]
            for entry in folder.iterdir()
            if entry.name.startswith(prefix) and entry.name.endswith(".yaml")
        )
    )


def preset_path(kind: str, name: str, source: str = "--config") -> Path:
    """The packaged preset file ``configs/<kind>_<name>.yaml``.

    Raises:
        StarInputError: naming ``source`` and the known presets, for an unknown name.
    """
    names = preset_names(kind)
    if name not in names:
        close = difflib.get_close_matches(name, names, n=1)
        hint = f"; did you mean '{close[0]}'?" if close else ""
        raise StarInputError(
            source, f"unknown {kind} preset '{name}'{hint}; known: {', '.join(names)}"
        )
    return Path(str(resources.files("star_retarget") / "configs" / f"{kind}_{name}.yaml"))


def _read_yaml(path: Path) -> dict[str, Any]:
    import yaml

    check_regular(path)  # a FIFO would block forever, /dev/zero never end
    try:
        with path.open("rb") as stream:
            data = stream.read(MAX_CONFIG_BYTES + 1)
        if len(data) > MAX_CONFIG_BYTES:
            raise StarInputError(path, f"cannot read config: over {MAX_CONFIG_BYTES} bytes")
        values = yaml.safe_load(data.decode("utf-8"))
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as err:
        # YAML's messages run over several lines (a python tag, a bad indent): the first says it.
        first = str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
        raise StarInputError(path, f"cannot read config: {first}") from err
    except RecursionError as err:  # nesting deeper than the parser's stack
        raise StarInputError(path, "cannot read config: nested too deeply") from err
    if values is None:
        return {}
    if not isinstance(values, Mapping):
        raise StarInputError(path, "expected a mapping of settings at the top level")
    return dict(values)


def _preset_values(kind: str, name: str, source: str) -> dict[str, Any]:
    return _read_yaml(preset_path(kind, name, source))


def _expand_presets(cls: type, values: Mapping[str, Any], source: str) -> dict[str, Any]:
    """``values`` with every nested section given by preset name read into a mapping, so that
    an override of one of its keys merges into the preset instead of replacing it."""
    hints = _field_types(cls)
    expanded = dict(values)
    for key, value in values.items():
        kind = hints.get(key)
        if kind is None or not dataclasses.is_dataclass(kind):
            continue
        if isinstance(value, str):
            value = _preset_values(key, value, source)
        if isinstance(value, Mapping):
            expanded[key] = _expand_presets(kind, value, source)
    return expanded


def load_preset(cls: type[T], kind: str, name: str, overrides: Sequence[str] = ()) -> T:
    """A packaged preset (``preset_path``) read into ``cls``, with ``KEY=VALUE`` overrides."""
    return load_config(cls, preset_path(kind, name), overrides)


def load_config(cls: type[T], path: str | os.PathLike, overrides: Sequence[str] = ()) -> T:
    """Read a YAML config file into ``cls``, then apply ``KEY=VALUE`` overrides.

    Raises:
        StarInputError: if the file cannot be read or parsed, or as ``config_from_dict``.
    """
    path = Path(path)
    values = _expand_presets(cls, _read_yaml(path), str(path))
    if not overrides:
        return config_from_dict(cls, values, str(path))
    values = _merge(values, parse_overrides(overrides))
    return config_from_dict(cls, values, f"{path} with --set {' '.join(overrides)}")
