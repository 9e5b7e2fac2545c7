"""Sane-size limits shared by the readers, so that a finite but absurd number is refused.

A coordinate of 1e308 cm is finite, yet a bone length built from it overflows to infinity
(a height of ``Infinity`` is not even valid JSON). No character or capture volume comes near
``MAX_ABS_CM`` (100 km), so anything beyond it is a broken file, not a big scene.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import StarInputError

__all__ = ["MAX_ABS_CM", "check_finite_cm"]

MAX_ABS_CM = 1e7


def check_finite_cm(source: Path, what: str, values: np.ndarray) -> None:
    """Refuse non-finite values, or values beyond ±``MAX_ABS_CM``, in a cm array.

    Args:
        source: the file, for the message.
        what: the field, e.g. "skeleton" or "OFFSET of joint 'Hips'".
        values: any-shape float array, cm.
    Raises:
        StarInputError: naming ``what`` and the first bad value.
    """
    with np.errstate(invalid="ignore"):
        bad = ~(np.abs(values) <= MAX_ABS_CM)  # NaN compares False, so it is bad too
    if bad.any():
        value = values[tuple(np.argwhere(bad)[0])]
        raise StarInputError(source, f"{what}: value {value:g} is not within ±{MAX_ABS_CM:g} cm")
