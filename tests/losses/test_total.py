"""L_all (``retarget_loss``): the weighted sum of the terms, one L_lp with a reusable reference
assignment, and the model-facing path on a device that is not the CPU."""

from __future__ import annotations

import math
from pathlib import Path

import pytest
import torch
from torch.testing import assert_close

from star_retarget.config import config_from_dict
from star_retarget.core import CANONICAL_PARENTS, LIMB_JOINTS
from star_retarget.errors import StarInputError
from star_retarget.geometry import forward_kinematics, quat_normalize
from star_retarget.io import load_character
from star_retarget.losses import (
    LossConfig,
    PenetrationGroup,
    constraint_loss,
    default_joint_weights,
    joint_vector_loss,
    limb_penetration_loss,
    loss_preset,
    nearest_references,
    retarget_loss,
    sample_limb_vertices,
    temporal_consistency_loss,
    twist_loss,
)


@pytest.fixture(scope="module")
def kaya(shared_data: Path):
    return load_character(shared_data / "mixamo" / "characters" / "Kaya.npz")


def _samples(character, generator: torch.Generator):
    return sample_limb_vertices(
        character.rest_vertices_cm,
        character.rest_vertex_normals,
        character.skinning_weights,
        character.limb_vertex_idx,
        generator,
        50,
        400,
    )


def _batch(kaya, batch: int = 2, frames: int = 8, seed: int = 0, device: str = "cpu"):
    gen = torch.Generator().manual_seed(seed)
    offsets = torch.tensor(kaya.skeleton.offsets_cm, dtype=torch.float32)
    q_a = quat_normalize(
        torch.tensor([1.0, 0, 0, 0]) + 0.3 * torch.randn(batch, frames, 22, 4, generator=gen)
    )
    q_b = q_a.clone()
    q_b[..., list(LIMB_JOINTS), :] = quat_normalize(
        q_b[..., list(LIMB_JOINTS), :] + 0.2 * torch.randn(batch, frames, 10, 4, generator=gen)
    )
    _, x_a = forward_kinematics(q_a, offsets, CANONICAL_PARENTS)
    samples = _samples(kaya, gen)
    return (q_b.to(device), q_a.to(device), offsets.to(device), x_a.to(device),
            samples.to(device))  # fmt: skip


def test_total_is_the_weighted_sum_of_the_terms(kaya) -> None:
    q_b, q_a, offsets, x_a, samples = _batch(kaya)
    config = loss_preset("code")
    group = PenetrationGroup(torch.arange(2), offsets, samples)
    total, terms = retarget_loss(config, q_b, q_a, offsets, offsets, x_a, [group])
    assert set(terms) == {"con", "lp", "tc", "j", "twist"}  # code preset: no L_rec, L_t, L_sdf
    weights = default_joint_weights()
    rotations_b, positions_b = forward_kinematics(q_b, offsets, CANONICAL_PARENTS)
    rotations_a, positions_copy = forward_kinematics(q_a, offsets, CANONICAL_PARENTS)
    expected = {
        "con": constraint_loss(positions_b, positions_copy, q_b, q_a, weights),
        "lp": limb_penetration_loss(q_b, offsets, CANONICAL_PARENTS, samples),
        "tc": temporal_consistency_loss(positions_b, x_a, weights),
        "j": joint_vector_loss(rotations_b, rotations_a, weights),
        "twist": twist_loss(q_b, math.radians(100.0)),
    }
    for name, value in expected.items():
        assert_close(terms[name], value, msg=name)
    assert_close(total, sum(config.weight(name) * value for name, value in expected.items()))
    assert terms["lp"].item() > 0  # random limb rotations do cross the body


def test_penetration_groups_split_a_batch_without_changing_l_lp(kaya) -> None:
    q_b, q_a, offsets, x_a, samples = _batch(kaya, batch=3)
    config = LossConfig(lambda_con=0, lambda_tc=0, lambda_j=0, lambda_twist=0)
    whole = PenetrationGroup(torch.arange(3), offsets, samples)
    parts = [PenetrationGroup(torch.tensor([0, 2]), offsets, samples),
             PenetrationGroup(torch.tensor([1]), offsets, samples)]  # fmt: skip
    one, _ = retarget_loss(config, q_b, q_a, offsets, offsets, x_a, [whole])
    two, _ = retarget_loss(config, q_b, q_a, offsets, offsets, x_a, parts)
    assert_close(one, two)
    # An item in no group (a mesh-less self pair) adds no penetration but counts as frames.
    partial, _ = retarget_loss(config, q_b, q_a, offsets, offsets, x_a, parts[:1])
    assert 0 < partial.item() < one.item()


