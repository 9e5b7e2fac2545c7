"""L_lp (Decision 4): sampler, analytic values, gradcheck, real characters, metric agreement."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from star_retarget.core import CANONICAL_PARENTS
from star_retarget.geometry import euler_to_quat, forward_kinematics, quat_identity
from star_retarget.geometry.posing import skin_character
from star_retarget.losses import (
    limb_penetration_depths,
    limb_penetration_loss,
    sample_limb_vertices,
)

# A two-joint toy: joint 0 at the origin carries a unit "body" sphere of references (outward
# normals); joint 1, 1.5 cm along +X, carries one limb's two queries at x = 2.2 and 2.6.
TOY_PARENTS = (-1, 0)
TOY_OFFSETS = torch.tensor([[0.0, 0.0, 0.0], [1.5, 0.0, 0.0]], dtype=torch.float64)


def _toy_samples(num_sphere: int = 400, seed: int = 0):
    gen = torch.Generator().manual_seed(seed)
    sphere = torch.randn(num_sphere, 3, generator=gen, dtype=torch.float64)
    sphere = sphere / sphere.norm(dim=-1, keepdim=True)
    queries = torch.tensor([[2.2, 0.0, 0.0], [2.6, 0.0, 0.0]], dtype=torch.float64)
    vertices = torch.cat((sphere, queries)).numpy()
    normals = torch.cat((sphere, torch.zeros_like(queries))).numpy()
    weights = np.zeros((len(vertices), 2))
    weights[:num_sphere, 0] = 1.0
    weights[num_sphere:, 1] = 1.0
    groups = {"limb": (np.arange(num_sphere, num_sphere + 2), np.arange(num_sphere))}
    return sample_limb_vertices(
        vertices, normals, weights, groups, gen, None, None, dtype=torch.float64
    )


def _folded(yaw_rad: torch.Tensor) -> torch.Tensor:
    """(..., 2, 4) rotations: joint 0 identity, joint 1 turned about +Y by ``yaw_rad``."""
    zeros = torch.zeros_like(yaw_rad)
    limb = euler_to_quat(torch.stack((zeros, yaw_rad, zeros), dim=-1), "XYZ")
    return torch.stack((quat_identity(tuple(yaw_rad.shape), like=yaw_rad), limb), dim=-2)


def test_rest_pose_is_outside_and_costs_nothing() -> None:
    samples = _toy_samples()
    rest = quat_identity((1, 2), like=TOY_OFFSETS)
    phi = limb_penetration_depths(rest, TOY_OFFSETS, TOY_PARENTS, samples)[0]
    assert (phi < 0).all()
    assert limb_penetration_loss(rest, TOY_OFFSETS, TOY_PARENTS, samples).item() == 0.0


def test_limb_folded_into_the_body_penetrates_by_its_depth() -> None:
    samples = _toy_samples()
    # 180° about Y around joint 1 (x = 1.5) takes the queries to x = 0.8 and 0.4.
    folded = _folded(torch.tensor([torch.pi], dtype=torch.float64))
    phi = limb_penetration_depths(folded, TOY_OFFSETS, TOY_PARENTS, samples)[0]
    # Depth 1 − |x|; the nearest of 400 sphere points is within ~0.15 rad: atol 0.03.
    torch.testing.assert_close(
        phi[0], torch.tensor([0.2, 0.6], dtype=torch.float64), atol=0.03, rtol=0
    )
    loss = limb_penetration_loss(folded, TOY_OFFSETS, TOY_PARENTS, samples)
    torch.testing.assert_close(loss, phi.relu().sum() / 2)  # Eq. 7: / (frames · N_l)


def test_mask_counts_only_valid_frames() -> None:
    samples = _toy_samples()
    rotations = _folded(torch.tensor([[0.0, torch.pi]], dtype=torch.float64))  # rest, folded
    phi = limb_penetration_depths(rotations, TOY_OFFSETS, TOY_PARENTS, samples)[0]
    folded_only = torch.tensor([[0.0, 1.0]], dtype=torch.float64)
    rest_only = torch.tensor([[1.0, 0.0]], dtype=torch.float64)
    loss = limb_penetration_loss(rotations, TOY_OFFSETS, TOY_PARENTS, samples, mask=folded_only)
    torch.testing.assert_close(loss, phi[0, 1].relu().sum() / 2)
    assert (
        limb_penetration_loss(rotations, TOY_OFFSETS, TOY_PARENTS, samples, mask=rest_only).item()
        == 0.0
    )


def test_loss_gradcheck_float64() -> None:
    samples = _toy_samples(num_sphere=60)
    gen = torch.Generator().manual_seed(3)
    # Joint 1 only: the references ride on joint 0 and are detached by design (Decision 4),
    # so a finite difference that moved them would not be the loss's gradient.
    limb = euler_to_quat(
        torch.tensor([[0.0, torch.pi, 0.0], [0.1, 2.9, 0.2]], dtype=torch.float64)
        + 0.05 * torch.randn(2, 3, generator=gen, dtype=torch.float64),
        "XYZ",
    ).requires_grad_(True)
    root = quat_identity((2,), like=TOY_OFFSETS)

    def loss_of(q: torch.Tensor) -> torch.Tensor:
        return limb_penetration_loss(
            torch.stack((root, q), dim=-2), TOY_OFFSETS, TOY_PARENTS, samples
        )

    assert loss_of(limb).item() > 0
    assert torch.autograd.gradcheck(loss_of, (limb,))


def test_sampler_draws_with_replacement_reproducibly() -> None:
    vertices = np.arange(30, dtype=np.float64).reshape(10, 3)
    normals = np.tile([0.0, 1.0, 0.0], (10, 1))
    weights = np.eye(2)[np.arange(10) % 2]
    groups = {
        "a": (np.array([0, 1]), np.arange(2, 10)),
        "b": (np.array([], dtype=np.int64), np.arange(5)),
    }
    s1 = sample_limb_vertices(
        vertices, normals, weights, groups, torch.Generator().manual_seed(7), 5, 20
    )
    s2 = sample_limb_vertices(
        vertices, normals, weights, groups, torch.Generator().manual_seed(7), 5, 20
    )
    assert s1.limb_names == ("a", "b")
    assert s1.query_counts == (5, 0) and s1.reference_counts == (20, 20)
    assert torch.equal(s1.reference_vertices, s2.reference_vertices)
    assert s1.query_vertices.dtype == torch.float32
    # Draws come from the group only: limb a's references are vertices 2..9 (x = 6..27).
    assert s1.reference_vertices[:20, 0].min() >= 6
    with pytest.raises(ValueError, match="no reference"):
        sample_limb_vertices(
            vertices,
            normals,
            weights,
            {"c": (np.array([0]), np.array([]))},
            torch.Generator(),
            5,
            5,
        )
    with pytest.raises(ValueError, match=">= 1"):
        sample_limb_vertices(vertices, normals, weights, groups, torch.Generator(), 0, 5)


# ---- real characters (../shared/data) -------------------------------------------------------

REAL = ("AJ", "Big_Vegas", "Kaya", "Sporty_Granny", "Mousey")
# float32 as in training; the T-pose bound below is far above float32 rounding (1e-5 cm).


def _character(shared_data: Path, name: str):
    from star_retarget.io import load_character

    return load_character(shared_data / "mixamo" / "characters" / f"{name}.npz")


def _full_samples(character, dtype=torch.float64):
    return sample_limb_vertices(
        character.rest_vertices_cm,
        character.rest_vertex_normals,
        character.skinning_weights,
        character.limb_vertex_idx,
        torch.Generator().manual_seed(0),
        None,
        None,
        dtype=dtype,
    )


def test_tpose_residual_is_small(shared_data: Path) -> None:
    # Measured T-pose L_lp (all vertices, float64): AJ 0.0002, Big_Vegas 0.031, Kaya 0.001,
    # Sporty_Granny 0.0007, Mousey 0.036 cm. Not 0: a few upper-arm vertices have a far
    # (17-29 cm) torso nearest vertex whose normal faces away, a false positive of the
    # nearest-vertex sign test that the metric counts alike. Bulky meshes are worse (Mutant
    # 0.70, Warrok 1.97 cm) and are left out. Bound: 0.1 cm, about 3x the largest value here.
    for name in REAL:
        character = _character(shared_data, name)
        offsets = torch.tensor(character.skeleton.offsets_cm, dtype=torch.float32)
        rest = quat_identity((1, 22), like=offsets)
        samples = _full_samples(character, dtype=torch.float32)
        loss = limb_penetration_loss(rest, offsets, CANONICAL_PARENTS, samples)
        assert 0.0 <= loss.item() < 0.1, name


def _clip(shared_data: Path, rig: str, name: str, frames: slice):
    from star_retarget.io import load_motion

    motion = load_motion(shared_data / "mixamo" / "motions" / "san" / rig / f"{name}.bvh.gz")
    return torch.tensor(motion.rotations[frames])


def test_matches_the_penetration_metric_on_real_frames(shared_data: Path) -> None:
    from star_retarget.metrics import penetration_counts

    character = _character(shared_data, "Big_Vegas")
    # Appendix A: Baseball Pitching frames 0-119 on Big_Vegas penetrate 15.6 %; every 12th frame.
    rotations = _clip(shared_data, "BigVegas", "Baseball Pitching", slice(0, 120, 12))
    offsets = torch.tensor(character.skeleton.offsets_cm)
    samples = _full_samples(character)
    counts = {}
    for search in ("brute", "kdtree"):
        depths = limb_penetration_depths(
            rotations, offsets, CANONICAL_PARENTS, samples, search=search
        )
        counts[search] = sum((phi > 0).sum(-1) for phi in depths)  # (T,)
    loss_count = counts["brute"]
    assert torch.equal(loss_count, counts["kdtree"])
    assert (
        loss_count.sum() > 0
        and limb_penetration_loss(rotations, offsets, CANONICAL_PARENTS, samples).item() > 0.1
    )

    g_rot, g_pos = forward_kinematics(rotations, offsets, CANONICAL_PARENTS)
    vertices, normals = skin_character(character, g_rot, g_pos, with_normals=True)
    groups = [
        (torch.as_tensor(q), torch.as_tensor(r)) for q, r in character.limb_vertex_idx.values()
    ]
    for search in ("kdtree", "brute"):
        metric_count = penetration_counts(vertices, normals, groups, search=search)
        assert torch.equal(loss_count, metric_count), search
