"""The build descriptor and shape augmentation (data.build) on the shared Mixamo characters."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from star_retarget.data.build import (
    BUILD_FEATURES,
    BuildRange,
    augment_build,
    build_descriptor,
    build_index,
    part_radii_cm,
    random_part_amounts,
)
from star_retarget.io import load_character


def _character(shared_data: Path, name: str):
    return load_character(shared_data / "mixamo" / "characters" / f"{name}.npz")


def test_descriptor_is_finite_scale_free_and_named(shared_data: Path) -> None:
    kaya = _character(shared_data, "Kaya")
    descriptor = build_descriptor(kaya)
    assert descriptor.shape == (len(BUILD_FEATURES),) and np.isfinite(descriptor).all()
    assert (descriptor[:9] > 0).all()  # every girth and section is a real extent
    # Twice the size, the same proportions: the same descriptor (everything is over h).
    from dataclasses import replace

    from star_retarget.core import Skeleton

    skeleton = kaya.skeleton
    doubled = replace(
        kaya,
        skeleton=Skeleton(skeleton.joint_names, skeleton.parents, 2.0 * skeleton.offsets_cm),
        rest_vertices_cm=2.0 * kaya.rest_vertices_cm,
    )
    assert np.allclose(build_descriptor(doubled), descriptor, rtol=1e-5, atol=1e-6)


def test_a_descriptor_keeps_the_named_features_in_their_order(shared_data: Path) -> None:
    kaya = _character(shared_data, "Kaya")
    full = build_descriptor(kaya)
    picked = build_descriptor(kaya, ("girth_leg", "girth_torso"))
    assert picked.tolist() == [full[2], full[0]]
    for bad in (("girth",), ("girth_leg", "girth_leg")):
        with pytest.raises(ValueError, match="descriptor features must be distinct names"):
            build_descriptor(kaya, bad)


def test_build_index_orders_slim_and_broad_characters(shared_data: Path) -> None:
    # Kaya and Sporty_Granny are the slim builds of the set, Big_Vegas the broad one (the
    # data README's renders); the belly section says the same (measured: 0.17, 0.15, 0.51).
    slim = [build_index(_character(shared_data, n)) for n in ("Kaya", "Sporty_Granny")]
    broad = build_index(_character(shared_data, "Big_Vegas"))
    assert max(slim) < 0.6 * broad


def test_a_part_without_vertices_takes_its_parents_radius(shared_data: Path) -> None:
    xbot = _character(shared_data, "XBot")  # binds 15 of the 22 joints
    radii = part_radii_cm(xbot)
    empty = np.flatnonzero(xbot.skinning_weights.sum(0) <= 1e-6)
    assert len(empty) and np.isfinite(radii).all() and (radii > 0).all()
    from star_retarget.core import CANONICAL_PARENTS

    for j in empty:
        assert radii[j] == radii[CANONICAL_PARENTS[j]]


def test_augmentation_moves_vertices_along_normals_by_part_and_keeps_the_skeleton(
    shared_data: Path,
) -> None:
    vegas = _character(shared_data, "Big_Vegas")
    radii = part_radii_cm(vegas)
    fatter = augment_build(vegas, np.full(22, 0.2), "fat")
    slimmer = augment_build(vegas, np.full(22, -0.2), "slim")
    assert fatter.skeleton is vegas.skeleton and fatter.faces is vegas.faces
    push = np.linalg.norm(fatter.rest_vertices_cm - vegas.rest_vertices_cm, axis=1)
    expected = vegas.skinning_weights @ (0.2 * radii)
    assert np.allclose(push, expected, rtol=1e-6, atol=1e-9)
    # Radii grow and shrink by 40 % to all of the amount: normals are not all radial (at a
    # bone's ends they point along it). Measured on Big_Vegas: +0.11 to +0.15 for +0.2,
    # -0.09 to -0.15 for -0.2.
    parts = [1, 2, 3, 7, 11, 15, 19]
    for body, sign in ((fatter, 1.0), (slimmer, -1.0)):
        change = sign * (part_radii_cm(body)[parts] / radii[parts] - 1.0)
        assert np.all((change > 0.08) & (change < 0.21)), change
    assert build_index(slimmer) < build_index(vegas) < build_index(fatter)
    # Seam vertices (one position, two normals) move together: the mesh stays closed.
    _, first, count = np.unique(vegas.rest_vertices_cm, axis=0, return_index=True,
                                return_counts=True)  # fmt: skip
    assert len(np.unique(fatter.rest_vertices_cm, axis=0)) == len(first)
    assert (count > 1).any()


def test_random_amounts_are_seeded_symmetric_and_in_range() -> None:
    ranges = BuildRange()
    a = random_part_amounts(torch.Generator().manual_seed(3), ranges)
    b = random_part_amounts(torch.Generator().manual_seed(3), ranges)
    assert np.array_equal(a, b)
    from star_retarget.data.build import MIRROR

    assert np.allclose(a, a[list(MIRROR)])
    draws = np.stack([random_part_amounts(torch.Generator().manual_seed(s), ranges)
                      for s in range(200)])  # fmt: skip
    lo = ranges.body[0] + ranges.torso[0] - ranges.jitter
    hi = ranges.body[1] + ranges.torso[1] + ranges.jitter
    assert draws.min() >= lo - 1e-12 and draws.max() <= hi + 1e-12
    assert draws.std(0).min() > 0.1  # every part varies
    with pytest.raises(ValueError, match="body range"):
        BuildRange(body=(0.5, -0.5))
