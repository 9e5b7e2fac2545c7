"""retarget.guard: the first candidate within ratio x Copy's Pen, else Copy; and star's guard."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

from star_retarget.data.scoring import PenetrationScorer
from star_retarget.geometry.quat import quat_slerp
from star_retarget.io import load_character, load_motion
from star_retarget.model.file import Calibration, load_model, packaged_model, save_calibrated
from star_retarget.retarget import build_method, retarget
from star_retarget.retarget.guard import guard_window


class _Pens:
    """A stand-in scorer: each window's per-frame Pen is its first element, repeated."""

    def __call__(self, rotations: torch.Tensor, offsets: torch.Tensor) -> torch.Tensor:
        return rotations[:, 0, 0].to(torch.float64)


def _window(pen: float) -> torch.Tensor:
    return torch.full((4, 22, 4), pen)


def test_the_first_candidate_within_the_ratio_wins_else_copy() -> None:
    copy, offsets, pens = _window(2.0), torch.zeros(22, 3), _Pens()
    worse, equal, better = _window(3.0), _window(2.0), _window(1.0)
    assert guard_window([worse, equal, better], copy, offsets, pens) is equal  # ratio 1: <=
    assert guard_window([worse, equal, better], copy, offsets, pens, ratio=0.5) is better
    assert guard_window([worse, equal], copy, offsets, pens, ratio=0.5) is copy
    assert guard_window([], copy, offsets, pens) is copy
    for ratio in (0.0, 1.5):
        with pytest.raises(ValueError, match=r"ratio must be in \(0, 1\]"):
            guard_window([better], copy, offsets, pens, ratio=ratio)


def test_calibration_is_checked_and_round_trips(tmp_path: Path) -> None:
    for bad in ({"correction_scale": 0.0}, {"correction_scale": 2.5}, {"guard_ratio": 0.0}):
        with pytest.raises(ValueError):
            Calibration(**bad)
    source = packaged_model("star_v2.safetensors")
    out = tmp_path / "calibrated.safetensors"
    save_calibrated(source, out, Calibration(1.6, 0.7), {"note": "test"})
    plain, calibrated = load_model(source), load_model(out)
    assert plain.calibration == Calibration()  # a file without one: the network as it is
    assert calibrated.calibration == Calibration(1.6, 0.7)
    assert calibrated.metadata["card"]["calibrated_from"] == source.name
    assert calibrated.metadata["card"]["source_card"] == plain.metadata["card"]
    for name, tensor in plain.net.state_dict().items():
        assert torch.equal(tensor, calibrated.net.state_dict()[name])


@pytest.fixture(scope="module")
def pitching_onto_granny(shared_data: Path):
    characters = shared_data / "mixamo" / "characters"
    source = load_character(characters / "Kaya.npz")
    target = load_character(characters / "Sporty_Granny.npz")
    motion = load_motion(
        shared_data / "mixamo" / "motions" / "san" / "Kaya" / "Baseball Pitching.bvh.gz"
    )
    return motion, source, target


def test_star_keeps_a_pass_only_where_its_pen_is_within_the_ratio(pitching_onto_granny) -> None:
    motion, source, target = pitching_onto_granny
    scorer = PenetrationScorer(target)

    def rotations(clip, **options) -> torch.Tensor:
        method = build_method("star", "star_v3.safetensors", options)
        return torch.tensor(retarget(clip, source, target, method).rotations)

    kept = {}
    for first in (0, 120):
        clip = motion.slice(first, first + 120)
        copy = torch.tensor(retarget(clip, source, target, "copy").rotations)
        unguarded = rotations(clip, guard=False)
        offsets = torch.tensor(target.skeleton.offsets_cm)
        pen_copy, pen_net = (float(scorer(q, offsets).mean()) for q in (copy, unguarded))
        # star_v3's unguarded correction is star_v2's network at strength 1.6.
        raw = torch.tensor(retarget(clip, source, target, build_method(
            "star", "star_v2.safetensors")).rotations)  # fmt: skip
        assert torch.allclose(unguarded, quat_slerp(copy, raw, 1.6), atol=1e-12)
        for ratio in (1.0, 0.7, 1e-6):
            guarded = rotations(clip, guard_ratio=ratio)
            keep = pen_net <= ratio * pen_copy
            assert torch.equal(guarded, unguarded if keep else copy), (first, ratio)
            kept[first, ratio] = keep
        own = load_model(packaged_model("star_v3.safetensors")).calibration.guard_ratio
        assert torch.equal(rotations(clip), rotations(clip, guard_ratio=own))  # the model's
    assert kept[0, 1.0] or kept[120, 1.0]  # the network helps somewhere on this clip
    assert not kept[0, 1e-6] and not kept[120, 1e-6]


def test_star_optimize_starts_from_the_raw_network_whatever_the_calibration(
    pitching_onto_granny,
) -> None:
    motion, source, target = pitching_onto_granny
    clip = motion.slice(0, 40)
    options = {"steps": 3, "min_steps": 3}

    def rotations(checkpoint: str) -> torch.Tensor:
        method = build_method("star_optimize", checkpoint, options)
        return torch.tensor(retarget(clip, source, target, method).rotations)

    assert torch.equal(rotations("star_v3.safetensors"), rotations("star_v2.safetensors"))
