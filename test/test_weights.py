# SPDX-License-Identifier: BSD-3-Clause
import numpy as np

from body_tracker.weights import limb_weights


def test_weights_sum_to_the_number_of_limbs(rng):
    static = rng.uniform(0.1, 5, size=10)
    axes = rng.normal(size=(200, 10, 3))
    axes /= np.linalg.norm(axes, axis=-1, keepdims=True)
    view = rng.normal(size=(200, 10, 3))
    view /= np.linalg.norm(view, axis=-1, keepdims=True)
    e = limb_weights(static, axes, view)
    np.testing.assert_allclose(e.sum(axis=1), 10.0)
    assert np.all(e >= 0)


def test_limb_seen_along_its_axis_weighs_nothing():
    static = np.array([1.0, 1.0, 2.0])
    axes = np.array([[[0, 0, 1.0], [1.0, 0, 0], [0, 1.0, 0]]])
    view = np.array([[[0, 0, -1.0], [0, 1.0, 0], [1.0, 0, 0]]])  # limb 0 end-on
    e = limb_weights(static, axes, view)[0]
    np.testing.assert_allclose(e, [0.0, 1.0, 2.0])  # 3 * (0, 1, 2) / 3


def test_equal_view_angles_leave_the_static_weights():
    static = np.array([3.0, 10.0, 0.5])
    axes = np.tile([[0.0, 0.0, 1.0]], (1, 3, 1))
    view = np.tile([[1.0, 0.0, 0.0]], (1, 3, 1))
    np.testing.assert_allclose(limb_weights(static, axes, view)[0], 3 * static / static.sum())
