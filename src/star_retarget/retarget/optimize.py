"""Test-time optimisation: fit the limb residuals of one clip with the training losses.

Q_B = Q_S ⊗ ΔQ on the 10 limb joints of Decision 3 (the other 12 keep Q_A exactly), where
Q_S is the warm start: Copy (Q_A) for ``optimize``, the network's output for
``star_optimize``. ΔQ is the exponential of an axis-angle residual that is smooth in time by
construction: a uniform cubic B-spline with ``knots_per_120_frames`` control points per 120
frames. Free per-frame residuals jitter (issue 6: a probe on Ortiz -> Mousey "Angry" reached
Pen 0.06 x Copy but Curv x4), a spline cannot.

The objective is L_all of the training losses on this one clip (``losses.retarget_loss``,
Decisions 4, 7, 8, 11): λ_lp L_lp + λ_tc L_tc + λ_con L_con + λ_j L_j, minimised by Adam until
the relative improvement over ``patience`` steps falls below ``tolerance`` or ``steps`` run
out. The nearest reference of every limb query is searched exactly every ``refresh_every``
steps (``losses.nearest_references``) and kept in between. With ``lp_frames``, each step
measures L_lp on that many frames of the window drawn anew (``PenetrationGroup.frames``, as in
training): an unbiased estimate of the per-frame mean for a fraction of its cost, so more
steps fit in the same time (``star_optimize``'s default).

Why the depth cap (``lp_max_depth_cm``, not in [C]). With Eq. 7's plain ReLU(phi), optimize
made penetration *worse* on ordinary clips of thin characters (issue 13: Kaya "Baseball
Pitching" frames 120-239 onto Sporty_Granny, Pen 2.03 % -> 3.24 %). There the pitching arm
passes through the chest for 8 frames, 7.9 cm deep on average (its right-arm penetration sum
is 13,008 cm over 1,642 inside vertices). A vertex that deep has its nearest surface point
anywhere, often on the far side, so the gradient of its depth points through the body; the
spline carries that push to the neighbouring frames, where the arm was outside, and the arm
is dragged in: 3,892 right-arm vertices inside after optimizing (L_lp alone: 2,790, so the
cause is L_lp itself, not L_con holding the joints near Copy). Counting a vertex deeper than
the cap as the cap (no gradient) leaves such crossings to the guard below and fixes what can
be fixed locally: 3 cm gives 1,603 there, and Pen 1.94 %.

Why a relative L_lp weight (``lp_relative_power``, not in [C]; ``star_optimize``'s default).
Pen is judged as a ratio to Copy's, window by window and pooled, but one λ_lp weighs a
centimetre of depth the same in every window. A window that starts deep in the body then
spends the most MSE_lc on Pen it can spare, while an ordinary window with a little
penetration hardly moves: on the 10 most penetrating clips of ``optimize_clips.py`` the
network's start has L_lp 0.09-0.39 cm, on the ordinary windows of ``star evaluate
--max-pairs 2`` 0.007-0.35 (median 0.07). With the power p, a window's λ_lp is λ_lp ·
(lp_reference_cm / L0)^p, L0 the start's L_lp on every frame: at p = 1 the objective weighs
L_lp / L0, the fraction of the start's penetration that is left. docs/methods.md: what it
buys on both sets and on a held-out one.

The contact term (``lambda_sc``, ``contact_goal``; off by default). Penetration losses push
surfaces apart, so a clap can open up or a hand on the hip float. With ``lambda_sc`` > 0 the
source's self-contacts (``metrics.self_contacts``, on its mesh or a proxy body) are measured
per frame, and for each (frame, pair) in contact the target's closest two vertices of the pair
are pulled to within ``contact_goal`` x the target's contact threshold (``losses.contact``),
searched again with the nearest references. It keeps contacts and costs Pen
(docs/contacts.md measures both on the benchmark's windows with a hand contact).

The guard. The loss counts depths of sampled vertices; the metric counts all vertices
inside. After the fit, each window's Pen (the metric exactly, ``PenetrationScorer``) is
compared with Copy's: the result is the last iterate (of the snapshots kept at every
reference refresh) whose Pen is not above Copy's on that window, else the warm start if it
is not, else Copy. A clip of one window (every benchmark window) is returned exactly as the
guard scored it, so its Pen is never above Copy's. A long clip's windows are guarded before
they are cross-faded, and the blend of two windows' residuals in an overlap is not scored.

Long clips are fitted window by window (``window_frames``, overlapping by ``overlap_frames``,
residuals cross-faded in the overlap): cost and memory are linear in the clip's length.
"""

