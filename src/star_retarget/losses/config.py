"""Loss weights and sample sizes: a validated dataclass read from YAML (STYLE §7).

Two presets ship in ``star_retarget/configs`` (Decision 7): ``losses_code.yaml`` (default, the
released code's values) and ``losses_paper.yaml`` (the paper's printed λ). The loader rejects
unknown keys with a suggestion and converts each value to its field's type (``config``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from pathlib import Path

from ..config import load_config, load_preset

__all__ = ["LossConfig", "load_loss_config", "loss_preset"]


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
    # Not in [C]: phi beyond this depth counts as this depth, so deep crossings give no
    # gradient (test-time optimisation; see retarget/optimize.py). None: Eq. 7 exactly.
    lp_max_depth_cm: float | None = None

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if f.name.startswith("lambda_") and not (math.isfinite(value) and value >= 0):
                raise ValueError(f"{f.name} must be a finite number >= 0, got {value}")
        if self.num_limb_vertices < 1 or self.num_reference_vertices < 1:
            raise ValueError("num_limb_vertices and num_reference_vertices must be >= 1")
        if not 0 < self.twist_limit_deg <= 180:
            raise ValueError(f"twist_limit_deg must be in (0, 180], got {self.twist_limit_deg}")
        if self.lp_max_depth_cm is not None and not self.lp_max_depth_cm > 0:
            raise ValueError(f"lp_max_depth_cm must be > 0 or None, got {self.lp_max_depth_cm}")

    def weight(self, term: str) -> float:
        """λ of a term of L_all by its short name ("lp", "tc", "con", ...)."""
        return getattr(self, f"lambda_{term}")


def load_loss_config(path: str | Path) -> LossConfig:
    """Read a loss config YAML file (a flat mapping of LossConfig fields).

    Raises:
        StarInputError: one line naming the file and the key, as ``config.load_config``.
    """
    return load_config(LossConfig, path)


def loss_preset(name: str = "code") -> LossConfig:
    """The packaged preset ``configs/losses_<name>.yaml``: ``code`` or ``paper`` (Decision 7).

    Raises:
        StarInputError: for an unknown name, listing the known ones.
    """
    return load_preset(LossConfig, "losses", name)
