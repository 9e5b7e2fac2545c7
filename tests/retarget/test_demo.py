"""run_demo: the files it writes, and the penetration story it tells."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from star_retarget.core import Motion
from star_retarget.data.humanoid import STOUT, make_humanoid
from star_retarget.data.scoring import score_motion
from star_retarget.errors import StarError
from star_retarget.geometry.posing import motion_fk
from star_retarget.io import gltf, load_character, load_motion
from star_retarget.io._stream import open_binary
from star_retarget.retarget.demo import (
    DEMO_METHODS,
    demo_stages,
    run_demo,
    sample_path,
    write_samples,
)
from star_retarget.rig import to_canonical


def _positions(motion: Motion) -> torch.Tensor:
    return motion_fk(motion)[1]


@pytest.fixture(scope="module")
def demo(tmp_path_factory):
    return run_demo(tmp_path_factory.mktemp("demo") / "star-demo", methods=("copy",), fps=15.0)


def test_writes_bvh_and_glb_of_source_and_result(demo) -> None:
    names = [p.name for p in demo.files]
    assert names == [
        "Slim.glb",
        "Stout.glb",
        "walk.bvh.gz",
        "Slim_walk_and_clap.bvh",
        "Slim_walk_and_clap.glb",
        "Stout_walk_and_clap_copy.bvh",
        "Stout_walk_and_clap_copy.glb",
    ]
    assert all(p.is_file() and p.stat().st_size > 0 for p in demo.files)
    assert not [p for p in demo.files[0].parent.iterdir() if p.name.startswith(".")]


def test_glb_and_bvh_agree(demo) -> None:
    bvh_path, glb_path = demo.files[5], demo.files[6]
    from_bvh = load_motion(bvh_path)
    from_glb = to_canonical(gltf.read_motion(open_binary(glb_path), glb_path), glb_path)
    assert from_glb.num_frames == from_bvh.num_frames
    # glTF stores float32 metres: ~1e-7 relative on positions of up to a few metres.
    torch.testing.assert_close(_positions(from_glb), _positions(from_bvh), atol=1e-3, rtol=0)


def test_copy_penetrates_where_the_source_does_not(demo) -> None:
    source, copy = demo.scores["source"], demo.scores["copy"]
    assert source.pen_pct < 0.5  # the clap is solved so the slim hands just touch
    assert copy.pen_pct > 4 * source.pen_pct + 1.0  # round arms and belly of the stout
    assert copy.mse_lc is None and source.mse_lc is None
    assert 0 < copy.curv < source.curv  # shorter limbs move less


@pytest.mark.slow
def test_optimize_penetrates_less_than_copy(tmp_path) -> None:
    result = run_demo(tmp_path, methods=("copy", "optimize"), fps=15.0)
    assert list(result.scores) == ["source", "copy", "optimize"]
    copy, optimized = result.scores["copy"], result.scores["optimize"]
    assert optimized.pen_pct < copy.pen_pct
    assert 0 < optimized.mse_lc < 0.05  # a residual on top of copy, not another motion
    assert len(result.files) == 9


def test_mse_lc_of_a_clip_against_itself_is_zero() -> None:
    stout = make_humanoid(STOUT)
    rest = np.tile([1.0, 0.0, 0.0, 0.0], (4, 22, 1))
    motion = Motion(stout.skeleton, rest, np.tile(stout.skeleton.offsets_cm[0], (4, 1)), 30.0)
    scores = score_motion(motion, stout, reference=motion)
    assert (scores.pen_pct, scores.curv, scores.mse_lc) == (0.0, 0.0, 0.0)


def test_unknown_method_fails_before_writing(tmp_path) -> None:
    with pytest.raises(StarError, match="unknown method"):
        run_demo(tmp_path / "out", methods=("magic",))
    assert not (tmp_path / "out").exists()


def test_the_default_demo_is_copy_against_the_network() -> None:
    assert DEMO_METHODS == ("copy", "star")


def test_the_stages_are_reported_in_order(tmp_path) -> None:
    seen: list[str] = []
    run_demo(tmp_path, methods=("copy",), fps=10.0, on_stage=seen.append)
    assert seen == demo_stages(("copy",))
    assert seen[2] == "retargeting by copy"


def test_the_packaged_characters_are_what_the_generator_makes(tmp_path) -> None:
    # src/star_retarget/samples/{Slim,Stout}.glb must not drift from data.humanoid.
    for made in write_samples(tmp_path)[:2]:
        packaged = sample_path(made.name)
        ours = load_character(made)
        theirs = load_character(packaged)
        np.testing.assert_array_equal(ours.faces, theirs.faces)
        np.testing.assert_allclose(ours.rest_vertices_cm, theirs.rest_vertices_cm, atol=1e-4)
        np.testing.assert_allclose(ours.skinning_weights, theirs.skinning_weights, atol=1e-6)


def test_the_sample_walk_is_what_our_code_makes(tmp_path) -> None:
    write_samples(tmp_path)
    assert (tmp_path / "walk.bvh.gz").read_bytes() == sample_path("walk.bvh.gz").read_bytes()
    walk = load_motion(sample_path("walk.bvh.gz"))
    assert walk.fps == pytest.approx(30.0) and walk.num_frames > 60
    with pytest.raises(ValueError, match=r"no sample file 'x\.bvh'"):
        sample_path("x.bvh")
