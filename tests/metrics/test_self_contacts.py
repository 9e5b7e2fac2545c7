"""Self-contact distances and scores on synthetic bodies whose answer is known."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from star_retarget.data.humanoid import SLIM, HumanoidBuild, make_humanoid
from star_retarget.data.procedural import walk_and_clap
from star_retarget.data.scoring import PenetrationScorer
from star_retarget.data.self_contacts import (
    KEPT,
    LOST,
    ContactBodies,
    ContactBody,
    contact_marks,
    motion_self_contacts,
    proxy_character,
    score_motion_self_contacts,
)
from star_retarget.metrics.self_contacts import (
    CONTACT_FRACTION,
    CONTACT_PAIRS,
    PairSurfaces,
    SelfContactScore,
    pair_distances,
    score_self_contacts,
)

HANDS = [p.name for p in CONTACT_PAIRS].index("left_hand-right_hand")


@pytest.fixture(scope="module")
def clap() -> tuple:
    character = make_humanoid(HumanoidBuild("Average"))
    return character, walk_and_clap(character.skeleton, walk_s=0.5, clap_s=1.0)


def test_two_points_distance_is_exact() -> None:
    vertices = torch.tensor([[[0.0, 0, 0], [3.0, 4, 0]]], dtype=torch.float64)
    one = torch.tensor([0])
    pair = PairSurfaces(one, torch.tensor([1]), one, torch.tensor([1]), 0.0)
    got = pair_distances(vertices, [pair, None], exact_below_cm=1.0)
    assert got[0, 0] == pytest.approx(5.0)
    assert math.isnan(got[0, 1])


def test_coarse_to_fine_matches_fine_everywhere_below_the_threshold(clap) -> None:
    character, motion = clap
    body = ContactBody(character)
    coarse_to_fine = motion_self_contacts(motion, character)
    # The same surfaces with no coarse pass: the fine sets both times, slack 0.
    fine = [None if s is None else PairSurfaces(s.fine_a, s.fine_b, s.fine_a, s.fine_b, 0.0)
            for s in body.surfaces]  # fmt: skip
    body.surfaces = fine
    exact = body.distances(torch.tensor(motion.rotations), torch.tensor(motion.skeleton.offsets_cm))
    threshold = CONTACT_FRACTION * motion.skeleton.height_cm
    near = exact <= threshold
    torch.testing.assert_close(coarse_to_fine[near], exact[near])
    assert (coarse_to_fine[~near] > threshold).all()
    assert (coarse_to_fine >= exact - 1e-9).all()  # the coarse value is an upper bound


def test_the_clap_touches_the_hands_and_nothing_else(clap) -> None:
    character, motion = clap
    touching = motion_self_contacts(motion, character) <= CONTACT_FRACTION * character.height_cm
    # walk_and_clap solves the clap so that this character's hands just touch at each peak.
    assert touching[:, HANDS].any()
    assert not touching[: round(0.5 * motion.fps), HANDS].any()  # walking: hands apart
    arm_pair = [p.name for p in CONTACT_PAIRS].index("left_arm-right_arm")
    others = [p for p in range(len(CONTACT_PAIRS)) if p not in (HANDS, arm_pair)]
    assert not touching[:, others].any()


def test_a_clip_on_itself_keeps_every_contact(clap) -> None:
    character, motion = clap
    score = score_motion_self_contacts(motion, motion, character, character)
    assert score.source > 0 and score.recall == 1.0 and score.precision == 1.0
    assert score.gap_cm is None


def test_hands_far_apart_have_no_contact() -> None:
    character = make_humanoid(HumanoidBuild("Average"))
    motion = walk_and_clap(character.skeleton, walk_s=1.0, clap_s=0.0)  # arms swing at the sides
    distances = motion_self_contacts(motion, character)
    assert (distances[:, HANDS] > 10 * CONTACT_FRACTION * character.height_cm).all()
    score = score_motion_self_contacts(motion, motion, character, character)
    assert score.source == 0 and score.recall is None and score.precision is None


def test_a_wider_target_misses_the_clap_with_its_gap() -> None:
    source = make_humanoid(HumanoidBuild("Average"))
    motion = walk_and_clap(source.skeleton, walk_s=0.5, clap_s=1.0)
    # Shoulders twice as wide: the same rotations leave the hands apart.
    wide = make_humanoid(HumanoidBuild("Wide", shoulder_width=0.4))
    retargeted = walk_and_clap(source.skeleton, walk_s=0.5, clap_s=1.0)
    retargeted = type(motion)(wide.skeleton, retargeted.rotations, retargeted.root_positions_cm,
                              motion.fps)  # fmt: skip
    score = score_motion_self_contacts(motion, retargeted, wide, source)
    assert score.source > 0 and score.kept == 0 and score.recall == 0.0
    assert score.gap_cm is not None and score.gap_cm > CONTACT_FRACTION * wide.height_cm


def _marks(character, motion, touching, bodies=None) -> np.ndarray:
    rotations = torch.tensor(motion.rotations)
    offsets = torch.tensor(motion.skeleton.offsets_cm)
    posed, _ = PenetrationScorer(character).skin(rotations, offsets)
    return contact_marks(character, rotations, motion.skeleton, posed.numpy(), touching, bodies)


def test_marks_are_kept_on_the_clapping_hands_and_lost_on_a_wider_body() -> None:
    source = make_humanoid(HumanoidBuild("Average"))
    motion = walk_and_clap(source.skeleton, walk_s=0.5, clap_s=1.0)
    touching = motion_self_contacts(motion, source) <= CONTACT_FRACTION * source.height_cm
    clap_frames = touching.any(dim=1).numpy()
    hands = np.isin(source.vertex_part, (17, 21))
    own = _marks(source, motion, touching)
    # On itself every contact is kept: green patches on the hands, only in the clap's frames.
    assert (own == KEPT).any() and not (own == LOST).any()
    assert not own[~clap_frames].any()
    assert (own[clap_frames][:, hands] == KEPT).any(axis=1).all()
    wide = make_humanoid(HumanoidBuild("Wide", shoulder_width=0.4))
    apart = type(motion)(wide.skeleton, motion.rotations, motion.root_positions_cm, motion.fps)
    lost = _marks(wide, apart, touching)  # the hands never meet: every mark is orange
    assert (lost == LOST).any() and not (lost == KEPT).any()
    assert (lost[clap_frames][:, np.isin(wide.vertex_part, (17, 21))] == LOST).any(axis=1).all()
    assert not lost[~clap_frames].any()
    # Panels share the characters' contact surfaces through one cache: the same marks.
    bodies = ContactBodies()
    for _ in range(2):
        np.testing.assert_array_equal(_marks(wide, apart, touching, bodies), lost)
        np.testing.assert_array_equal(_marks(source, motion, touching, bodies), own)


def test_score_counts_and_nan_pairs() -> None:
    nan = math.nan
    source = torch.tensor([[0.0, 0.0, 9.0, nan], [0.0, 9.0, 9.0, 0.0]], dtype=torch.float64)
    target = torch.tensor([[0.0, 5.0, 0.0, 0.0], [nan, 9.0, 9.0, 0.0]], dtype=torch.float64)
    score = score_self_contacts(source, target, 100.0, 100.0)  # thresholds 2 cm
    # source contacts (0,0) (0,1) (1,3); (1,0) is NaN on the target; (0,3) NaN on the source
    assert score == SelfContactScore(source=3, target=3, kept=2, missed_gap_cm=5.0)
    assert score.precision == pytest.approx(2 / 3) and score.recall == pytest.approx(2 / 3)
    assert score.gap_cm == pytest.approx(5.0)
    total = score + SelfContactScore(1, 0, 0, 3.0)
    assert total.recall == pytest.approx(0.5) and total.gap_cm == pytest.approx(4.0)
    # The target's threshold scales with its size: 5 cm is a contact on a 250 cm target.
    assert score_self_contacts(source, target, 100.0, 250.0).kept == 3
    with pytest.raises(ValueError, match="sizes must be positive"):
        score_self_contacts(source, target, 0.0, 1.0)


def test_proxy_fits_the_skeleton_it_is_built_for() -> None:
    character = make_humanoid(SLIM)
    proxy = proxy_character(character.skeleton)
    np.testing.assert_allclose(
        proxy.skeleton.rest_positions_cm, character.skeleton.rest_positions_cm, atol=1e-6
    )
