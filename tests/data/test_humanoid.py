"""Parametric humanoids: closed outward meshes, smooth weights, parts, floor, rest Pen 0."""

from __future__ import annotations

from collections import Counter

import numpy as np
import pytest
import scipy.sparse
import scipy.sparse.csgraph
import torch

from star_retarget.core import CANONICAL_JOINTS
from star_retarget.data.humanoid import (
    SLIM,
    STOUT,
    HumanoidBuild,
    _chain_weights,
    hand_contact_cm,
    humanoid_skeleton,
    make_humanoid,
)
from star_retarget.metrics import penetration_rate

BUILDS = (SLIM, STOUT, HumanoidBuild("Average"))


@pytest.fixture(scope="module", params=BUILDS, ids=lambda b: b.name)
def character(request):
    return make_humanoid(request.param)


def test_skeleton_is_canonical_t_pose(character) -> None:
    skeleton = character.skeleton
    rest = skeleton.rest_positions_cm
    assert skeleton.is_canonical
    # Left is +X when facing +Z with Y up; arms are horizontal, toes point forward.
    assert rest[CANONICAL_JOINTS.index("LeftHand"), 0] > rest[15, 0] > rest[14, 0] > 0
    assert rest[CANONICAL_JOINTS.index("RightHand"), 0] < rest[19, 0] < 0
    assert rest[17, 1] == pytest.approx(rest[15, 1])
    assert rest[9, 2] > rest[8, 2]
    assert rest[5, 1] > rest[4, 1] > rest[0, 1] > rest[7, 1] > rest[8, 1] > 0


def test_every_component_is_closed_and_outward(character) -> None:
    faces = character.faces
    directed = Counter(
        (int(a), int(b)) for f in faces for a, b in ((f[0], f[1]), (f[1], f[2]), (f[2], f[0]))
    )
    # Closed and consistently oriented: every directed edge once, and its reverse once.
    assert all(n == 1 and directed[(b, a)] == 1 for (a, b), n in directed.items())
    v = character.rest_vertices_cm
    num_vertices = len(v)
    edges = scipy.sparse.coo_matrix(
        (np.ones(3 * len(faces)), (faces.ravel(), np.roll(faces, 1, axis=1).ravel())),
        shape=(num_vertices, num_vertices),
    )
    num_parts, label = scipy.sparse.csgraph.connected_components(edges, directed=False)
    assert num_parts == 10  # torso, neck+head, 2 clavicles, 2 arms, 2 legs, 2 feet
    signed = np.einsum("ij,ij->i", v[faces[:, 0]], np.cross(v[faces[:, 1]], v[faces[:, 2]])) / 6
    volumes = np.bincount(label[faces[:, 0]], weights=signed, minlength=num_parts)
    assert (volumes > 0).all()  # outward normals, as Decision 4 needs


def test_weights_are_smooth_and_every_joint_owns_vertices(character) -> None:
    w = character.skinning_weights
    np.testing.assert_allclose(w.sum(axis=1), 1.0, atol=1e-12)  # float64 sums
    assert w.min() >= 0
    assert (w > 0).sum(axis=1).max() == 2  # at most two bones blend at a ring
    assert (np.bincount(character.vertex_part, minlength=22) > 0).all()


def test_feet_on_the_floor_and_stature(character) -> None:
    v = character.rest_vertices_cm
    build = next(b for b in BUILDS if b.name == character.name)
    assert 0.0 <= v[:, 1].min() < 0.01 * build.stature_cm
    # The head's rounded cap overshoots a sphere by a few percent.
    assert v[:, 1].max() == pytest.approx(build.stature_cm, rel=0.05)


def test_rest_pose_does_not_penetrate(character) -> None:
    v = torch.tensor(character.rest_vertices_cm)[None]
    n = torch.tensor(character.rest_vertex_normals)[None]
    groups = [(torch.tensor(q), torch.tensor(r)) for q, r in character.limb_vertex_idx.values()]
    assert float(penetration_rate(v, n, groups)) == 0.0


def test_builds_differ_in_height() -> None:
    assert make_humanoid(SLIM).height_cm > 1.4 * make_humanoid(STOUT).height_cm
    assert (
        humanoid_skeleton(SLIM).offsets_cm[0, 1] > 1.5 * humanoid_skeleton(STOUT).offsets_cm[0, 1]
    )


def test_hand_contact_scales_with_the_build() -> None:
    reach, half = hand_contact_cm(SLIM)
    reach2, half2 = hand_contact_cm(
        HumanoidBuild("Big", stature_cm=2 * SLIM.stature_cm, girth=SLIM.girth)
    )
    assert (reach2, half2) == pytest.approx((2 * reach, 2 * half))


def test_chain_weights_blend_to_half_at_joints() -> None:
    arcs = np.array([-1.0, 0.0, 1.0, 5.0, 9.0, 10.0, 11.0, 30.0])
    w = _chain_weights(arcs, [0.0, 10.0], [3, 14, 15])
    np.testing.assert_allclose(w.sum(1), 1.0, atol=1e-15)
    assert w[1, 3] == w[1, 14] == 0.5  # at a joint: 50/50
    assert w[5, 14] == w[5, 15] == 0.5
    assert w[3, 14] == 1.0  # mid-bone: the bone alone
    assert w[7, 15] == 1.0
    # Linear fall-off over 0.35 x 10 cm: 1 cm from the joint leaves 0.5 (1 - 1/3.5).
    assert w[2, 3] == pytest.approx(0.5 * (1 - 1 / 3.5))
    assert w[0, 3] == pytest.approx(1 - 0.5 * (1 - 1 / 3.5))


@pytest.mark.parametrize(
    "kwargs", [{"stature_cm": 0.0}, {"girth": -1.0}, {"belly": 0.3}, {"leg": 0.8}, {"head": 0.0}]
)
def test_bad_build_is_rejected(kwargs) -> None:
    with pytest.raises(ValueError):
        HumanoidBuild("Bad", **kwargs)
