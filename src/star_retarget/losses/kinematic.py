"""Pose losses: reconstruction L_rec, constraint L_con, joint orientation L_j, twist.

Common normalisation of [C] (Decision 7): a sum over frames, coordinates and joints of
squared errors, joints weighted by ``joint_weights`` (Decision 7: ×2 on shins, feet, upper
arms and forearms), divided by the number of valid frames N_frames = max(Σ mask, 1).
Positions in cm, quaternions raw (w, x, y, z). The λ weights are applied by the caller
(``LossConfig``).
"""

from __future__ import annotations

import math

import torch
from torch import Tensor

from ..core import ATTENTION_JOINTS
from ..geometry import joint_vectors, quat_normalize

__all__ = [
    "ATTENTION_JOINTS",
    "default_joint_weights",
    "reconstruction_loss",
    "constraint_loss",
    "joint_vector_loss",
    "twist_loss",
]


def default_joint_weights(
    attention_weight: float = 2.0,
    dtype: torch.dtype = torch.float32,
    device: torch.device | str | None = None,
) -> Tensor:
    """(22,) canonical joint weights of Decision 7: ``attention_weight`` on ATTENTION_JOINTS."""
    weights = torch.ones(22, dtype=dtype, device=device)
    weights[list(ATTENTION_JOINTS)] = attention_weight
    return weights


def _weighted_frame_mean(per_joint: Tensor, joint_weights: Tensor, mask: Tensor | None) -> Tensor:
    """Σ_{frames, j} w_j · per_joint / N_frames for (..., J) per-frame, per-joint errors."""
    per_frame = (per_joint * joint_weights).sum(-1)  # (...)
    if mask is None:
        return per_frame.sum() / max(per_frame.numel(), 1)
    return (per_frame * mask).sum() / mask.sum().clamp_min(1.0)


def reconstruction_loss(
    positions: Tensor,
    target_positions: Tensor,
    joint_weights: Tensor,
    mask: Tensor | None = None,
) -> Tensor:
    """Σ_j w_j Σ_frames ‖p − p_target‖² / N_frames (L_rec; also L_con's position term).

    Args:
        positions: (..., J, 3) predicted joint positions, cm, e.g. FK(Q_B, γ_B).
        target_positions: (..., J, 3) the target's positions, cm.
        joint_weights: (J,) weights (``default_joint_weights``).
        mask: optional (...) frame weights, 1 valid, 0 padded.
    Returns:
        () loss, cm².
    """
    return _weighted_frame_mean(((positions - target_positions) ** 2).sum(-1), joint_weights, mask)


def constraint_loss(
    positions: Tensor,
    copy_positions: Tensor,
    rotations: Tensor,
    copy_rotations: Tensor,
    joint_weights: Tensor,
    mask: Tensor | None = None,
) -> Tensor:
    """L_con of [C] (Decision 7): position term plus raw quaternion term.

    Σ_j w_j Σ_frames ‖FK(Q_B, γ_B) − FK(Q_A, γ_B)‖² / N + Σ_j w_j Σ_frames ‖Q_B − Q_A‖² / N.

    Args:
        positions: (..., J, 3) FK(Q_B, γ_B), cm.
        copy_positions: (..., J, 3) FK(Q_A, γ_B): the source pose on the target skeleton, cm.
        rotations: (..., J, 4) Q_B local rotations.
        copy_rotations: (..., J, 4) Q_A local rotations.
        joint_weights: (J,) weights.
        mask: optional (...) frame weights.
    Returns:
        () loss (cm² plus a unitless quaternion term, as [C]).
    """
    position_term = reconstruction_loss(positions, copy_positions, joint_weights, mask)
    rotation_term = _weighted_frame_mean(
        ((rotations - copy_rotations) ** 2).sum(-1), joint_weights, mask
    )
    return position_term + rotation_term


def joint_vector_loss(
    global_rotations: Tensor,
    source_global_rotations: Tensor,
    joint_weights: Tensor,
    mask: Tensor | None = None,
) -> Tensor:
    """L_j (Eq. 14, Decision 8): Σ_k w_k Σ_frames ‖G_k^B J_k − G_k^A J_k‖² / N_frames.

    J_k = (0, 0, 1) in every joint's own frame (``geometry.joint_vectors``); G_k is the
    global rotation including joint k's own, so offsets do not matter.

    Args:
        global_rotations: (..., J, 4) global rotations of Q_B (from ``forward_kinematics``).
        source_global_rotations: (..., J, 4) global rotations of Q_A.
        joint_weights: (J,) weights.
        mask: optional (...) frame weights.
    Returns:
        () loss, unitless.
    """
    diff = joint_vectors(global_rotations) - joint_vectors(source_global_rotations)
    return _weighted_frame_mean((diff**2).sum(-1), joint_weights, mask)


def twist_loss(
    local_rotations: Tensor, limit_rad: float = math.radians(100.0), mask: Tensor | None = None
) -> Tensor:
    """L_twist of [C]/[R] (Decision 8): mean over frames and joints k ≠ 0 of ReLU(|ψ| − α)².

    ψ = atan2(2(w y − x z), w² + x² − y² − z²) of the normalised local rotation: the "y" angle
    of a yzx Euler decomposition, about the bone axis.

    Args:
        local_rotations: (..., J, 4) Q_B.
        limit_rad: α, 100° in [C].
        mask: optional (...) frame weights; the mean is over valid frames × (J − 1).
    Returns:
        () loss, rad².
    """
    w, x, y, z = quat_normalize(local_rotations[..., 1:, :]).unbind(-1)
    num = 2.0 * (w * y - x * z)
    den = w * w + x * x - y * y - z * z
    # atan2 has no gradient at (0, 0); move that point off the singularity (its ψ = 0 anyway).
    singular = (num == 0) & (den == 0)
    psi = torch.atan2(num, torch.where(singular, torch.ones_like(den), den))
    per_joint = (psi.abs() - limit_rad).relu() ** 2  # (..., J - 1)
    per_frame = per_joint.mean(-1)
    if mask is None:
        return per_frame.mean()
    return (per_frame * mask).sum() / mask.sum().clamp_min(1.0)
