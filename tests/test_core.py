"""Character's vertex groups (Decision 4): coincident vertices are one reference."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from star_retarget.core import LIMBS, Character, Skeleton


def _character(vertices: np.ndarray, parts: list[int]) -> Character:
    weights = np.zeros((len(vertices), 22))
    weights[np.arange(len(vertices)), parts] = 1.0
    skeleton = Skeleton.canonical(np.ones((22, 3)))
    return Character("toy", skeleton, vertices, np.zeros((0, 3)), weights)


def test_a_repeated_vertex_is_a_query_but_not_a_second_reference() -> None:
    # Vertices 1 and 3 coincide on the chest (part 3); 2 shares 1's position on another part.
    vertices = np.array([[0.0, 0, 0], [1, 2, 3], [1, 2, 3], [1, 2, 3], [5, 5, 5]])
    character = _character(vertices, [15, 3, 0, 3, 3])
    np.testing.assert_array_equal(character.first_of_coincident, [1, 1, 1, 0, 1])
    queries, references = character.limb_vertex_idx["left_arm"]
    np.testing.assert_array_equal(queries, [0])
    np.testing.assert_array_equal(references, [1, 2, 4])  # 3 is 1's twin; 2 has other weights


def test_real_seams_are_the_only_coincident_vertices(shared_data: Path) -> None:
    from star_retarget.io import load_character

    characters = shared_data / "mixamo" / "characters"
    repeats = {
        name: int((~load_character(characters / f"{name}.npz").first_of_coincident).sum())
        for name in ("Big_Vegas", "Sporty_Granny", "AJ", "Ortiz")
    }
    assert repeats == {"Big_Vegas": 20, "Sporty_Granny": 20, "AJ": 0, "Ortiz": 0}
    granny = load_character(characters / "Sporty_Granny.npz")
    for limb in LIMBS:
        queries, references = granny.limb_vertex_idx[limb.name]
        assert len(np.unique(granny.rest_vertices_cm[references], axis=0)) == len(references)
        assert len(queries) == len(granny.part_vertex_idx(limb.query_parts))


def test_reprs_are_short() -> None:
    # Issue 34: repr(Character) printed thousands of characters of arrays.
    from star_retarget.data.humanoid import SLIM, make_humanoid
    from star_retarget.data.procedural import walk_and_clap

    character = make_humanoid(SLIM)
    motion = walk_and_clap(character.skeleton, 10.0, walk_s=0.3, clap_s=0.1)
    assert repr(character) == "Character('Slim', 2778 vertices, 5516 faces, 22 joints, h 158.5 cm)"
    assert repr(character.skeleton) == "Skeleton(22 joints: Hips, Spine, Spine1, ...)"
    assert repr(motion) == (
        f"Motion('walk_and_clap', {motion.num_frames} frames at 10 fps"
        f" ({motion.duration_s:.2f} s), 22 joints)"
    )
    assert "1 frame at" in repr(motion.slice(0, 1))
