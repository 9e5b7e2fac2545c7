"""Test-time optimisation: fit the limb residuals of one clip with the training losses.

Q_B = Q_A ⊗ ΔQ on the 10 limb joints of Decision 3 (the other 12 keep Q_A exactly). ΔQ is
the exponential of an axis-angle residual that is smooth in time by construction: a uniform
cubic B-spline with ``knots_per_120_frames`` control points per 120 frames. Free per-frame
residuals jitter (issue 6: a probe on Ortiz -> Mousey "Angry" reached Pen 0.06 x Copy but
Curv x4), a spline cannot. Warm start: Copy (ΔQ = identity).

The objective is the training losses on this one clip (Decisions 4, 7, 8, 11):
w_lp L_lp + w_tc L_tc + w_con L_con + w_j L_j, minimised by Adam until the relative
improvement over ``patience`` steps falls below ``tolerance`` or ``steps`` run out.

Speed: the nearest reference of every limb query is searched among all sampled references
every ``refresh_every`` steps; in between, each query keeps its reference and only that one
is skinned. A stale assignment only changes which surface point a query is compared with
for a few steps; the reported metrics always use the exact search (``metrics``).
"""

from __future__ import annotations

import dataclasses
import difflib
import logging
import math
from collections.abc import Mapping
from dataclasses import dataclass

import torch
from torch import Tensor
from tqdm.auto import tqdm

from ..core import CANONICAL_PARENTS
from ..errors import StarError
from ..geometry import forward_kinematics, quat_mul, skin
from ..geometry.nearest import nearest_neighbor_idx_kdtree
from ..geometry.representation import window_starts
from ..losses import (
    LimbSamples,
    constraint_loss,
    default_joint_weights,
    joint_vector_loss,
    sample_limb_vertices,
    temporal_consistency_loss,
)
from .methods import RetargetRequest, register_method

__all__ = ["LIMB_JOINTS", "OptimizeConfig", "optimize_rotations", "spline_basis"]

log = logging.getLogger(__name__)

# Decision 3: the joints that receive a residual (thighs, shins, clavicles, upper arms, forearms).
LIMB_JOINTS: tuple[int, ...] = (6, 7, 10, 11, 14, 15, 16, 18, 19, 20)


@dataclass(frozen=True)
class OptimizeConfig:
    """Settings of the test-time optimisation; the loss weights trade Pen against MSE_lc/Curv."""

    steps: int = 100  # Adam steps at most
    lr: float = 0.01
    knots_per_120_frames: int = 16  # B-spline control points per 120 frames
    # Limb penetration L_lp (cm). Measured on benchmarks/optimize_clips.py's 10 GT clips:
    # w_lp 5 / 10 / 30 give Pen 0.54 / 0.41 / 0.29 x Copy, MSE_lc 1.06 / 1.09 / 1.16 x Copy.
    w_lp: float = 10.0
    w_tc: float = 1.0  # temporal consistency L_tc
    w_con: float = 0.05  # constraint L_con to Copy (cm² + quaternion term)
    w_j: float = 0.0  # joint orientation L_j
    num_query: int = 300  # N_l limb query vertices per limb (Decision 4, code preset)
    num_reference: int = 4000  # N_l^r reference vertices per limb
    refresh_every: int = 10  # steps between exact nearest-reference searches
    window_frames: int = 120  # L_tc windows (Decision 12 windowing)
    tolerance: float = 1e-3  # stop when the loss improves less than this fraction ...
    patience: int = 10  # ... over this many steps
    min_steps: int = 30  # never stop before (the first steps move slowly from Copy)
    seed: int = 0  # of the vertex draw

    def __post_init__(self) -> None:
        for name in ("steps", "knots_per_120_frames", "num_query", "num_reference"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name} must be >= 1, got {getattr(self, name)}")
        if self.refresh_every < 1 or self.window_frames < 3 or self.patience < 1:
            raise ValueError("refresh_every, patience must be >= 1 and window_frames >= 3")
        if min(self.w_lp, self.w_tc, self.w_con, self.w_j, self.lr) < 0:
            raise ValueError("loss weights and lr must be >= 0")

    @classmethod
    def from_options(cls, options: Mapping[str, object]) -> OptimizeConfig:
        """A config from settings by name; strings (command-line values) are converted.

        Raises:
            StarError: for an unknown key (with a suggestion) or a value of the wrong type.
        """
        fields = {f.name: f for f in dataclasses.fields(cls)}
        values: dict[str, object] = {}
        for key, value in options.items():
            if key not in fields:
                close = difflib.get_close_matches(key, fields, n=1)
                hint = f"; did you mean {close[0]!r}?" if close else f"; known: {', '.join(fields)}"
                raise StarError(f"unknown optimize option {key!r}{hint}")
            kind = int if fields[key].type in (int, "int") else float
            try:
                values[key] = kind(value)
            except (TypeError, ValueError):
                raise StarError(
                    f"optimize option {key}: {value!r} is not {kind.__name__}"
                ) from None
            if kind is int and isinstance(value, float) and not value.is_integer():
                raise StarError(f"optimize option {key}: {value!r} is not an integer")
        try:
            return cls(**values)
        except ValueError as err:
            raise StarError(f"optimize options: {err}") from err


