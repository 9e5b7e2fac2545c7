"""Evaluation metrics of Decision 5: tensors in, tensors out (import geometry only)."""

from .contacts import FootContacts, foot_contacts
from .curvature import curvature, joint_curvature
from .feet import floor_float, floor_penetration, foot_skate
from .penetration import LimbGroup, penetration_counts, penetration_mask, penetration_rate
from .positions import mse, mse_sq

__all__ = [
    "FootContacts",
    "LimbGroup",
    "curvature",
    "floor_float",
    "floor_penetration",
    "foot_contacts",
    "foot_skate",
    "joint_curvature",
    "mse",
    "mse_sq",
    "penetration_counts",
    "penetration_mask",
    "penetration_rate",
]
