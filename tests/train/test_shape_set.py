"""The procedural shape set of Decision 9: 40 classes, unit sphere, seeded, PCT augmentation."""

from __future__ import annotations

import numpy as np

from star_retarget.train.shape_set import CLASS_NAMES, augment, make_shape, make_shape_set


def test_forty_distinct_classes_each_in_the_unit_sphere() -> None:
    assert len(CLASS_NAMES) == len(set(CLASS_NAMES)) == 40
    points, labels = make_shape_set(seed=0, split=0, per_class=1)
    assert points.shape == (40, 1024, 3) and points.dtype == np.float32
    assert labels.tolist() == list(range(40))
    radii = np.linalg.norm(points, axis=2).max(axis=1)
    np.testing.assert_allclose(radii, 1.0, rtol=1e-6)  # float32 rounding of the scale
    np.testing.assert_allclose(points.mean(axis=1), 0.0, atol=1e-6)


def test_seeded_per_sample_and_splits_differ() -> None:
    a, _ = make_shape_set(seed=3, split=0, per_class=2)
    b, _ = make_shape_set(seed=3, split=0, per_class=2)
    val, _ = make_shape_set(seed=3, split=1, per_class=2)
    other, _ = make_shape_set(seed=4, split=0, per_class=2)
    assert np.array_equal(a, b)
    assert not np.array_equal(a, val) and not np.array_equal(a, other)
    # A sample does not depend on how many others are made.
    one = make_shape(5, np.random.default_rng([3, 0, 5, 1]))
    assert np.array_equal(one, a[5 * 2 + 1])


def test_proportions_vary_within_a_class() -> None:
    points, _ = make_shape_set(seed=0, split=0, per_class=2)
    extent = points.max(axis=1) - points.min(axis=1)  # (80, 3)
    assert np.abs(extent[0::2] - extent[1::2]).max(axis=1).min() > 1e-3


def test_augmentation_ranges() -> None:
    rng = np.random.default_rng(0)
    points = np.ones((500, 4, 3), np.float32)
    out = augment(points, rng)
    # Every point of a sample is 1 * scale + shift with scale in [2/3, 3/2], shift in
    # [-0.2, 0.2], so it lies in [2/3 - 0.2, 3/2 + 0.2] and the points of a sample agree.
    assert out.min() >= 2 / 3 - 0.2 and out.max() <= 1.5 + 0.2
    assert np.ptp(out, axis=1).max() < 1e-6
    # Shuffled: per axis, the sorted values are an increasing affine map of the input's,
    # while the order is not the input's.
    cloud = np.random.default_rng(1).random((1, 64, 3)).astype(np.float32)
    out = augment(cloud, np.random.default_rng(2))[0]
    for axis in range(3):
        sorted_in, sorted_out = np.sort(cloud[0, :, axis]), np.sort(out[:, axis])
        assert np.corrcoef(sorted_in, sorted_out)[0, 1] > 1 - 1e-6
    assert np.corrcoef(cloud[0, :, 0], out[:, 0])[0, 1] < 0.9