from __future__ import annotations

import dataclasses
import logging
import math
import os
import time
from collections.abc import Mapping
from dataclasses import dataclass

import torch
from torch import Tensor
from tqdm.auto import tqdm

from ..config import config_from_dict
from ..core import LIMB_JOINTS, Skeleton
from ..data.scoring import PenetrationScorer, PenetrationScorers
from ..data.self_contacts import ContactBodies, ContactBody, clip_self_contacts
from ..geometry import quat_mul
from ..geometry.representation import height_cm
from ..geometry.windows import join_windows, window_spans
from ..losses import (
    LossConfig,
    PenetrationGroup,
    contact_events,
    limb_penetration_loss,
    nearest_references,
    retarget_loss,
    sample_limb_vertices,
    self_contact_loss,
)
from ..metrics.self_contacts import CONTACT_FRACTION
from .guard import guard_window
from .methods import RetargetMethod, RetargetRequest, register_method

__all__ = [
    "OptimizeConfig",
    "optimize_rotations",
    "spline_basis",
]

log = logging.getLogger(__name__)

# Bounds of the relative L_lp weight's factor: a window with next to no penetration at the
# start would otherwise get an unbounded λ_lp from a loss of a few vertices.
LP_WEIGHT_RANGE = (0.125, 8.0)


