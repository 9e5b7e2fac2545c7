"""L_all: the weighted sum of the retargeting losses (paper Eq. 2, Decision 7).

One function for every caller: the training loop and the test-time optimisation both build
their objective here, so a term means the same thing in both and is weighted by the same
``LossConfig.lambda_*``. A term whose λ is 0 is not computed.

Inputs are batched: B items of T frames; Q_A on gamma_A is the source, Q_B on gamma_B the
prediction. L_lp needs the target meshes, which may differ per item: ``PenetrationGroup``
holds the items posed on one mesh.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import torch
from torch import Tensor

from ..core import CANONICAL_PARENTS
from ..geometry import forward_kinematics
from .config import LossConfig
from .kinematic import (
    constraint_loss,
    default_joint_weights,
    joint_vector_loss,
    reconstruction_loss,
    twist_loss,
)
from .penetration import GlobalPose, LimbSamples, limb_penetration_loss
from .temporal import smoothness_loss, temporal_consistency_loss

__all__ = ["PenetrationGroup", "TERMS", "retarget_loss"]

TERMS: tuple[str, ...] = ("rec", "con", "lp", "tc", "t", "j", "twist")
"""The terms of L_all by short name; ``LossConfig.lambda_<name>`` weighs each."""


@dataclass(frozen=True, eq=False)
class PenetrationGroup:
    """The items of a batch posed on one target mesh, for L_lp (Decision 4).

    Attributes:
        items: (n,) int64 batch indices of the items on this mesh.
        mesh_offsets: (22, 3) the mesh's bind skeleton offsets, cm (Decision 4: the npz
            skeleton).
        samples: the mesh's ``LimbSamples``.
        reference_idx: optional assignment (``nearest_references``) of the posed frames,
            (n, T, Nq), or (n, F, Nq) with ``frames``; None searches the exact nearest
            references.
        frames: optional (n, F) int64 frames of each item on which L_lp is measured: a
            uniform sample of frames gives an unbiased estimate of the per-frame mean at
            F / T of the cost (training); None measures every frame.
    """

    items: Tensor
    mesh_offsets: Tensor
    samples: LimbSamples
    reference_idx: Tensor | None = None
    frames: Tensor | None = None


def _batched(offsets: Tensor, like: Tensor) -> Tensor:
    """(22, 3) or (B, 22, 3) offsets as (B, 1, 22, 3), broadcasting over frames."""
    return offsets.expand(like.shape[:1] + offsets.shape[-2:]).unsqueeze(1)


def _penetration_term(
    config: LossConfig, q_b: Tensor, mask: Tensor, groups: Sequence[PenetrationGroup]
) -> Tensor:
    """L_lp over the groups, each weighted by its share of the batch's valid frames."""
    total_frames = mask.sum().clamp_min(1.0)
    posed, masks, shares = [], [], []
    for group in groups:
        rotations, group_mask = q_b[group.items], mask[group.items]
        shares.append(group_mask.sum() / total_frames)
        if group.frames is not None:
            rotations = rotations.gather(1, group.frames[..., None, None].expand(-1, -1, 22, 4))
            group_mask = group_mask.gather(1, group.frames)
        posed.append(rotations)
        masks.append(group_mask)
    # One FK for every group's items on its own mesh skeleton: per item the same products as
    # one call per group (bit for bit), in a few large ops instead of many small ones.
    poses: list[GlobalPose | None] = [None] * len(groups)
    if len({p.shape[1] for p in posed}) == 1:
        offsets = torch.cat([g.mesh_offsets.expand(len(g.items), -1, -1) for g in groups])
        rotations, positions = forward_kinematics(
            torch.cat(posed), offsets[:, None], CANONICAL_PARENTS
        )
        sizes = [len(g.items) for g in groups]
        poses = list(zip(rotations.split(sizes), positions.split(sizes), strict=True))
    lp = q_b.new_zeros(())
    for group, rotations, frames_mask, pose, share in zip(
        groups, posed, masks, poses, shares, strict=True
    ):
        loss = limb_penetration_loss(
            rotations,
            group.mesh_offsets,
            CANONICAL_PARENTS,
            group.samples,
            group.reference_idx,
            frames_mask,
            config.lp_max_depth_cm,
            global_pose=pose,
        )
        lp = lp + loss * share
    return lp


