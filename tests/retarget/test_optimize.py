"""Test-time optimisation: the spline residual, what it may change, options, and that it helps."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
import torch
from torch.testing import assert_close

from star_retarget.core import LIMB_JOINTS
from star_retarget.data.humanoid import SLIM, STOUT, humanoid_skeleton, make_humanoid
from star_retarget.data.procedural import walk_and_clap
from star_retarget.data.self_contacts import score_motion_self_contacts
from star_retarget.errors import StarError, StarInputError
from star_retarget.geometry import axis_angle_to_quat, quat_mul
from star_retarget.geometry.posing import motion_fk, skin_character
from star_retarget.geometry.windows import cross_fade, window_spans
from star_retarget.metrics import penetration_rate
from star_retarget.retarget import retarget
from star_retarget.retarget.optimize import (
    OptimizeConfig,
    _exp_map,
    optimize_rotations,
    spline_basis,
)


def test_spline_basis_is_a_smooth_partition_of_unity() -> None:
    basis = spline_basis(120, 16)
    assert basis.shape == (120, 16)
    assert_close(basis.sum(1), torch.ones(120, dtype=torch.float64))
    assert (basis >= 0).all()
    # C2: the third difference of a cubic B-spline is bounded by its knot spacing, so the
    # second difference (acceleration) of any curve changes by O(h^3) per frame, no jumps.
    curve = basis @ torch.randn(16, generator=torch.Generator().manual_seed(0), dtype=torch.float64)
    accel = curve[2:] - 2 * curve[1:-1] + curve[:-2]
    assert (accel[1:] - accel[:-1]).abs().max() < 0.05 * curve.abs().max()
    with pytest.raises(ValueError, match=">= 4"):
        spline_basis(10, 3)


def test_exp_map_is_identity_at_zero_with_a_finite_gradient() -> None:
    zero = torch.zeros(5, 3, dtype=torch.float64, requires_grad=True)
    q = _exp_map(zero)
    assert_close(q, torch.tensor([1.0, 0, 0, 0], dtype=torch.float64).expand(5, 4))
    q[:, 1:].sum().backward()
    # d(sin(θ/2) · axis)/dr = 1/2 at 0; the 1e-12 under the sqrt shifts it by ~1e-13.
    assert_close(zero.grad, torch.full((5, 3), 0.5, dtype=torch.float64), atol=1e-9, rtol=0)
    half_turn = _exp_map(torch.tensor([[torch.pi, 0.0, 0.0]], dtype=torch.float64))
    assert_close(
        half_turn, torch.tensor([[0.0, 1.0, 0, 0]], dtype=torch.float64), atol=1e-6, rtol=0
    )


def test_options_are_typed_and_checked() -> None:
    config = OptimizeConfig.from_options({"lambda_lp": "30", "steps": "12"})
    assert config.lambda_lp == 30.0 and config.steps == 12
    with pytest.raises(StarInputError, match="--option: unknown key 'lambda_pl'; did you mean"):
        OptimizeConfig.from_options({"lambda_pl": 1})
    with pytest.raises(StarInputError, match="steps: expected an integer, got 'ten'"):
        OptimizeConfig.from_options({"steps": "ten"})
    with pytest.raises(StarInputError, match="lambda_lp: expected a finite number, got 'nan'"):
        OptimizeConfig.from_options({"lambda_lp": "nan"})
    with pytest.raises(StarInputError, match="must be >= 1"):
        OptimizeConfig.from_options({"steps": 0})


@pytest.mark.parametrize("num_frames", [50, 120, 121, 250, 1151])
def test_window_spans_cover_the_clip_and_overlap(num_frames: int) -> None:
    spans = window_spans(num_frames, 120, 20)
    assert spans[0][0] == 0 and spans[-1][1] == num_frames
    assert all(stop - start == min(120, num_frames) for start, stop in spans)
    assert all(a[1] - b[0] >= 20 for a, b in itertools.pairwise(spans))


def test_cross_fade_is_exact_where_windows_agree_and_blends_between() -> None:
    q_start = torch.zeros(250, 22, 4, dtype=torch.float64)
    q_start[..., 0] = 1.0
    spans = window_spans(250, 120, 20)
    turn = torch.tensor([0.0, 1.0, 0.0, 0.0], dtype=torch.float64)  # 180° about x
    same = [turn.expand(stop - start, 10, 4) for start, stop in spans]
    assert_close(cross_fade(q_start, spans, same)[:, list(LIMB_JOINTS)], turn.expand(250, 10, 4))
    identity = q_start[0, 0]
    half = [(turn if i == 0 else identity).expand(b - a, 10, 4) for i, (a, b) in enumerate(spans)]
    blended = cross_fade(q_start, spans, half)[:, LIMB_JOINTS[0], 1]
    assert blended[0] == 1.0 and blended[-1] == 0.0  # each window's own residual at its core
    overlap = blended[spans[1][0] : spans[0][1]]
    assert (overlap[1:] < overlap[:-1]).all()  # the first window's residual fades out


@pytest.fixture(scope="module")
def stout_clap():
    slim, stout = make_humanoid(SLIM), make_humanoid(STOUT)
    motion = walk_and_clap(humanoid_skeleton(SLIM), fps=20.0, walk_s=0.5, clap_s=1.5)
    return motion, slim, stout


def test_optimize_changes_only_limb_joints(stout_clap) -> None:
    motion, slim, stout = stout_clap
    copy = retarget(motion, slim, stout, "copy")
    optimized = retarget(
        motion, slim, stout, "optimize", options={"steps": 3, "lambda_lp": 30, "guard": False}
    )
    others = [j for j in range(22) if j not in LIMB_JOINTS]
    # Decision 3 (a): the 12 joints without a residual keep Q_A exactly (root: same world path).
    assert_close(
        torch.tensor(optimized.rotations[:, others]), torch.tensor(copy.rotations[:, others])
    )
    assert_close(torch.tensor(optimized.root_positions_cm), torch.tensor(copy.root_positions_cm))
    assert not torch.equal(torch.tensor(optimized.rotations), torch.tensor(copy.rotations))


@pytest.mark.parametrize("anchor", ["start", "copy"])
def test_l_con_holds_the_result_near_its_anchor(stout_clap, anchor: str) -> None:
    motion, slim, stout = stout_clap
    config = OptimizeConfig(steps=20, min_steps=20, lr=0.05, lambda_lp=0, lambda_tc=0, lambda_con=1,
                            guard=False, anchor=anchor)  # fmt: skip
    limbs = list(LIMB_JOINTS)
    seen: dict[str, torch.Tensor] = {}

    def method(request):
        q_copy = request.source.rotations
        turn = axis_angle_to_quat(torch.tensor([1.0, 0, 0], dtype=q_copy.dtype),
                                  torch.tensor(0.3, dtype=q_copy.dtype))  # fmt: skip
        start = q_copy.clone()
        start[:, limbs] = quat_mul(q_copy[:, limbs], turn)  # every limb 0.3 rad off Copy
        seen.update(copy=q_copy, start=start)
        seen["result"] = optimize_rotations(request, config, start=start)
        return seen["result"]

    retarget(motion, slim, stout, method)
    result, start, copy = seen["result"], seen["start"], seen["copy"]
    if anchor == "start":  # L_con is zero with a zero gradient at the start: nothing moves
        assert_close(result, start, atol=1e-6, rtol=0)  # the fit runs in float32
    else:  # pulled from the start towards Copy
        moved = (result[:, limbs] - start[:, limbs]).abs().max()
        assert (result - copy).abs().sum() < 0.9 * (start - copy).abs().sum() and moved > 1e-3


def test_l_lp_on_sampled_frames_is_seeded_and_every_frame_at_the_window_length(stout_clap) -> None:
    """``lp_frames`` draws L_lp's frames anew each step from the seed: the same fit twice, not
    the fit on every frame; a window's length or more is every frame, bit for bit."""
    motion, slim, stout = stout_clap

    def fit(**options: object) -> torch.Tensor:
        options = {"steps": 4, "min_steps": 4, "lambda_lp": 30, "guard": False, **options}
        return torch.tensor(retarget(motion, slim, stout, "optimize", options=options).rotations)

    every = fit()
    assert torch.equal(fit(lp_frames=motion.num_frames), every)
    sampled = fit(lp_frames=10)
    assert torch.equal(fit(lp_frames=10), sampled)
    assert not torch.equal(sampled, every)
    assert OptimizeConfig.from_options({"lp_frames": "null"}).lp_frames is None
    with pytest.raises(StarInputError, match="lp_frames must be >= 1 or null"):
        OptimizeConfig.from_options({"lp_frames": 0})


