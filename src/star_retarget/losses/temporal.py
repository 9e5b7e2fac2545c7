"""Temporal consistency loss L_tc (Eq. 8) and plain smoothness L_t (Decision 11).

Trajectories are local joint positions (cm, no global motion) of the result (FK(Q_B, γ_B))
and the source (X_A), shape (B, T, J, 3). Each (item, joint) trajectory is divided by its own
detached isotropic scale s = longest side of its bounding box + 0.01 cm. L_tc compares the
T × T × 3 matrices of pairwise displacements m_ij = (x_j − stopgrad(x_i)) / s; L_t only the
consecutive pairs j = i + 1.
"""

from __future__ import annotations

import torch
from torch import Tensor

__all__ = ["trajectory_scale", "temporal_consistency_loss", "smoothness_loss"]

# Decision 11: added to the longest side so a still joint (the root) does not divide by 0.
_SCALE_EPS_CM = 0.01


def trajectory_scale(positions: Tensor, mask: Tensor | None = None) -> Tensor:
    """(B, 1, J, 1) detached isotropic scale of each trajectory: max side of its box + 0.01.

    Args:
        positions: (B, T, J, 3) local positions, cm.
        mask: optional (B, T) frame weights; frames with weight 0 are left out of the box.
    """
    positions = positions.detach()
    if mask is None:
        high, low = positions.amax(dim=1), positions.amin(dim=1)
    else:
        valid = (mask > 0)[..., None, None]
        high = positions.masked_fill(~valid, -torch.inf).amax(dim=1)
        low = positions.masked_fill(~valid, torch.inf).amin(dim=1)
    side = (high - low).nan_to_num(0.0, posinf=0.0, neginf=0.0).amax(dim=-1)  # (B, J)
    return (side + _SCALE_EPS_CM)[:, None, :, None]


def _check(positions: Tensor, source_positions: Tensor, joint_weights: Tensor) -> None:
    if positions.ndim != 4 or positions.shape[-1] != 3:
        raise ValueError(f"positions must have shape (B, T, J, 3), got {tuple(positions.shape)}")
    if source_positions.shape != positions.shape:
        raise ValueError(
            f"source_positions {tuple(source_positions.shape)} != positions "
            f"{tuple(positions.shape)}"
        )
    if joint_weights.shape != positions.shape[2:3]:
        raise ValueError(f"joint_weights must have shape ({positions.shape[2]},)")


def temporal_consistency_loss(
    positions: Tensor,
    source_positions: Tensor,
    joint_weights: Tensor,
    mask: Tensor | None = None,
) -> Tensor:
    """L_tc of Decision 11: Σ_k w_k Σ_{b,i,j,xyz} (m_i m_j (M_B − M_A))² / N_frames / T.

    T is the window length (the code's hard-coded 60, Decision 11). The T × T matrices are
    never formed (``_pairwise_sum``): time and memory are O(B · T · J), so any T fits.

    Args:
        positions: (B, T, J, 3) local positions of the result, cm, with gradient.
        source_positions: (B, T, J, 3) local positions of the source, cm.
        joint_weights: (J,) weights (Decision 7).
        mask: optional (B, T) frame weights (1 valid, 0 padded); N_frames = max(Σ mask, 1).
    Returns:
        () loss, unitless.
    Raises:
        ValueError: on mismatched shapes.
    """
    _check(positions, source_positions, joint_weights)
    end_b = positions / trajectory_scale(positions, mask)  # end points x_j, with gradient
    end_a = source_positions / trajectory_scale(source_positions, mask)
    # Start points x_i are detached (Decision 11).
    total = _pairwise_sum(end_b, end_b.detach(), end_a, end_a.detach(), joint_weights, mask)
    num_frames = positions.shape[1]
    valid = positions.new_tensor(positions.shape[0] * num_frames) if mask is None else mask.sum()
    return total / valid.clamp_min(1.0) / num_frames


def _pairwise_sum(
    end_b: Tensor,
    start_b: Tensor,
    end_a: Tensor,
    start_a: Tensor,
    joint_weights: Tensor,
    mask: Tensor | None,
) -> Tensor:
    """Σ_k w_k Σ_{b,i,j,xyz} (m_i m_j ((e^B_j − s^B_i) − (e^A_j − s^A_i)))², in O(T).

    With d_j = e^B_j − e^A_j, c_i = s^B_i − s^A_i, ω = m², Ω = Σ ω and μ = Σ_i ω_i c_i / Ω:

        Σ_{i,j} ω_i ω_j (d_j − c_i)² = Ω Σ_j ω_j (d_j − μ)² + Ω Σ_i ω_i (c_i − μ)²

    (expand d_j − c_i = (d_j − μ) − (c_i − μ); the cross term vanishes since
    Σ_i ω_i (c_i − μ) = 0). The value is the T × T sum's, and so is the gradient when the
    starts are detached: 2 Ω ω_j (d_j − μ) = Σ_i 2 ω_i ω_j (d_j − c_i). Centring on μ also
    keeps float32 free of the cancellation of the plain expansion.

    All inputs (B, T, J, 3) already divided by their scale; the caller detaches the starts.
    """
    d = end_b - end_a
    c = start_b - start_a
    omega = torch.ones_like(d[..., :1, :1]) if mask is None else (mask**2)[:, :, None, None]
    total_weight = omega.sum(1, keepdim=True)  # (B, 1, 1, 1)
    mu = (omega * c).sum(1, keepdim=True) / total_weight.clamp_min(torch.finfo(d.dtype).tiny)
    per_axis = total_weight[:, 0] * (omega * ((d - mu) ** 2 + (c - mu) ** 2)).sum(1)  # (B, J, 3)
    return (per_axis.sum(-1) * joint_weights).sum()


def smoothness_loss(
    positions: Tensor,
    source_positions: Tensor,
    joint_weights: Tensor,
    mask: Tensor | None = None,
) -> Tensor:
    """L_t of Decision 11: Σ_k w_k Σ_{b,t} ‖Δx^B_t / s_B − Δx^A_t / s_A‖² / N_frames.

    Δx_t = x_{t+1} − stopgrad(x_t): L_tc's expression on consecutive pairs only, start
    point detached as there, so the receptive field is the only difference.

    Args:
        positions: (B, T, J, 3) local positions of the result, cm.
        source_positions: (B, T, J, 3) local positions of the source, cm.
        joint_weights: (J,) weights.
        mask: optional (B, T) frame weights; a pair counts when both frames are valid.
    Returns:
        () loss, unitless.
    """
    _check(positions, source_positions, joint_weights)
    end_b = positions / trajectory_scale(positions, mask)
    end_a = source_positions / trajectory_scale(source_positions, mask)
    step_b = end_b[:, 1:] - end_b[:, :-1].detach()
    step_a = end_a[:, 1:] - end_a[:, :-1].detach()
    per_pair = (((step_b - step_a) ** 2).sum(-1) * joint_weights).sum(-1)  # (B, T - 1)
    if mask is None:
        return per_pair.sum() / max(positions.shape[0] * positions.shape[1], 1)
    return (per_pair * mask[:, 1:] * mask[:, :-1]).sum() / mask.sum().clamp_min(1.0)
