"""Root-motion policies: height (Decision 2), legs, in_place, source."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from star_retarget.data.humanoid import SLIM, STOUT, make_humanoid
from star_retarget.data.procedural import walk_and_clap
from star_retarget.errors import StarError
from star_retarget.geometry.representation import height_cm, scale_displacement
from star_retarget.retarget import retarget
from star_retarget.retarget.root import (
    ROOT_POLICIES,
    leg_length_cm,
    root_displacement,
    root_scales,
)


@pytest.fixture(scope="module")
def slim():
    return make_humanoid(SLIM)


@pytest.fixture(scope="module")
def stout():
    return make_humanoid(STOUT)


def _offsets(character) -> torch.Tensor:
    return torch.tensor(character.skeleton.offsets_cm)


def test_leg_length_is_the_hip_height_above_the_lowest_foot_joint(slim) -> None:
    rest = slim.skeleton.rest_positions_cm
    expected = rest[0, 1] - rest[[8, 9, 12, 13], 1].min()
    assert leg_length_cm(_offsets(slim)) == pytest.approx(expected)
    # The humanoid's hips sit at its leg + ankle + hip drop fractions of stature.
    assert leg_length_cm(_offsets(slim)) > 0.48 * SLIM.stature_cm


def test_policies_scale_the_displacement(slim, stout) -> None:
    d = torch.tensor([[1.0, 2.0, 3.0, 0.1]], dtype=torch.float64)
    a, b = _offsets(slim), _offsets(stout)
    h = float(height_cm(b) / height_cm(a))
    legs = leg_length_cm(b) / leg_length_cm(a)
    expected = {
        "height": [h, 2 * h, 3 * h, 0.1],
        "legs": [legs, 2 * legs, 3 * legs, 0.1],
        "in_place": [0.0, 2 * legs, 0.0, 0.1],
        "source": [1.0, 2.0, 3.0, 0.1],
    }
    assert set(expected) == set(ROOT_POLICIES)
    for policy, values in expected.items():
        torch.testing.assert_close(root_displacement(d, policy, a, b)[0], d.new_tensor(values))
    # height is Decision 2's rule exactly.
    assert torch.equal(
        root_displacement(d, "height", a, b),
        scale_displacement(d, float(height_cm(a)), float(height_cm(b))),
    )
    assert root_scales("legs", a, b) == (legs, legs)


def test_unknown_policy_is_a_star_error(slim) -> None:
    with pytest.raises(StarError, match="unknown root policy 'hips'; known: height, legs"):
        root_scales("hips", _offsets(slim), _offsets(slim))


def test_retarget_root_policies(slim, stout) -> None:
    clip = walk_and_clap(slim.skeleton, fps=30.0, walk_s=1.5, clap_s=0.5)
    path = {}
    for policy in ROOT_POLICIES:
        result = retarget(clip, slim, stout, root=policy)
        path[policy] = result.root_positions_cm - result.root_positions_cm[0]
    source = clip.root_positions_cm - clip.root_positions_cm[0]
    legs = leg_length_cm(_offsets(stout)) / leg_length_cm(_offsets(slim))
    np.testing.assert_allclose(path["source"], source, atol=1e-9)
    np.testing.assert_allclose(path["legs"], legs * source, atol=1e-9)
    np.testing.assert_allclose(path["in_place"][:, [0, 2]], 0.0, atol=1e-9)
    np.testing.assert_allclose(path["in_place"][:, 1], path["legs"][:, 1], atol=1e-9)
    # The default is legs (the product default; the benchmark keeps height).
    np.testing.assert_allclose(
        retarget(clip, slim, stout).root_positions_cm
        - retarget(clip, slim, stout).root_positions_cm[0],
        path["legs"],
        atol=0,
    )
