"""Loss weights and sample sizes: a validated dataclass read from YAML (STYLE §7).

Two presets ship in ``star_retarget/configs`` (Decision 7): ``losses_code.yaml`` (default, the
released code's values) and ``losses_paper.yaml`` (the paper's printed λ). The loader rejects
unknown keys with a suggestion and converts each value to its field's type.
"""

from __future__ import annotations

import difflib
import math
from dataclasses import dataclass, fields
from importlib import resources
from pathlib import Path
from typing import Any

import yaml

__all__ = ["LossConfig", "loss_config_from_dict", "load_loss_config", "loss_preset"]

PRESETS = ("code", "paper")


@dataclass(frozen=True)
class LossConfig:
    """λ weights of L_all and the sizes of the penetration samples (Decision 7).

    Defaults are the `code` preset.
    """

    lambda_rec: float = 0.0  # code: no separate L_rec (the 50 % B = A pairs make L_con one)
    lambda_con: float = 0.01
    lambda_lp: float = 40.0  # Decision 4: 4 x 10.0, our L_lp is [C]'s sum of 4 limb means / 4
    lambda_tc: float = 1.0  # Decision 11: normalised by the window T (the code's /60)
    lambda_t: float = 0.0  # plain smoothness L_t, ablation only
    lambda_j: float = 1.0
    lambda_twist: float = 10.0  # Decision 8: on in `code`, off in `paper`
    lambda_sdf: float = 0.0  # R2ET baseline L_sdf (Decision 10), ablation only
    twist_limit_deg: float = 100.0
    attention_weight: float = 2.0  # Decision 7: ×2 joint weight on shins, feet, arms
    num_limb_vertices: int = 300  # N_l per limb (Decision 4)
    num_reference_vertices: int = 4000  # N_l^r per limb
    sdf_with_limb: bool = False
    sdf_thresholds: bool = True

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if f.name.startswith("lambda_") and not (math.isfinite(value) and value >= 0):
                raise ValueError(f"{f.name} must be a finite number >= 0, got {value}")
        if self.num_limb_vertices < 1 or self.num_reference_vertices < 1:
            raise ValueError("num_limb_vertices and num_reference_vertices must be >= 1")
        if not 0 < self.twist_limit_deg <= 180:
            raise ValueError(f"twist_limit_deg must be in (0, 180], got {self.twist_limit_deg}")


def _convert(name: str, kind: type, value: Any, source: str) -> Any:
    # bool is an int subclass: "true" must not pass as a count, nor 1 as a switch.
    is_bool = isinstance(value, bool)
    if kind is bool and is_bool:
        return value
    if kind is int and isinstance(value, int) and not is_bool:
        return value
    if kind is float and isinstance(value, int | float) and not is_bool:
        return float(value)
    raise ValueError(f"{source}: {name} must be {kind.__name__}, got {value!r}")


def loss_config_from_dict(values: dict[str, Any], source: str = "<dict>") -> LossConfig:
    """A LossConfig from a mapping of field values; missing fields keep their defaults.

    Raises:
        ValueError: on an unknown key (with the closest field name) or a wrong type,
            naming ``source``.
    """
    types = {f.name: f.type for f in fields(LossConfig)}
    kinds = {"float": float, "int": int, "bool": bool}
    kwargs = {}
    for key, value in values.items():
        if key not in types:
            close = difflib.get_close_matches(str(key), list(types), n=1)
            hint = f"; did you mean '{close[0]}'?" if close else ""
            raise ValueError(f"{source}: unknown key '{key}'{hint}")
        kwargs[key] = _convert(key, kinds[str(types[key])], value, source)
    return LossConfig(**kwargs)


def load_loss_config(path: str | Path) -> LossConfig:
    """Read a loss config YAML file (a flat mapping of LossConfig fields)."""
    path = Path(path)
    values = yaml.safe_load(path.read_text(encoding="utf-8")) or {}
    if not isinstance(values, dict):
        raise ValueError(f"{path}: expected a mapping of loss settings")
    return loss_config_from_dict(values, str(path))


def loss_preset(name: str = "code") -> LossConfig:
    """The shipped preset ``code`` or ``paper`` (Decision 7)."""
    if name not in PRESETS:
        raise ValueError(f"unknown loss preset '{name}'; expected one of {', '.join(PRESETS)}")
    text = resources.files("star_retarget").joinpath(f"configs/losses_{name}.yaml").read_text()
    values = yaml.safe_load(text) or {}
    return loss_config_from_dict(values, f"losses_{name}.yaml")
