"""Retargeting methods by name: one small interface for the API, the CLI and the benchmark.

A method is built once and then called per clip (STYLE §8). Its factory, registered with
``@register_method("name", ...)``, takes ``(checkpoint, options, device)``, loads what the
method needs (weights, caches) and returns a ``RetargetMethod``: a ``RetargetRequest`` (the source
clip in the representation of Decision 2, the characters and the target skeleton gamma_B)
-> the target's local rotations Q_B. ``build_method`` resolves a name; ``retarget()``, a
folder batch and a benchmark run each build their method once. Global motion is never
learned (Decision 12): every method shares D_B = (v_A h_B / h_A, r_A).

A method declares what it needs where it is registered: the model file it loads when no
checkpoint is given (``default_model``; a batch hashes it into its manifest) and the devices
it runs on (``build_method`` refuses another one in one line).
"""

from __future__ import annotations

import os
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path

import torch
from torch import Tensor

from ..core import Character
from ..data.scoring import PenetrationScorer, PenetrationScorers
from ..errors import StarError
from ..geometry.representation import MotionTensors

__all__ = [
    "METHODS",
    "MethodFactory",
    "RetargetMethod",
    "RetargetRequest",
    "MethodSpec",
    "build_method",
    "default_checkpoint",
    "method_names",
    "register_method",
]


@dataclass(frozen=True, eq=False)
class RetargetRequest:
    """Everything a method may use to retarget one clip.

    Attributes:
        source: the source clip (Q_A, D_A, X_A, gamma_A, h_A), Decision 2.
        source_character: the source's skinned mesh, or None for a mesh-less rig.
        target_character: the target's skinned mesh (canonical skeleton).
        target_offsets: (22, 3) gamma_B, the target skeleton for FK, row 0 = (0, y0_B, 0), cm.
        scorers: the caller's Pen scorers, for a method that scores Pen (the guards) to use
            instead of its own, so that the caller can reuse what the method scored (their
            memo); None: the method's own.
    """

    source: MotionTensors
    source_character: Character | None
    target_character: Character
    target_offsets: Tensor
    scorers: PenetrationScorers | None = None

    def target_scorer(self, own: PenetrationScorers) -> PenetrationScorer:
        """The target's Pen scorer, from the caller's ``scorers`` if given, else ``own``."""
        return (own if self.scorers is None else self.scorers)(self.target_character)


RetargetMethod = Callable[[RetargetRequest], Tensor]
"""request -> Q_B (T, 22, 4) local rotations of the target, same dtype as the source."""

MethodFactory = Callable[
    [str | os.PathLike | None, Mapping[str, object], torch.device], RetargetMethod
]
"""(checkpoint, options, device) -> the built method. Options may be strings (command line)."""


@dataclass(frozen=True)
class MethodSpec:
    """A registered method: its factory and what it needs.

    Attributes:
        factory: (checkpoint, options, device) -> the built method.
        default_model: () -> the model file loaded when no checkpoint is given; None for a
            method that loads none.
        devices: the ``torch.device`` types it runs on.
    """

    factory: MethodFactory
    default_model: Callable[[], Path] | None = None
    devices: tuple[str, ...] = ("cpu",)


METHODS: dict[str, MethodSpec] = {}


def register_method(
    name: str,
    *,
    default_model: Callable[[], Path] | None = None,
    devices: tuple[str, ...] = ("cpu",),
) -> Callable[[MethodFactory], MethodFactory]:
    """Decorator adding a method factory to ``METHODS`` under ``name`` (see ``MethodSpec``)."""

    def add(factory: MethodFactory) -> MethodFactory:
        if name in METHODS:
            raise ValueError(f"method {name!r} is registered twice")
        METHODS[name] = MethodSpec(factory, default_model, devices)
        return factory

    return add


def _spec(name: str) -> MethodSpec:
    try:
        return METHODS[name]
    except KeyError:
        raise StarError(f"unknown method {name!r}; known: {', '.join(method_names())}") from None


def default_checkpoint(name: str) -> Path | None:
    """The model file method ``name`` loads when given none (None: it loads no model).

    Raises:
        StarError: for an unknown name.
    """
    default_model = _spec(name).default_model
    return None if default_model is None else default_model()


def method_names() -> list[str]:
    """The registered method names, sorted."""
    return sorted(METHODS)


def build_method(
    name: str,
    checkpoint: str | os.PathLike | None = None,
    options: Mapping[str, object] | None = None,
    device: torch.device | str = "cpu",
) -> RetargetMethod:
    """Build the method called ``name`` once, to call per clip.

    Args:
        name: a registered method ("copy", "optimize", "star", "star_optimize", ...).
        checkpoint: a trained model file, for the methods that use one.
        options: method settings by name, e.g. ``{"lambda_lp": "30"}`` for "optimize".
        device: where the method runs (CPU by default).
    Returns:
        request -> Q_B.
    Raises:
        StarError: for an unknown name (listing the known ones), an unknown option, a
            checkpoint the method cannot use or a device it does not run on.
    """
    spec, device = _spec(name), torch.device(device)
    if device.type not in spec.devices:
        raise StarError(f"method {name!r} runs on {' or '.join(spec.devices)}, not {device}")
    return spec.factory(checkpoint, dict(options or {}), device)


@register_method("copy", devices=("cpu", "cuda"))
def build_copy(
    checkpoint: str | os.PathLike | None, options: Mapping[str, object], device: torch.device
) -> RetargetMethod:
    """Copy: Q_B = Q_A (the target moves its joints exactly as the source does)."""
    if options:
        raise StarError(f"method 'copy' takes no options, got {', '.join(options)}")

    def copy_rotations(request: RetargetRequest) -> Tensor:
        return request.source.rotations.clone()

    return copy_rotations
