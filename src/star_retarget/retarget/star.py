"""The STaR network as a retargeting method (Decisions 3 and 9)."""

from __future__ import annotations

import os
from collections.abc import Mapping

import torch

from ..errors import StarError
from .methods import RetargetMethod, register_method

__all__ = ["build_star"]


@register_method("star")
def build_star(
    checkpoint: str | os.PathLike | None, options: Mapping[str, object], device: torch.device
) -> RetargetMethod:
    """STaR: Q_B = Q_A ⊗ ΔQ from a trained network.

    Raises:
        StarError: in this version, which has no network to load a checkpoint into.
    """
    if checkpoint is None:
        raise StarError(
            "method 'star' needs a trained checkpoint (checkpoint=PATH, or --checkpoint PATH"
            " on the command line); none is given, and this version ships no trained network"
        )
    raise StarError(
        f"{checkpoint}: cannot run method 'star': this version of star-retarget has"
        " no STaR network to load the checkpoint into (use method 'copy')"
    )