def spline_basis(num_frames: int, num_knots: int, dtype: torch.dtype = torch.float64) -> Tensor:
    """(T, K) uniform cubic B-spline basis: frame t's weights on the K control points.

    C2-continuous in t (continuous acceleration), so a spline residual adds no jerk; rows
    sum to 1. K >= 4.
    """
    if num_knots < 4:
        raise ValueError(f"a cubic B-spline needs >= 4 control points, got {num_knots}")
    u = torch.linspace(0.0, num_knots - 3, num_frames, dtype=dtype)
    segment = u.floor().clamp(max=num_knots - 4)
    s = u - segment
    weights = (
        torch.stack(
            ((1 - s) ** 3, 3 * s**3 - 6 * s**2 + 4, -3 * s**3 + 3 * s**2 + 3 * s + 1, s**3), dim=-1
        )
        / 6.0
    )  # (T, 4)
    basis = torch.zeros(num_frames, num_knots, dtype=dtype)
    cols = segment.to(torch.int64)[:, None] + torch.arange(4)
    return basis.scatter_(1, cols, weights)


def _exp_map(axis_angle: Tensor) -> Tensor:
    """Unit quaternions of axis-angle vectors, smooth at 0. (..., 3) -> (..., 4)."""
    # sqrt(θ² + ε²) keeps the gradient finite at θ = 0, where the optimisation starts.
    angle = torch.sqrt((axis_angle * axis_angle).sum(-1, keepdim=True) + 1e-12)
    half_sinc = 0.5 * torch.sinc(angle / (2.0 * math.pi))  # sin(θ/2) / θ
    return torch.cat((torch.cos(0.5 * angle), half_sinc * axis_angle), dim=-1)