def test_groups_on_two_meshes_give_each_mesh_its_own_l_lp_bit_for_bit(kaya, shared_data) -> None:
    # retarget_loss poses every group's items in one FK call; per group it must be the loss of
    # that group's items alone on its own mesh and skeleton, to the last bit.
    q_b, q_a, offsets, x_a, samples = _batch(kaya, batch=3)
    vegas = load_character(shared_data / "mixamo" / "characters" / "Big_Vegas.npz")
    vegas_offsets = torch.tensor(vegas.skeleton.offsets_cm, dtype=torch.float32)
    vegas_samples = _samples(vegas, torch.Generator().manual_seed(1))
    frames = torch.tensor([[0, 3, 5], [1, 2, 7], [4, 5, 6]])
    meshes = [
        (torch.tensor([0, 2]), offsets, samples),
        (torch.tensor([1]), vegas_offsets, vegas_samples),
    ]
    groups = [PenetrationGroup(i, o, s, frames=frames[i]) for i, o, s in meshes]
    config = LossConfig(lambda_con=0, lambda_tc=0, lambda_j=0, lambda_twist=0)
    _, terms = retarget_loss(config, q_b, q_a, offsets, offsets, x_a, groups)
    expected = q_b.new_zeros(())
    for items, mesh_offsets, mesh_samples in meshes:
        posed = q_b[items].gather(1, frames[items][..., None, None].expand(-1, -1, 22, 4))
        loss = limb_penetration_loss(
            posed, mesh_offsets, CANONICAL_PARENTS, mesh_samples, mask=torch.ones(posed.shape[:2])
        )
        expected = expected + loss * (len(items) * 8 / 24)
    assert torch.equal(terms["lp"], expected)
    assert terms["lp"].item() > 0


def test_a_reused_assignment_is_the_exact_loss_at_its_own_pose(kaya) -> None:
    q_b, _, offsets, _, samples = _batch(kaya)
    idx = nearest_references(q_b, offsets, CANONICAL_PARENTS, samples)
    assert idx.shape == q_b.shape[:2] + (sum(samples.query_counts),)
    exact = limb_penetration_loss(q_b, offsets, CANONICAL_PARENTS, samples)
    reused = limb_penetration_loss(q_b, offsets, CANONICAL_PARENTS, samples, idx)
    assert_close(reused, exact)
    brute = nearest_references(q_b, offsets, CANONICAL_PARENTS, samples, search="brute")
    assert (brute == idx).float().mean() > 0.999  # the same neighbours up to exact ties
    # The cap bounds every query's contribution: no more than the cap on average.
    capped = limb_penetration_loss(q_b, offsets, CANONICAL_PARENTS, samples, max_depth_cm=0.5)
    assert 0 < capped.item() <= min(0.5, exact.item())


def test_paper_preset_splits_rec_and_con_by_self_pairs(kaya) -> None:
    q_b, q_a, offsets, x_a, _ = _batch(kaya)
    config = loss_preset("paper")
    _, terms = retarget_loss(config, q_b, q_a, offsets, offsets, x_a, is_self=torch.tensor([1, 0]))
    assert {"rec", "con"} <= set(terms) and "twist" not in terms
    with pytest.raises(ValueError, match="L_sdf"):
        retarget_loss(LossConfig(lambda_sdf=1.0), q_b, q_a, offsets, offsets, x_a)


def test_the_model_facing_path_runs_on_another_device(kaya) -> None:
    # On the meta device every tensor has a shape and no data: any constant made on the CPU
    # inside the path, or any .numpy() / k-d tree on the way, fails here.
    device = "cuda" if torch.cuda.is_available() else "meta"
    q_b, q_a, offsets, x_a, samples = _batch(kaya, device=device)
    q_b.requires_grad_(True)
    group = PenetrationGroup(torch.arange(2, device=device), offsets, samples)
    total, terms = retarget_loss(loss_preset("code"), q_b, q_a, offsets, offsets, x_a, [group])
    total.backward()
    assert total.device.type == device and q_b.grad is not None and q_b.grad.device.type == device
    assert set(terms) == {"con", "lp", "tc", "j", "twist"}


def test_loss_config_rejects_a_bad_cap() -> None:
    with pytest.raises(StarInputError, match="lp_max_depth_cm must be > 0"):
        config_from_dict(LossConfig, {"lp_max_depth_cm": "-1"}, "x.yaml")
