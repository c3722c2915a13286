# SPDX-License-Identifier: BSD-3-Clause
import numpy as np
import pytest

from body_tracker.resampling import SCHEMES, resample


@pytest.mark.parametrize("scheme", SCHEMES)
def test_resampling_is_unbiased(scheme):
    rng = np.random.default_rng(7)
    w = rng.dirichlet(np.full(20, 0.5))
    m, reps = 200, 2000
    counts = np.zeros(20)
    for _ in range(reps):
        idx = resample(scheme, w, m, rng)
        assert idx.shape == (m,) and idx.min() >= 0 and idx.max() < 20
        counts += np.bincount(idx, minlength=20)
    expected = m * w
    se = np.sqrt(m * w * (1 - w) / reps) + 1e-9  # multinomial standard error bounds the rest
    assert np.all(np.abs(counts / reps - expected) < 5 * se + 0.02)


def test_systematic_has_lower_variance_than_multinomial():
    rng = np.random.default_rng(1)
    w = rng.dirichlet(np.ones(50))
    var = {}
    for scheme in ("systematic", "multinomial"):
        c = np.array(
            [np.bincount(resample(scheme, w, 500, rng), minlength=50) for _ in range(300)]
        )
        var[scheme] = c.var(axis=0).mean()
    assert var["systematic"] < 0.5 * var["multinomial"]


def test_degenerate_weights_pick_the_one_particle():
    w = np.zeros(10)
    w[3] = 1.0
    for scheme in SCHEMES:
        assert np.all(resample(scheme, w, 25, np.random.default_rng(0)) == 3)


def test_unknown_scheme():
    with pytest.raises(ValueError, match="unknown resampling"):
        resample("magic", np.ones(3) / 3, 3, np.random.default_rng(0))