def test_relative_lp_weight_follows_the_start_and_is_bounded() -> None:
    relative = OptimizeConfig(lambda_lp=10, lp_relative_power=1, lp_reference_cm=0.1)
    assert relative.lp_weight(0.1) == 10 and relative.lp_weight(0.2) == 5
    assert OptimizeConfig(lambda_lp=10, lp_relative_power=0.5).lp_weight(0.4) == 5
    assert relative.lp_weight(0.0) == 80 and relative.lp_weight(100.0) == 1.25  # ×8, ×1/8
    assert OptimizeConfig(lambda_lp=10).lp_weight(0.2) == 10  # power 0: λ_lp as given
    with pytest.raises(StarInputError, match="lp_relative_power must be >= 0"):
        OptimizeConfig.from_options({"lp_reference_cm": 0})


def test_relative_lp_weight_is_the_fit_s_lambda(stout_clap) -> None:
    """At the factor's bounds the relative fit is the plain fit at 8 x or 1/8 x λ_lp, bit for
    bit: the weight reaches the objective, and nothing else changes."""
    motion, slim, stout = stout_clap

    def fit(**options: object) -> torch.Tensor:
        options = {"steps": 4, "min_steps": 4, "lambda_lp": 30, "guard": False, **options}
        return torch.tensor(retarget(motion, slim, stout, "optimize", options=options).rotations)

    high = fit(lp_relative_power=1, lp_reference_cm=1e6)
    assert torch.equal(high, fit(lambda_lp=240))
    assert torch.equal(fit(lp_relative_power=1, lp_reference_cm=1e-9), fit(lambda_lp=3.75))
    assert not torch.equal(high, fit())


