"""Retargeting methods by name: one small interface for the API, the CLI and the benchmark.

A method maps a ``RetargetRequest`` (the source clip in the representation of Decision 2,
the characters and the target skeleton gamma_B) to the target's local rotations Q_B. Global
motion is never learned (Decision 12): every method shares D_B = (v_A h_B / h_A, r_A).
Register a new method with ``@register_method("name")``.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field

from torch import Tensor

from ..core import Character
from ..errors import StarError
from ..geometry.representation import MotionTensors

__all__ = ["METHODS", "RetargetMethod", "RetargetRequest", "get_method", "register_method"]


@dataclass(frozen=True, eq=False)
class RetargetRequest:
    """Everything a method may use to retarget one clip.

    Attributes:
        source: the source clip (Q_A, D_A, X_A, gamma_A, h_A), Decision 2.
        source_character: the source's skinned mesh, or None for a mesh-less rig.
        target_character: the target's skinned mesh (canonical skeleton).
        target_offsets: (22, 3) gamma_B, the target skeleton for FK, row 0 = (0, y0_B, 0), cm.
        checkpoint: a trained model file, for methods that need one.
        options: method settings by name (e.g. ``{"w_lp": "30"}`` for "optimize"); values
            may be strings, as typed on the command line.
    """

    source: MotionTensors
    source_character: Character | None
    target_character: Character
    target_offsets: Tensor
    checkpoint: str | os.PathLike | None = None
    options: Mapping[str, object] = field(default_factory=dict)


RetargetMethod = Callable[[RetargetRequest], Tensor]
"""request -> Q_B (T, 22, 4) local rotations of the target, same dtype as the source."""

METHODS: dict[str, RetargetMethod] = {}


def register_method(name: str) -> Callable[[RetargetMethod], RetargetMethod]:
    """Decorator adding a method to ``METHODS`` under ``name``."""

    def add(method: RetargetMethod) -> RetargetMethod:
        if name in METHODS:
            raise ValueError(f"method {name!r} is registered twice")
        METHODS[name] = method
        return method

    return add


def get_method(name: str) -> RetargetMethod:
    """The method called ``name``; a StarError lists the known ones otherwise."""
    try:
        return METHODS[name]
    except KeyError:
        raise StarError(f"unknown method {name!r}; known: {', '.join(sorted(METHODS))}") from None


@register_method("copy")
def copy_rotations(request: RetargetRequest) -> Tensor:
    """Copy: Q_B = Q_A (the target moves its joints exactly as the source does)."""
    if request.options:
        raise StarError(f"method 'copy' takes no options, got {', '.join(request.options)}")
    return request.source.rotations.clone()


@register_method("star")
def star_network(request: RetargetRequest) -> Tensor:
    """STaR: Q_B = Q_A ⊗ ΔQ from a trained network (Decisions 3 and 9).

    Raises:
        StarError: always in this version: without a checkpoint, and with one because no
            STaR network ships yet, so there is nothing to load it into. Use "copy".
    """
    if request.checkpoint is None:
        raise StarError(
            "method 'star' needs a trained checkpoint (checkpoint=PATH, or --checkpoint PATH"
            " on the command line); none is given, and this version ships no trained network"
        )
    raise StarError(
        f"{request.checkpoint}: cannot run method 'star': this version of star-retarget has"
        " no STaR network to load the checkpoint into (use method 'copy')"
    )
