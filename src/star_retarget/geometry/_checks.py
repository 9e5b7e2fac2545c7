"""Shape checks shared by the geometry kernels."""

from __future__ import annotations

import numpy as np
import torch
from torch import Tensor


def check_last_dims(name: str, tensor: Tensor, dims: tuple[int, ...]) -> None:
    """Raise ``ValueError`` unless ``tensor`` ends in ``dims``.

    Example message: ``q must have shape (..., 4), got (120, 22, 3)``.
    """
    if tuple(tensor.shape[tensor.ndim - len(dims) :]) != dims or tensor.ndim < len(dims):
        want = ", ".join(["..."] + [str(d) for d in dims])
        raise ValueError(f"{name} must have shape ({want}), got {tuple(tensor.shape)}")


def broadcast_shapes(*shapes: tuple[int, ...]) -> torch.Size:
    """``torch.broadcast_shapes`` without its first call's import of ``torch.fx``, which every
    process that poses a skeleton paid at start-up (docs/results/speed.md, CLI start-up).

    Raises:
        ValueError: if the shapes do not broadcast.
    """
    return torch.Size(np.broadcast_shapes(*shapes))