@dataclass(frozen=True)
class OptimizeConfig:
    """Settings of the test-time optimisation; the loss weights trade Pen against MSE_lc/Curv."""

    steps: int = 100  # Adam steps at most, per window
    lr: float = 0.01
    knots_per_120_frames: int = 16  # B-spline control points per 120 frames
    # Limb penetration L_lp (cm). The trade-off curve is measured by
    # benchmarks/optimize_clips.py --sweep (docs/methods.md).
    lambda_lp: float = 10.0
    lambda_tc: float = 1.0  # temporal consistency L_tc
    lambda_con: float = 0.05  # constraint L_con to the anchor (cm² + quaternion term)
    anchor: str = "copy"  # what L_con holds the result near: "copy" (Q_A) or "start" (Q_S)
    lambda_j: float = 0.0  # joint orientation L_j
    # Self-contact L_sc (cm, ``losses.contact``): where the source's parts touch, the
    # target's are pulled to within contact_goal x the contact threshold (module docstring);
    # a source without contacts adds nothing.
    lambda_sc: float = 0.0
    contact_goal: float = 0.9
    lp_max_depth_cm: float = 3.0  # depth cap of L_lp (module docstring)
    num_query: int = 300  # N_l limb query vertices per limb (Decision 4, code preset)
    num_reference: int = 4000  # N_l^r reference vertices per limb
    # L_lp on this many frames of the window per step, drawn anew each step (None: every
    # frame; training's ``lp_frames``): an unbiased estimate of its per-frame mean at a
    # fraction of its cost. The early stop then reads a noisy loss; star_optimize runs a fixed
    # number of steps.
    lp_frames: int | None = None
    refresh_every: int = 10  # steps between exact nearest-reference searches (and snapshots)
    window_frames: int = 120  # fitted at once; also the L_tc window (Decision 12 windowing)
    overlap_frames: int = 20  # shared by consecutive windows of a long clip, cross-faded
    tolerance: float = 1e-3  # stop when the loss improves less than this fraction ...
    patience: int = 10  # ... over this many steps
    min_steps: int = 30  # never stop before (the first steps move slowly from the start)
    # λ_lp of each window times (lp_reference_cm / L0)^lp_relative_power, L0 the warm start's
    # L_lp on every frame, the factor clamped to LP_WEIGHT_RANGE (module docstring); 0: λ_lp.
    lp_relative_power: float = 0.0
    lp_reference_cm: float = 0.1
    guard: bool = True  # never return a window whose Pen is above Copy's (module docstring)
    seed: int = 0  # of the vertex draw

    def __post_init__(self) -> None:
        for name in ("steps", "knots_per_120_frames", "num_query", "num_reference"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name} must be >= 1, got {getattr(self, name)}")
        if self.lp_frames is not None and self.lp_frames < 1:
            raise ValueError(f"lp_frames must be >= 1 or null (every frame), got {self.lp_frames}")
        if self.refresh_every < 1 or self.patience < 1 or self.window_frames < 3:
            raise ValueError("refresh_every, patience must be >= 1 and window_frames >= 3")
        if not 0 <= self.overlap_frames < self.window_frames // 2:
            raise ValueError("overlap_frames must be in [0, window_frames / 2)")
        if min(self.lambda_lp, self.lambda_tc, self.lambda_con, self.lambda_j, self.lr) < 0:
            raise ValueError("loss weights and lr must be >= 0")
        if self.lambda_sc < 0 or not 0 < self.contact_goal <= 1:
            raise ValueError("lambda_sc must be >= 0 and contact_goal in (0, 1]")
        if self.anchor not in ("copy", "start"):
            raise ValueError(f"anchor must be 'copy' or 'start', got {self.anchor!r}")
        if not self.lp_max_depth_cm > 0:
            raise ValueError(f"lp_max_depth_cm must be > 0, got {self.lp_max_depth_cm}")
        if self.lp_relative_power < 0 or not self.lp_reference_cm > 0:
            raise ValueError("lp_relative_power must be >= 0 and lp_reference_cm > 0")

    @classmethod
    def from_options(
        cls, options: Mapping[str, object], source: str = "--option"
    ) -> OptimizeConfig:
        """A config from settings by name; strings (command-line values) are converted.

        Raises:
            StarInputError: for an unknown key (with a suggestion), a value of the wrong
                type, a non-finite number or a value out of range, naming ``source``.
        """
        return config_from_dict(cls, options, source)

    def lp_weight(self, start_lp: float) -> float:
        """λ_lp of a window whose warm start has L_lp ``start_lp`` (cm, every frame)."""
        if not self.lp_relative_power:
            return self.lambda_lp
        low, high = LP_WEIGHT_RANGE
        factor = (self.lp_reference_cm / max(start_lp, 1e-6)) ** self.lp_relative_power
        return self.lambda_lp * min(max(factor, low), high)

    def loss_config(self) -> LossConfig:
        """The ``LossConfig`` of the objective: these λ, no twist, reconstruction or SDF."""
        return LossConfig(
            lambda_rec=0.0,
            lambda_con=self.lambda_con,
            lambda_lp=self.lambda_lp,
            lambda_tc=self.lambda_tc,
            lambda_t=0.0,
            lambda_j=self.lambda_j,
            lambda_twist=0.0,
            lambda_sdf=0.0,
            num_limb_vertices=self.num_query,
            num_reference_vertices=self.num_reference,
            lp_max_depth_cm=self.lp_max_depth_cm,
        )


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


def optimize_rotations(
    request: RetargetRequest,
    config: OptimizeConfig | None = None,
    start: Tensor | None = None,
    scorer: PenetrationScorer | None = None,
    bodies: ContactBodies | None = None,
) -> Tensor:
    """Q_B of one clip by test-time optimisation of a time-smooth limb residual.

    Args:
        request: the source clip, the target character and gamma_B (``RetargetRequest``).
        config: settings; ``OptimizeConfig()`` by default.
        start: optional (T, 22, 4) warm start Q_S (e.g. the network's Q_B); Copy when None.
            Only its limb joints are used: the other joints keep Q_A.
        scorer: the target's ``PenetrationScorer`` for the guard (built here when None; a
            built method passes its cached one).
        bodies: a cache of the characters' ``ContactBody`` for L_sc (a built method's).
    Returns:
        (T, 22, 4) Q_B, float64 like the source, detached.
    """
    config = config or OptimizeConfig()
    q_a = request.source.rotations
    q_start = q_a.clone()
    if start is not None:
        limbs = list(LIMB_JOINTS)
        q_start[:, limbs] = start.to(q_a)[:, limbs]
    spans = window_spans(q_a.shape[0], config.window_frames, config.overlap_frames)
    if config.guard and scorer is None:
        scorer = PenetrationScorer(request.target_character)
    bodies = bodies or ContactBodies()
    contacts = _source_contacts(request, bodies) if config.lambda_sc else None
    target_body = None if contacts is None else bodies(request.target_character)
    fitted = []
    began = time.perf_counter()
    bar = tqdm(total=len(spans) * config.steps, desc="optimize", unit="step", disable=None)
    for i, (first, stop) in enumerate(spans):
        events = None if target_body is None else _window_events(contacts[first:stop], target_body)
        fitted.append(_fit_window(request, config, q_start, first, stop, scorer, events, bar))
        if len(spans) > 1:
            elapsed = time.perf_counter() - began
            log.info(
                "optimize: window %d/%d (frames %d-%d) done, %.0f s elapsed, ETA %.0f s",
                i + 1, len(spans), first, stop - 1, elapsed,
                elapsed / (i + 1) * (len(spans) - i - 1),
            )  # fmt: skip
    bar.close()
    return join_windows(q_start, spans, fitted).detach()


