"""data.scoring on clips: the benchmark's Pen, each distinct pose once, any thread count, a
memo that a method's guard and ``--metrics`` share."""

from __future__ import annotations

import dataclasses
import itertools

import numpy as np
import pytest
import torch

from star_retarget.core import LIMB_JOINTS
from star_retarget.data import PenetrationScorer, scoring
from star_retarget.data.procedural import walk_and_clap
from star_retarget.data.scoring import PenetrationScorers, clip_pen, score_motion, score_motions
from star_retarget.geometry.quat import quat_normalize
from star_retarget.geometry.windows import window_spans
from star_retarget.retarget import retarget


def _clips(slim, stout):
    motion = walk_and_clap(slim.skeleton, 10.0, walk_s=0.8, clap_s=0.4)
    copy = retarget(motion, None, stout, "copy")
    rotations = copy.rotations.copy()
    rotations[::2, 16] = [0.0, 0.0, 0.0, 1.0]  # every other frame another forearm
    return copy, dataclasses.replace(copy, rotations=rotations)


def _count_scored(monkeypatch, method: str) -> list[int]:
    """The number of frames of each call of ``PenetrationScorer.<method>`` from now on."""
    scored: list[int] = []
    real = getattr(PenetrationScorer, method)

    def counting(self, rotations, offsets):
        scored.append(len(rotations))
        return real(self, rotations, offsets)

    monkeypatch.setattr(scoring.PenetrationScorer, method, counting)
    return scored


def test_clip_pen_is_the_benchmark_scorer_frame_by_frame(slim, stout) -> None:
    copy, _ = _clips(slim, stout)
    expected = PenetrationScorer(stout)(
        torch.tensor(copy.rotations), torch.tensor(copy.skeleton.offsets_cm)
    ).numpy()
    np.testing.assert_array_equal(clip_pen(stout, {"copy": copy}, workers=1)["copy"], expected)
    assert expected.max() > 0  # the stout character's arms do enter its body


def test_any_number_of_workers_gives_the_same_pen(slim, stout) -> None:
    copy, other = _clips(slim, stout)
    one = clip_pen(stout, {"copy": copy, "other": other}, workers=1)
    two = clip_pen(stout, {"copy": copy, "other": other}, workers=2)
    for name in one:
        np.testing.assert_array_equal(one[name], two[name])


def test_a_pose_shared_by_two_clips_is_scored_once(slim, stout, monkeypatch) -> None:
    copy, other = _clips(slim, stout)
    scored = _count_scored(monkeypatch, "__call__")
    pens = clip_pen(stout, {"copy": copy, "other": other}, workers=1)
    # other keeps Copy's pose on its odd frames: those are not scored again.
    assert sum(scored) == copy.num_frames + len(range(0, copy.num_frames, 2))
    np.testing.assert_array_equal(pens["copy"][1::2], pens["other"][1::2])


def test_score_motions_is_score_motion_of_each(slim, stout) -> None:
    copy, other = _clips(slim, stout)
    together = score_motions(stout, {"copy": copy, "other": other}, reference="copy")
    alone = score_motion(other, stout, reference=copy)
    assert together["other"].pen_pct == alone.pen_pct and together["other"].curv == alone.curv
    assert together["other"].mse_lc == alone.mse_lc > 0 and together["copy"].mse_lc is None


def test_a_memo_scorer_knows_a_pose_whichever_way_the_root_turns(slim, stout, monkeypatch) -> None:
    copy, other = _clips(slim, stout)
    offsets = torch.tensor(copy.skeleton.offsets_cm)
    q_copy, q_other = torch.tensor(copy.rotations), torch.tensor(other.rotations)
    plain, memo = PenetrationScorer(stout), PenetrationScorer(stout, memo=True)
    scored = _count_scored(monkeypatch, "_rates")
    # A pose first seen is scored as the plain scorer (the benchmark's) scores it.
    assert torch.equal(memo(q_other, offsets), plain(q_other, offsets))
    scored.clear()
    rates = memo(q_copy, offsets)
    assert torch.equal(rates, plain(q_copy, offsets))
    # other keeps Copy's pose on its odd frames: only the even ones are new.
    assert scored == [len(range(0, copy.num_frames, 2)), copy.num_frames]
    scored.clear()
    turned = q_copy.clone()
    generator = torch.Generator().manual_seed(0)
    turned[:, 0] = quat_normalize(torch.randn(len(turned), 4, generator=generator,
                                              dtype=torch.float64))  # fmt: skip
    assert torch.equal(memo(turned, offsets), rates)
    assert scored == []  # the same bodies, turned about: nothing to score
    # Scored afresh facing elsewhere, the rate differs by float32 rounding only.
    num_queries = sum(len(q) for q, _ in plain.limb_groups)
    assert float((plain(turned, offsets) - rates).abs().max()) * num_queries <= 2.0 + 1e-9
    assert rates.max() > 0
    with pytest.raises(ValueError, match="another character"):
        clip_pen(slim, {"copy": copy}, scorer=memo)


def test_star_s_guard_scores_the_poses_star_returns(slim, stout, monkeypatch) -> None:
    motion = walk_and_clap(slim.skeleton, 60.0, walk_s=4.0, clap_s=2.5)
    spans = window_spans(motion.num_frames, 240, 40)  # star's default passes
    assert len(spans) >= 2
    scorers = PenetrationScorers(memo=True)
    result = retarget(motion, slim, stout, "star", scorers=scorers)
    scored = _count_scored(monkeypatch, "_rates")
    shared = clip_pen(stout, {"result": result}, scorer=scorers(stout))["result"]
    # Only the frames two passes cross-fade are poses the guard did not score.
    overlap = sum(a[1] - b[0] for a, b in itertools.pairwise(spans))
    assert sum(scored) <= overlap < motion.num_frames
    # They are the rates of the passes in Decision 2's frame, as the benchmark scores a window;
    # the clip in the world differs from them by float32 rounding only.
    world = clip_pen(stout, {"result": result})["result"]
    num_queries = sum(len(q) for q, _ in scorers(stout).limb_groups)
    assert np.abs(shared - world).max() * num_queries <= 2.0 + 1e-9
    # The joints the network does not correct are the source's to the bit, on one pass too.
    others = [j for j in range(22) if j not in LIMB_JOINTS]
    for clip, star in ((motion, result), (short := motion.slice(0, 100),
                                          retarget(short, slim, stout, "star"))):  # fmt: skip
        copy = retarget(clip, slim, stout, "copy")
        np.testing.assert_array_equal(star.rotations[:, others], copy.rotations[:, others])
