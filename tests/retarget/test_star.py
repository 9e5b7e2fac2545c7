"""--method star and star_optimize: a model file in, Q_B out, on characters outside training."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

import star_retarget.model.file as model_file_module
import star_retarget.model.pct as pct_module
import star_retarget.retarget.star as star_method
from star_retarget.core import LIMB_JOINTS
from star_retarget.errors import StarInputError
from star_retarget.geometry import quat_angle, quat_conjugate, quat_mul
from star_retarget.io import load_character, load_motion
from star_retarget.retarget import build_method, retarget


@pytest.fixture(scope="module")
def cmu_onto_xbot(shared_data: Path):
    motion = load_motion(shared_data / "mocap" / "cmu" / "02_01.bvh")
    return motion, load_character(shared_data / "gltf" / "Xbot.glb")


def test_star_on_a_gltf_character_from_a_cmu_clip(model_file, cmu_onto_xbot, monkeypatch) -> None:
    motion, xbot = cmu_onto_xbot
    encoded = []
    monkeypatch.setattr(
        pct_module,
        "encode_shape",
        lambda pct, p: encoded.append(1) or torch.zeros(p.shape[0], 1024),
    )
    run = build_method("star", model_file)
    result = retarget(motion, None, xbot, run)
    again = retarget(motion.slice(0, 120), None, xbot, run)
    copy = retarget(motion, None, xbot, "copy")
    others = [j for j in range(22) if j not in LIMB_JOINTS]
    # Decision 3 (a): outside the 10 limb joints Q_B is Q_A, so the result is Copy there.
    assert torch.equal(
        torch.tensor(result.rotations[:, others]), torch.tensor(copy.rotations[:, others])
    )
    assert result.num_frames == motion.num_frames == 343  # in two overlapping passes of 240
    assert not torch.allclose(torch.tensor(result.rotations), torch.tensor(copy.rotations))
    assert again.num_frames == 120
    assert len(encoded) == 1  # Xbot's shape once per built method; a mesh-less source has none


def test_star_model_errors_are_one_line(tmp_path: Path, monkeypatch) -> None:
    with pytest.raises(StarInputError, match="checkpoint not found"):
        build_method("star", tmp_path / "missing.safetensors")
    monkeypatch.setattr(model_file_module, "default_model", lambda: tmp_path / "none.safetensors")
    with pytest.raises(StarInputError, match="the packaged STaR model not found"):
        build_method("star")
    with pytest.raises(StarInputError, match="unknown key 'window'"):
        build_method("star", tmp_path / "x", {"window": "3"})


@pytest.mark.slow
def test_star_optimize_never_above_copy(model_file, thin_target_pair) -> None:
    from star_retarget.bench.runner import Runner

    pair = thin_target_pair
    result = Runner(["copy", "star", "star_optimize"], checkpoint=model_file).run(
        pair, starts=[0, 120]
    )
    for copy, warm in zip(result.methods["copy"], result.methods["star_optimize"], strict=True):
        assert warm.pen <= copy.pen


def test_target_code_option_zeroes_or_stands_in_another_characters_code(
    model_file, shared_data: Path
) -> None:
    characters = shared_data / "mixamo" / "characters"
    source, slim = load_character(characters / "Kaya.npz"), load_character(characters / "Man.npz")
    broad = str(characters / "Big_Vegas.npz")
    motion = load_motion(
        shared_data / "mixamo" / "motions" / "san" / "Kaya" / "Baseball Pitching.bvh.gz"
    ).slice(0, 60)

    def rotations(**options) -> torch.Tensor:
        method = build_method("star", model_file, options)
        return torch.tensor(retarget(motion, source, slim, method).rotations)

    own, zero, stand_in = rotations(), rotations(target_code="zero"), rotations(target_code=broad)
    onto_broad = torch.tensor(retarget(motion, source, load_character(broad),
                                       build_method("star", model_file)).rotations)  # fmt: skip
    assert not torch.equal(own, zero) and not torch.equal(own, stand_in)
    # Given Big_Vegas's code, the network does onto Man what it does onto Big_Vegas.
    assert torch.allclose(stand_in, onto_broad, atol=1e-6)
    with pytest.raises(StarInputError, match="target_code must be"):
        build_method("star", model_file, {"target_code": "nofile.npz"})


def test_strength_scales_the_limb_correction_from_copy_to_the_network(shared_data: Path) -> None:
    characters = shared_data / "mixamo" / "characters"
    source, target = (load_character(characters / f"{n}.npz") for n in ("Kaya", "Big_Vegas"))
    motion = load_motion(
        shared_data / "mixamo" / "motions" / "san" / "Kaya" / "Baseball Pitching.bvh.gz"
    ).slice(0, 40)

    def rotations(method: str, **options) -> torch.Tensor:
        # star_v2 has no calibration: strength scales its raw correction, with no guard.
        checkpoint = "star_v2.safetensors" if method == "star" else None
        built = build_method(method, checkpoint, options)
        return torch.tensor(retarget(motion, source, target, built).rotations)

    copy, full = rotations("copy"), rotations("star")
    assert torch.allclose(rotations("star", strength=0.0), copy, atol=1e-6)
    assert torch.equal(rotations("star", strength=1.0), full)
    angle = quat_angle(quat_mul(quat_conjugate(copy), full))[:, list(LIMB_JOINTS)]
    for strength in (0.5, 1.5):
        scaled = rotations("star", strength=strength)
        moved = quat_angle(quat_mul(quat_conjugate(copy), scaled))[:, list(LIMB_JOINTS)]
        assert torch.allclose(moved, strength * angle, atol=1e-4)
    with pytest.raises(StarInputError, match=r"strength must be in \[0, 2\]"):
        build_method("star", None, {"strength": "3"})


def test_a_packaged_model_loads_by_its_name(tmp_path: Path, monkeypatch) -> None:
    monkeypatch.chdir(tmp_path)  # no file of that name here
    network = star_method._Network("star_v1.safetensors", torch.device("cpu"))
    assert network.model.pct is not None  # v1 carries its PCT


def test_star_optimize_runs_through_the_public_api(model_file, slim, stout) -> None:
    # The network's start carries no graph: each step backpropagates through the fit only.
    from star_retarget.data.procedural import walk_and_clap

    motion = walk_and_clap(slim.skeleton, fps=10.0, walk_s=0.6, clap_s=0.6)
    options = {"steps": 3, "min_steps": 3}
    result = retarget(motion, slim, stout, "star_optimize", checkpoint=model_file, options=options)
    assert result.num_frames == motion.num_frames
    assert np.isfinite(result.rotations).all()
