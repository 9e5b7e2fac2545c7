"""Issue 4 acceptance: gradient steps on L_lp + L_con remove penetration on a real clip."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

from star_retarget.core import CANONICAL_PARENTS
from star_retarget.geometry import forward_kinematics, quat_identity, quat_normalize, skin
from star_retarget.losses import (
    constraint_loss,
    default_joint_weights,
    limb_penetration_loss,
    loss_preset,
    sample_limb_vertices,
)

STEPS = 50
LR = 0.003  # Adam step on raw quaternion components
# Decision 3: the joints the network changes (thighs, shins, clavicles, arms, forearms).
LIMB_JOINTS = (6, 7, 10, 11, 14, 15, 16, 18, 19, 20)


def _pen_percent(character, rotations: torch.Tensor, offsets: torch.Tensor) -> float:
    """Pen % of Decision 5 on all vertices, the mesh's own skeleton."""
    from star_retarget.metrics import penetration_rate

    _, bind = forward_kinematics(quat_identity((22,), like=offsets), offsets, CANONICAL_PARENTS)
    g_rot, g_pos = forward_kinematics(rotations, offsets, CANONICAL_PARENTS)
    vertices, normals = skin(
        torch.tensor(character.rest_vertices_cm, dtype=offsets.dtype),
        torch.tensor(character.skinning_weights, dtype=offsets.dtype),
        bind,
        g_rot,
        g_pos,
        rest_normals=torch.tensor(character.rest_vertex_normals, dtype=offsets.dtype),
    )
    groups = [(torch.tensor(q), torch.tensor(r)) for q, r in character.limb_vertex_idx.values()]
    return 100.0 * penetration_rate(vertices, normals, groups).mean().item()


def descend(shared_data: Path, steps: int = STEPS) -> dict[str, float]:
    """Adam on the limb joints' Q of Big_Vegas "Baseball Pitching" frames 0-119 (Pen 15.6 %)."""
    from star_retarget.io import load_character, load_motion
    from star_retarget.metrics import mse

    root = shared_data / "mixamo"
    character = load_character(root / "characters" / "Big_Vegas.npz")
    clip = load_motion(root / "motions" / "san" / "BigVegas" / "Baseball Pitching.bvh.gz")
    start = torch.tensor(clip.rotations[:120], dtype=torch.float32)[None]  # (1, 120, 22, 4)
    offsets = torch.tensor(character.skeleton.offsets_cm, dtype=torch.float32)
    config = loss_preset("code")
    samples = sample_limb_vertices(
        character.rest_vertices_cm,
        character.rest_vertex_normals,
        character.skinning_weights,
        character.limb_vertex_idx,
        torch.Generator().manual_seed(0),
        config.num_limb_vertices,
        config.num_reference_vertices,
    )
    weights = default_joint_weights(config.attention_weight)
    _, start_positions = forward_kinematics(start, offsets, CANONICAL_PARENTS)
    q = start[..., list(LIMB_JOINTS), :].clone().requires_grad_(True)
    optimizer = torch.optim.Adam([q], lr=LR)
    for _ in range(steps):
        rotations = start.clone()
        rotations[..., list(LIMB_JOINTS), :] = quat_normalize(q)
        _, positions = forward_kinematics(rotations, offsets, CANONICAL_PARENTS)
        loss = config.lambda_lp * limb_penetration_loss(
            rotations, offsets, CANONICAL_PARENTS, samples
        ) + config.lambda_con * constraint_loss(
            positions, start_positions, rotations, start, weights
        )
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
    result = start.clone()
    result[..., list(LIMB_JOINTS), :] = quat_normalize(q.detach())
    _, positions = forward_kinematics(result, offsets, CANONICAL_PARENTS)
    # Decision 5 MSE_lc on local positions: same root, so FK of the mesh skeleton suffices.
    return {
        "pen_before": _pen_percent(character, start[0], offsets),
        "pen_after": _pen_percent(character, result[0], offsets),
        "mse_lc": mse(positions[0], start_positions[0], character.height_cm).mean().item(),
    }


@pytest.mark.slow
def test_descent_halves_penetration(shared_data: Path) -> None:
    got = descend(shared_data)
    assert got["pen_after"] <= 0.5 * got["pen_before"], got
    # "Small": below Copy's MSE_lc to GT on the shared data (0.0112, Appendix A), i.e. less
    # than two Mixamo characters' own poses of one motion differ. Measured: Pen 15.64 % ->
    # 2.30 %, MSE_lc 0.0091.
    assert got["mse_lc"] < 0.0112, got


if __name__ == "__main__":
    from tests.conftest import SHARED_DATA

    print(descend(SHARED_DATA))