def test_anchor_is_checked() -> None:
    with pytest.raises(StarInputError, match="anchor must be 'copy' or 'start'"):
        OptimizeConfig.from_options({"anchor": "gt"})


@pytest.mark.slow
def test_optimize_reduces_penetration(stout_clap) -> None:
    motion, slim, stout = stout_clap

    def pen(result) -> float:
        vertices, normals = skin_character(stout, *motion_fk(result), with_normals=True)
        groups = [(torch.tensor(q), torch.tensor(r)) for q, r in stout.limb_vertex_idx.values()]
        return float(penetration_rate(vertices, normals, groups).mean())

    copy = retarget(motion, slim, stout, "copy")
    optimized = retarget(motion, slim, stout, "optimize", options={"steps": 40, "lambda_lp": 30})
    # Measured: Copy 1.05 %, 40 steps of optimize 0.81 % (0.77 x) on this 2 s clip.
    assert pen(copy) > 0.005  # the stout build's arms meet its belly and each other
    assert pen(optimized) < 0.9 * pen(copy)


def test_copy_rejects_options(stout_clap) -> None:
    motion, slim, stout = stout_clap
    with pytest.raises(StarError, match="'copy' takes no options"):
        retarget(motion, slim, stout, "copy", options={"lambda_lp": 1})


def test_guard_returns_the_last_candidate_not_above_copy() -> None:
    from star_retarget.retarget.guard import guard_window as _guard

    copy = torch.zeros(4, 22, 4, dtype=torch.float64)
    candidates = [copy + k for k in (3.0, 2.0, 1.0)]  # last iterate first

    def scorer(rotations: torch.Tensor, offsets: torch.Tensor) -> torch.Tensor:
        return rotations[:, 0, 0] * 0.1 + 0.15  # a fake Pen: 0.45, 0.35, 0.25; Copy 0.15

    assert _guard(candidates, copy, torch.zeros(22, 3), scorer) is copy  # all above Copy
    assert _guard(candidates, copy + 5, torch.zeros(22, 3), scorer) is candidates[0]
    picked = _guard(candidates, copy + 2, torch.zeros(22, 3), scorer)
    assert picked is candidates[1]  # the first (latest) one at or below Copy's 0.35


@pytest.mark.slow
def test_optimize_never_adds_penetration_on_a_thin_unseen_character(thin_target_pair) -> None:
    """Issue 13's window: Kaya "Baseball Pitching" 120-239 onto Sporty_Granny."""
    from star_retarget.bench.runner import Runner

    pair = thin_target_pair
    unguarded = Runner(["copy", "optimize"], options={"optimize": {"guard": False}})
    result = unguarded.run(pair, starts=[120]).methods
    # Measured: Copy 2.03 %; with the 3 cm depth cap optimize alone gives 1.90 % (without the
    # cap: 3.24 %, the regression).
    assert result["optimize"][0].pen < result["copy"][0].pen
    uncapped = Runner(["optimize"], options={"optimize": {"lp_max_depth_cm": 1000}})
    assert uncapped.run(pair, starts=[120]).methods["optimize"][0].pen <= result["copy"][0].pen