def optimize_rotations(request: RetargetRequest, config: OptimizeConfig | None = None) -> Tensor:
    """Q_B of one clip by test-time optimisation of a time-smooth limb residual.

    Args:
        request: the source clip, the target character and gamma_B (``RetargetRequest``).
        config: settings; ``OptimizeConfig()`` by default.
    Returns:
        (T, 22, 4) Q_B, float64 like the source, detached.
    """
    config = config or OptimizeConfig()
    dtype = torch.float32  # enough for a loss; the metrics recompute everything themselves
    source = request.source
    q_a = source.rotations.to(dtype)  # (T, 22, 4)
    num_frames = q_a.shape[0]
    target = request.target_character
    gamma_b = request.target_offsets.to(dtype)
    mesh_offsets = torch.tensor(target.skeleton.offsets_cm, dtype=dtype)
    joint_weights = default_joint_weights(dtype=dtype)

    samples = sample_limb_vertices(
        target.rest_vertices_cm,
        target.rest_vertex_normals,
        target.skinning_weights,
        target.limb_vertex_idx,
        torch.Generator().manual_seed(config.seed),
        config.num_query,
        config.num_reference,
        dtype=dtype,
    )
    bind = torch.tensor(target.skeleton.rest_positions_cm, dtype=dtype)  # identity rest pose
    # Each limb's references are a block of the concatenated samples: offsets into it.
    ref_start = torch.tensor([0, *samples.reference_counts[:-1]]).cumsum(0)

    with torch.no_grad():
        copy_positions = forward_kinematics(q_a, gamma_b, CANONICAL_PARENTS)[1]
        source_rotations = forward_kinematics(q_a, source.offsets.to(dtype), CANONICAL_PARENTS)[0]
    source_positions = source.local_positions.to(dtype)
    starts = window_starts(num_frames, config.window_frames) or [0]  # short: one window
    length = min(num_frames, config.window_frames)

    def window_stack(x: Tensor) -> Tensor:  # (T, 22, 3) -> (W, length, 22, 3)
        return torch.stack([x[s : s + length] for s in starts])

    basis = spline_basis(
        num_frames,
        max(4, math.ceil(config.knots_per_120_frames * num_frames / 120)),
        dtype,
    )
    knots = torch.zeros(basis.shape[1], len(LIMB_JOINTS), 3, dtype=dtype, requires_grad=True)
    optimizer = torch.optim.Adam([knots], lr=config.lr)

    def pose(knots: Tensor) -> Tensor:
        residual = _exp_map(torch.einsum("tk,kjc->tjc", basis, knots))  # (T, 10, 4)
        q_b = q_a.clone()
        q_b[:, list(LIMB_JOINTS)] = quat_mul(q_a[:, list(LIMB_JOINTS)], residual)
        return q_b

    reference_idx = None
    history: list[float] = []
    bar = tqdm(range(config.steps), desc="optimize", unit="step", disable=None, leave=False)
    for step in bar:
        q_b = pose(knots)
        mesh_rotations, mesh_positions = forward_kinematics(q_b, mesh_offsets, CANONICAL_PARENTS)
        queries, _ = skin(
            samples.query_vertices, samples.query_weights, bind, mesh_rotations, mesh_positions
        )  # (T, Nq, 3)
        if reference_idx is None or step % config.refresh_every == 0:
            reference_idx = _nearest_references(
                samples, bind, mesh_rotations.detach(), mesh_positions.detach(), queries.detach(),
                ref_start,
            )  # fmt: skip
        with torch.no_grad():  # references and normals are constants of L_lp (Decision 4)
            references, normals = skin(
                samples.reference_vertices[reference_idx],
                samples.reference_weights[reference_idx],
                bind,
                mesh_rotations,
                mesh_positions,
                samples.reference_normals[reference_idx],
            )
        depth = ((references - queries) * normals).sum(-1)  # phi of Decision 4, (T, Nq)
        loss_lp = depth.relu().sum() / (num_frames * queries.shape[1])

        rotations_b, positions_b = forward_kinematics(q_b, gamma_b, CANONICAL_PARENTS)
        loss = config.w_lp * loss_lp
        if config.w_tc:
            loss = loss + config.w_tc * temporal_consistency_loss(
                window_stack(positions_b), window_stack(source_positions), joint_weights
            )
        if config.w_con:
            loss = loss + config.w_con * constraint_loss(
                positions_b, copy_positions, q_b, q_a, joint_weights
            )
        if config.w_j:
            loss = loss + config.w_j * joint_vector_loss(
                rotations_b, source_rotations, joint_weights
            )
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
        history.append(loss.item())
        bar.set_postfix(loss=f"{history[-1]:.4f}", lp=f"{loss_lp.item():.4f}")
        if len(history) > max(config.patience, config.min_steps):
            before = history[-config.patience - 1]
            if before - history[-1] < config.tolerance * abs(before):
                log.info("optimize: converged after %d steps (loss %.5f)", step + 1, history[-1])
                break
    bar.close()
    with torch.no_grad():
        return pose(knots).to(source.rotations.dtype)


@torch.no_grad()
def _nearest_references(
    samples: LimbSamples,
    bind: Tensor,
    rotations: Tensor,
    positions: Tensor,
    queries: Tensor,
    ref_start: Tensor,
) -> Tensor:
    """(T, Nq) index into the concatenated references of each query's nearest one of its limb."""
    references, _ = skin(
        samples.reference_vertices, samples.reference_weights, bind, rotations, positions
    )
    idx = []
    query_parts = queries.split(samples.query_counts, dim=-2)
    reference_parts = references.split(samples.reference_counts, dim=-2)
    for limb, (query, reference) in enumerate(zip(query_parts, reference_parts, strict=True)):
        idx.append(nearest_neighbor_idx_kdtree(query, reference) + ref_start[limb])
    return torch.cat(idx, dim=-1)


@register_method("optimize")
def optimize(request: RetargetRequest) -> Tensor:
    """Test-time optimisation; ``request.options`` are ``OptimizeConfig`` fields."""
    return optimize_rotations(request, OptimizeConfig.from_options(request.options))
