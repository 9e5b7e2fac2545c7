"""npz characters: world bind-pose vertices, normalised weights, rest skinning, bad files."""

from __future__ import annotations

import io as stdio
from pathlib import Path

import numpy as np
import pytest
import torch

from star_retarget import io
from star_retarget.core import CANONICAL_JOINTS
from star_retarget.errors import StarInputError
from star_retarget.geometry import forward_kinematics, skin
from star_retarget.io import npz

CHARACTERS = (
    "AJ", "Big_Vegas", "Castle_Guard", "Goblin_D_Shareyko", "Kaya", "Man", "Mousey",
    "Mutant", "Ortiz", "Peasant_Man", "Sporty_Granny", "Warrok_W_Kurniawan", "XBot",
)  # fmt: skip


def tiny_npz_fields(seed: int = 0) -> dict[str, np.ndarray]:
    """A 4-vertex, 2-face character on the canonical joints."""
    rng = np.random.default_rng(seed)
    weights = rng.uniform(0.0, 1.0, (4, 22)).astype(np.float32)
    weights[0] *= 0.997 / weights[0].sum()  # like the shared meshes: rows sum to 1 +- 0.3 %
    weights[1:] /= weights[1:].sum(axis=1, keepdims=True)
    return {
        "rest_vertices": rng.normal(size=(4, 3)).astype(np.float32),
        "rest_faces": np.array([[0, 1, 2], [0, 2, 3]], dtype=np.int32),
        "skinning_weights": weights,
        "skeleton": rng.normal(size=(22, 3)).astype(np.float32) * 10,
        "joint_names": np.array(CANONICAL_JOINTS),
        "subject": np.array("Tiny"),
    }


def read_fields(fields: dict[str, np.ndarray], name: str = "tiny.npz"):
    buffer = stdio.BytesIO()
    np.savez(buffer, **fields)
    buffer.seek(0)
    return npz.read_character(buffer, Path(name))


def test_vertices_are_world_bind_pose() -> None:
    fields = tiny_npz_fields()
    character = read_fields(fields)
    expected = fields["rest_vertices"].astype(np.float64) + fields["skeleton"][0]
    np.testing.assert_array_equal(character.rest_vertices_cm, expected)
    assert character.name == "Tiny"
    assert character.skeleton.is_canonical


def test_weights_are_renormalised() -> None:
    fields = tiny_npz_fields()
    character = read_fields(fields)
    # float64 division of float32 inputs: rows sum to 1 to rounding.
    np.testing.assert_allclose(character.skinning_weights.sum(axis=1), 1.0, atol=1e-12)
    np.testing.assert_array_equal(
        character.vertex_part, np.argmax(fields["skinning_weights"], axis=1)
    )


def test_name_falls_back_to_the_file_stem() -> None:
    fields = tiny_npz_fields()
    del fields["subject"]
    assert read_fields(fields, "Somebody.npz").name == "Somebody"


def test_missing_field_is_named() -> None:
    fields = tiny_npz_fields()
    del fields["skeleton"]
    with pytest.raises(StarInputError, match="missing npz field 'skeleton'"):
        read_fields(fields)


def test_not_a_zip_file() -> None:
    with pytest.raises(StarInputError, match="not a readable npz file"):
        npz.read_character(stdio.BytesIO(b"PK\x03\x04 broken"), Path("bad.npz"))


def test_a_bare_npy_array_is_not_a_character() -> None:
    buffer = stdio.BytesIO()
    np.save(buffer, np.zeros(3))
    buffer.seek(0)
    with pytest.raises(StarInputError, match="not an npz archive"):
        npz.read_character(buffer, Path("bad.npz"))


def test_non_canonical_joint_names_are_rejected() -> None:
    fields = tiny_npz_fields()
    fields["joint_names"] = np.array(CANONICAL_JOINTS[::-1])
    with pytest.raises(StarInputError, match="joint_names are not the canonical 22"):
        read_fields(fields)


def test_wrong_weight_shape_is_an_input_error() -> None:
    fields = tiny_npz_fields()
    fields["skinning_weights"] = fields["skinning_weights"][:, :21]
    with pytest.raises(StarInputError, match="malformed character: skinning_weights"):
        read_fields(fields)


@pytest.mark.parametrize("name", CHARACTERS)
def test_rest_pose_skins_to_the_rest_mesh(shared_data: Path, name: str) -> None:
    character = io.load_character(shared_data / "mixamo/characters" / f"{name}.npz")
    skeleton = character.skeleton
    offsets = torch.tensor(skeleton.offsets_cm)
    identity = torch.zeros(22, 4, dtype=torch.float64)
    identity[:, 0] = 1.0
    rotations, positions = forward_kinematics(identity, offsets, skeleton.parents)
    # FK of the rest skeleton gives the cumulative offsets (float64 sums of 22 terms).
    np.testing.assert_allclose(positions.numpy(), skeleton.rest_positions_cm, atol=1e-9)
    expected_rest = np.zeros((22, 3))
    for j, p in enumerate(skeleton.parents):
        expected_rest[j] = skeleton.offsets_cm[j] + (expected_rest[p] if p >= 0 else 0.0)
    np.testing.assert_allclose(positions.numpy(), expected_rest, atol=1e-9)
    vertices, _ = skin(
        torch.tensor(character.rest_vertices_cm),
        torch.tensor(character.skinning_weights),
        positions,
        rotations,
        positions,
    )
    # Acceptance: the rest pose reproduces rest_vertices to < 1e-4 cm.
    error = float((vertices - torch.tensor(character.rest_vertices_cm)).abs().max())
    assert error < 1e-4, f"{name}: {error} cm"