def _fit_window(
    request: RetargetRequest,
    config: OptimizeConfig,
    q_start_clip: Tensor,
    first: int,
    stop: int,
    scorer: PenetrationScorer | None,
    contacts: tuple[ContactBody, list[tuple[Tensor, Tensor, Tensor]]] | None,
    bar: tqdm,
) -> Tensor:
    """(W, 22, 4) Q_B of frames [first, stop), float64, guarded (module docstring); with
    ``contacts``, the target's contact body and the window's source contacts for L_sc."""
    dtype = torch.float32  # enough for a loss; the guard and metrics use their own precision
    frames = slice(first, stop)
    source = request.source
    q_a = source.rotations[frames].to(dtype)  # (W, 22, 4)
    q_start = q_start_clip[frames].to(dtype)
    num_frames = q_a.shape[0]
    target = request.target_character
    gamma_b = request.target_offsets.to(dtype)
    mesh_offsets = torch.tensor(target.skeleton.offsets_cm, dtype=dtype)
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
    losses = config.loss_config()
    source_positions = source.local_positions[frames].to(dtype)[None]
    source_offsets = source.offsets.to(dtype)
    limbs = list(LIMB_JOINTS)
    q_anchor = q_start if config.anchor == "start" else q_a
    basis = spline_basis(
        num_frames, max(4, math.ceil(config.knots_per_120_frames * num_frames / 120)), dtype
    )
    knots = torch.zeros(basis.shape[1], len(limbs), 3, dtype=dtype, requires_grad=True)
    optimizer = torch.optim.Adam([knots], lr=config.lr)

    def pose(knots: Tensor) -> Tensor:
        residual = _exp_map(torch.einsum("tk,kjc->tjc", basis, knots))  # (W, 10, 4)
        q_b = q_a.clone()
        q_b[:, limbs] = quat_mul(q_start[:, limbs], residual)
        return q_b

    # h_B of gamma_B: the size the target's contacts are judged at.
    target_size_cm = float(height_cm(request.target_offsets.detach().to(torch.float64)))
    contact_goal_cm = config.contact_goal * CONTACT_FRACTION * target_size_cm
    events = None  # the closest vertices of the source's contacts, searched with the references
    reference_idx = None
    frame_draw = torch.Generator().manual_seed(config.seed)  # of the L_lp frames, per step
    items = torch.zeros(1, dtype=torch.int64)
    snapshots: list[Tensor] = []
    history: list[float] = []
    for step in range(config.steps):
        q_b = pose(knots)
        if reference_idx is None or step % config.refresh_every == 0:
            snapshots.append(knots.detach().clone())
            reference_idx = nearest_references(
                q_b.detach(), mesh_offsets, target.skeleton.parents, samples
            )[None]  # (1, W, Nq)
            if step == 0 and config.lp_relative_power:
                with torch.no_grad():  # L_lp of the start on every frame, unweighted
                    start_lp = limb_penetration_loss(
                        q_b[None], mesh_offsets, target.skeleton.parents, samples,
                        reference_idx, max_depth_cm=config.lp_max_depth_cm,
                    ).item()  # fmt: skip
                losses = dataclasses.replace(losses, lambda_lp=config.lp_weight(start_lp))
                log.debug("optimize: start L_lp %.4f cm, λ_lp %.2f", start_lp, losses.lambda_lp)
        if config.lp_frames is not None and config.lp_frames < num_frames:
            drawn = torch.randperm(num_frames, generator=frame_draw)[: config.lp_frames]
            group = PenetrationGroup(
                items, mesh_offsets, samples, reference_idx[:, drawn], drawn[None]
            )
        else:
            group = PenetrationGroup(items, mesh_offsets, samples, reference_idx)
        loss, terms = retarget_loss(
            losses, q_b[None], q_anchor[None], gamma_b, source_offsets, source_positions, [group]
        )
        if contacts is not None:
            body, touching = contacts
            if events is None or step % config.refresh_every == 0:
                events = contact_events(body.pose(q_b.detach(), gamma_b), touching)
            posed = body.pose(q_b, gamma_b, events.vertices)
            terms["sc"] = self_contact_loss(posed, events, contact_goal_cm)
            loss = loss + config.lambda_sc * terms["sc"]
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
        history.append(loss.item())
        bar.update()
        bar.set_postfix(  # L_lp is absent with lambda_lp = 0
            loss=f"{history[-1]:.4f}", lp=f"{terms['lp'].item():.4f}" if "lp" in terms else "-"
        )
        if len(history) > max(config.patience, config.min_steps):
            before = history[-config.patience - 1]
            if before - history[-1] < config.tolerance * abs(before):
                log.debug("optimize: converged after %d steps (loss %.5f)", step + 1, history[-1])
                bar.update(config.steps - step - 1)
                break
    snapshots.append(knots.detach().clone())
    q_copy = source.rotations[frames]
    candidates = []
    with torch.no_grad():
        for k in reversed(snapshots):  # Q_A exactly off the limbs, the fit's limbs on them
            q_b = q_copy.clone()
            q_b[:, limbs] = pose(k)[:, limbs].to(q_b)
            candidates.append(q_b)
    if scorer is None:
        return candidates[0]
    return guard_window(candidates, q_copy.clone(), request.target_offsets, scorer)


