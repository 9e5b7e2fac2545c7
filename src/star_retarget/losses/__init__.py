"""Training losses: tensors in, tensors out (Decisions 4, 7, 8, 10, 11)."""

from .config import LossConfig, load_loss_config, loss_preset
from .contact import ContactEvents, contact_events, self_contact_loss
from .kinematic import (
    ATTENTION_JOINTS,
    constraint_loss,
    default_joint_weights,
    joint_vector_loss,
    reconstruction_loss,
    twist_loss,
)
from .penetration import (
    LimbSamples,
    limb_penetration_depths,
    limb_penetration_loss,
    nearest_references,
    sample_limb_vertices,
)
from .sdf import sdf_loss
from .temporal import smoothness_loss, temporal_consistency_loss, trajectory_scale
from .total import TERMS, PenetrationGroup, retarget_loss

__all__ = [
    "ATTENTION_JOINTS",
    "ContactEvents",
    "LimbSamples",
    "LossConfig",
    "PenetrationGroup",
    "TERMS",
    "constraint_loss",
    "contact_events",
    "default_joint_weights",
    "joint_vector_loss",
    "limb_penetration_depths",
    "limb_penetration_loss",
    "load_loss_config",
    "loss_preset",
    "nearest_references",
    "reconstruction_loss",
    "retarget_loss",
    "sample_limb_vertices",
    "sdf_loss",
    "self_contact_loss",
    "smoothness_loss",
    "temporal_consistency_loss",
    "trajectory_scale",
    "twist_loss",
]
