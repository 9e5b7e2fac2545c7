"""Evaluation metrics of Decision 5: tensors in, tensors out (import geometry only)."""

from .curvature import curvature, joint_curvature
from .penetration import LimbGroup, penetration_counts, penetration_mask, penetration_rate
from .positions import mse, mse_sq

__all__ = [
    "LimbGroup",
    "curvature",
    "joint_curvature",
    "mse",
    "mse_sq",
    "penetration_counts",
    "penetration_mask",
    "penetration_rate",
]
