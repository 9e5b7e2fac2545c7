"""data.scoring on clips: the benchmark's Pen, each distinct pose once, any thread count."""

from __future__ import annotations

import dataclasses

import numpy as np
import torch

from star_retarget.data import PenetrationScorer, scoring
from star_retarget.data.procedural import walk_and_clap
from star_retarget.data.scoring import clip_pen, score_motion, score_motions
from star_retarget.retarget import retarget


def _clips(slim, stout):
    motion = walk_and_clap(slim.skeleton, 10.0, walk_s=0.8, clap_s=0.4)
    copy = retarget(motion, None, stout, "copy")
    rotations = copy.rotations.copy()
    rotations[::2, 16] = [0.0, 0.0, 0.0, 1.0]  # every other frame another forearm
    return copy, dataclasses.replace(copy, rotations=rotations)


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
    scored = []
    real = PenetrationScorer.__call__

    def counting(self, rotations, offsets):
        scored.append(len(rotations))
        return real(self, rotations, offsets)

    monkeypatch.setattr(scoring.PenetrationScorer, "__call__", counting)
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