def test_a_window_the_guard_sends_back_to_copy_is_copy_exactly(stout_clap) -> None:
    """The full benchmark once had a window 1 vertex above Copy: the guard had picked Copy,
    and Q_S ⊗ (Q_S⁻¹ ⊗ Q_A) rebuilt from a network-like start is not Q_A to the last bit."""
    motion, slim, stout = stout_clap
    config = OptimizeConfig(steps=2, min_steps=2, refresh_every=1)
    seen: dict[str, torch.Tensor] = {}

    def everything_above_copy(rotations: torch.Tensor, offsets: torch.Tensor) -> torch.Tensor:
        is_copy = torch.equal(rotations, seen["copy"])
        return torch.full((rotations.shape[0],), 0.0 if is_copy else 1.0, dtype=torch.float64)

    def method(request):
        q_copy = request.source.rotations
        turn = axis_angle_to_quat(torch.tensor([0.0, 0, 1], dtype=q_copy.dtype),
                                  torch.tensor(0.7, dtype=q_copy.dtype))  # fmt: skip
        start = q_copy.clone()
        start[:, list(LIMB_JOINTS)] = quat_mul(q_copy[:, list(LIMB_JOINTS)], turn)
        seen["copy"] = q_copy
        seen["result"] = optimize_rotations(request, config, start, everything_above_copy)
        return seen["result"]

    retarget(motion, slim, stout, method)
    assert torch.equal(seen["result"], seen["copy"])
    assert seen["result"].data_ptr() != seen["copy"].data_ptr()  # a copy, not the caller's tensor


@pytest.mark.slow
def test_the_contact_term_keeps_contacts_a_slimmer_body_loses(stout_clap) -> None:
    """The stout build's own walk and clap on the slim build: the stout's hands brush its
    belly and meet in the clap; on the slim body Copy loses most of those contacts."""
    motion, slim, stout = stout_clap
    clip = retarget(motion, slim, stout, "copy")  # the clip on the stout body, its source here
    scores = {}
    for lambda_sc in (0.0, 3.0):
        result = retarget(clip, stout, slim, "optimize", options={"lambda_sc": lambda_sc})
        scores[lambda_sc] = score_motion_self_contacts(clip, result, slim, stout)
    copy = score_motion_self_contacts(clip, retarget(clip, stout, slim, "copy"), slim, stout)
    # Measured: recall 0.14 for Copy and L_sc off, 0.73 with L_sc at 3 (44 source events).
    assert copy.source == scores[3.0].source > 20 and copy.recall < 0.3
    assert scores[0.0].recall < 0.3 and scores[3.0].recall > 0.6


def test_the_contact_term_acts_only_where_the_source_has_contacts(stout_clap) -> None:
    motion, slim, stout = stout_clap
    stout_clip = retarget(motion, slim, stout, "copy")  # its hands brush its belly: contacts
    walk = motion.slice(0, 10)  # the slim build walking: its hands touch nothing
    fast = {"steps": 6, "min_steps": 6, "refresh_every": 3, "guard": False}
    for clip, source, target, has_contacts in ((stout_clip, stout, slim, True),
                                               (walk, slim, stout, False)):  # fmt: skip
        on, off = (
            retarget(clip, source, target, "optimize", options={**fast, "lambda_sc": lambda_sc})
            for lambda_sc in (3.0, 0.0)
        )
        assert np.array_equal(on.rotations, off.rotations) != has_contacts


def test_a_mesh_less_source_gets_its_contacts_from_a_proxy_body(stout_clap) -> None:
    motion, slim, stout = stout_clap
    stout_clip = retarget(motion, slim, stout, "copy")
    fast = {"steps": 6, "min_steps": 6, "refresh_every": 3, "guard": False}
    # No source mesh: the contacts are the proxy body's (data.self_contacts.proxy_character).
    on, off = (
        retarget(stout_clip, None, slim, "optimize", options={**fast, "lambda_sc": lambda_sc})
        for lambda_sc in (3.0, 0.0)
    )
    assert np.isfinite(on.rotations).all() and on.rotations.shape == off.rotations.shape
    assert not np.array_equal(on.rotations, off.rotations)  # the proxy's hands touch too