def _source_contacts(request: RetargetRequest, bodies: ContactBodies) -> Tensor | None:
    """(T, P) bool: which ``CONTACT_PAIRS`` touch on the source in each frame, on its mesh
    (or a proxy body without one); None if none ever does."""
    source = request.source
    skeleton = Skeleton.canonical(source.offsets.detach().to(torch.float64).numpy())
    character = request.source_character
    # A proxy body is new for every clip: cached, a batch of mesh-less clips would pile them up.
    cache = None if character is None else bodies
    distances = clip_self_contacts(source.rotations.detach(), skeleton, character, cache)
    touching = distances <= CONTACT_FRACTION * source.height_cm  # NaN: not measurable
    return touching if bool(touching.any()) else None


def _window_events(
    contacts: Tensor, body: ContactBody
) -> tuple[ContactBody, list[tuple[Tensor, Tensor, Tensor]]] | None:
    """``body`` and, per pair the target can measure, (the window's frames where the source
    touches, the pair's two surfaces) from (W, P) bool ``contacts``; None where there is none."""
    touching = [
        (torch.nonzero(contacts[:, p]).flatten(), surfaces.fine_a, surfaces.fine_b)
        for p, surfaces in enumerate(body.surfaces)
        if surfaces is not None and bool(contacts[:, p].any())
    ]
    return (body, touching) if touching else None


def _check_no_checkpoint(name: str, checkpoint: str | os.PathLike | None) -> None:
    if checkpoint is not None:
        log.warning("method %r uses no checkpoint; %s is ignored", name, checkpoint)


@register_method("optimize")
def build_optimize(
    checkpoint: str | os.PathLike | None, options: Mapping[str, object], device: torch.device
) -> RetargetMethod:
    """Test-time optimisation from Copy; ``options`` are ``OptimizeConfig`` fields."""
    _check_no_checkpoint("optimize", checkpoint)
    config = OptimizeConfig.from_options(options)
    scorers, bodies = PenetrationScorers(), ContactBodies()

    def run(request: RetargetRequest) -> Tensor:
        scorer = request.target_scorer(scorers) if config.guard else None
        return optimize_rotations(request, config, scorer=scorer, bodies=bodies)

    return run