def retarget_loss(
    config: LossConfig,
    q_b: Tensor,
    q_a: Tensor,
    offsets_b: Tensor,
    offsets_a: Tensor,
    source_positions: Tensor,
    penetration: Sequence[PenetrationGroup] = (),
    mask: Tensor | None = None,
    is_self: Tensor | None = None,
) -> tuple[Tensor, dict[str, Tensor]]:
    """L_all = Σ λ_term · term over ``TERMS`` (Decision 7's normalisations).

    Args:
        config: the λ weights, twist limit, joint weights and L_lp depth cap.
        q_b: (B, T, 22, 4) predicted local rotations Q_B.
        q_a: (B, T, 22, 4) source local rotations Q_A.
        offsets_b: (22, 3) or (B, 22, 3) gamma_B, cm.
        offsets_a: (22, 3) or (B, 22, 3) gamma_A, cm.
        source_positions: (B, T, 22, 3) the source's local joint positions X_A, cm.
        penetration: L_lp groups; items in no group add no penetration (Decision 7:
            mesh-less self pairs), and L_lp is normalised by all valid frames.
        mask: optional (B, T) frame weights, 1 valid, 0 padded.
        is_self: optional (B,) bool, items with B = A. With λ_rec > 0 (the `paper` preset)
            L_rec applies to them and L_con to the others; otherwise L_con to all.
    Returns:
        The total, and each computed term unweighted (tensors with their graphs).
    Raises:
        ValueError: if λ_sdf > 0 (L_sdf needs whole meshes: ``losses.sdf_loss``).
    """
    if config.lambda_sdf:
        raise ValueError("retarget_loss does not compute L_sdf; call losses.sdf_loss")
    weights = default_joint_weights(config.attention_weight, q_b.dtype, q_b.device)
    frames = torch.ones(q_b.shape[:2], dtype=q_b.dtype, device=q_b.device)
    mask = frames if mask is None else mask.to(q_b.dtype)
    terms: dict[str, Tensor] = {}

    rotations_b, positions_b = forward_kinematics(q_b, _batched(offsets_b, q_b), CANONICAL_PARENTS)
    if config.lambda_con or config.lambda_rec:
        with torch.no_grad():
            _, copy_positions = forward_kinematics(q_a, _batched(offsets_b, q_a), CANONICAL_PARENTS)
        con_mask = mask
        if config.lambda_rec and is_self is not None:
            self_mask = mask * is_self.to(mask.dtype)[:, None]
            con_mask = mask - self_mask
            terms["rec"] = reconstruction_loss(positions_b, source_positions, weights, self_mask)
        if config.lambda_con:
            terms["con"] = constraint_loss(positions_b, copy_positions, q_b, q_a, weights, con_mask)
    if config.lambda_tc:
        terms["tc"] = temporal_consistency_loss(positions_b, source_positions, weights, mask)
    if config.lambda_t:
        terms["t"] = smoothness_loss(positions_b, source_positions, weights, mask)
    if config.lambda_j:
        with torch.no_grad():
            rotations_a, _ = forward_kinematics(q_a, _batched(offsets_a, q_a), CANONICAL_PARENTS)
        terms["j"] = joint_vector_loss(rotations_b, rotations_a, weights, mask)
    if config.lambda_twist:
        terms["twist"] = twist_loss(q_b, math.radians(config.twist_limit_deg), mask)
    if config.lambda_lp and penetration:
        terms["lp"] = _penetration_term(config, q_b, mask, penetration)
    total = sum((config.weight(name) * value for name, value in terms.items()), q_b.new_zeros(()))
    return total, terms
