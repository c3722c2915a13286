# SPDX-License-Identifier: BSD-3-Clause
import numpy as np
import pytest

from body_tracker.likelihood import DEFAULT_LAMBDAS, DynamicGaussian, merge, normalise_log


def test_defaults_are_the_thesis_values():
    assert {k: DEFAULT_LAMBDAS[k] for k in ("edge", "ridge", "background", "template")} == {
        "edge": 0.9,
        "ridge": 0.9,
        "background": 0.45,
        "template": 0.45,
    }


def test_a_second_look_at_a_frame_does_not_enter_the_window():
    g = DynamicGaussian(0.5, window=2)
    g.observe(np.array([[0.2, 0.4]]), np.ones((1, 2), bool))
    before = g.window.copy()
    g.observe(np.array([[0.9, 0.9]]), np.ones((1, 2), bool), learn=False)
    np.testing.assert_array_equal(g.window, before)
    assert g.mu == np.float32(0.4)


def test_mean_is_max_and_sigma_follows_its_definition():
    g = DynamicGaussian(0.9, window=2)
    g.add(np.linspace(0.0, 0.5, 51))  # 0.00, 0.01, ..., 0.50
    assert g.mu == pytest.approx(0.5, rel=1e-6)
    assert g.sigma == pytest.approx(0.5 - np.quantile(np.linspace(0, 0.5, 51), 0.9), rel=1e-5)
    assert g.sigma == pytest.approx(0.05, rel=1e-5)  # the top 10 % lie within sigma of mu
    g.add(np.linspace(0.6, 0.9, 51))  # a second frame: the window holds both
    w = np.concatenate([np.linspace(0.0, 0.5, 51), np.linspace(0.6, 0.9, 51)]).astype(np.float32)
    assert g.mu == pytest.approx(0.9, rel=1e-6)
    assert g.sigma == pytest.approx(0.9 - np.quantile(w, 0.9), rel=1e-5)
    g.add(np.full(51, 0.2))  # the first frame falls out of the window
    assert g.window.size == 102 and g.window.min() == pytest.approx(0.2)


def test_smaller_lambda_gives_wider_mapping(rng):
    m = rng.beta(2, 5, size=5000)
    narrow, wide = DynamicGaussian(0.9), DynamicGaussian(0.45)
    narrow.add(m)
    wide.add(m)
    assert wide.sigma > narrow.sigma and wide.mu == narrow.mu


def test_refit_only_when_due():
    g = DynamicGaussian(0.5, window=10, refit_every=3)
    g.add(np.array([0.1, 0.2]))
    mu0 = g.mu
    g.add(np.array([0.9]))
    g.add(np.array([0.95]))
    assert g.mu == mu0  # not yet refitted
    g.add(np.array([0.5]))
    assert g.mu == pytest.approx(0.95)


def test_hidden_limbs_get_the_median_of_previous_measurements():
    g = DynamicGaussian(0.45, window=5)
    g.add(np.array([0.1, 0.2, 0.3, 0.4, 0.5]))
    values = np.array([[0.9, 0.0], [0.2, 0.0]])
    visible = np.array([[True, False], [True, False]])
    ll = g.observe(values, visible)
    np.testing.assert_allclose(ll[:, 1], g.log_likelihood(0.3))  # median of the earlier window
    # hidden limbs are the same for both particles: they change nothing between them
    assert ll[0, 1] == ll[1, 1]


def test_log_likelihood_peaks_at_mu():
    g = DynamicGaussian(0.9)
    g.add(np.linspace(0, 1, 11))
    ll = g.log_likelihood(np.linspace(0, 1, 11))
    assert np.argmax(ll) == 10 and np.all(np.diff(ll) > 0)


def test_outlier_z_caps_what_one_measurement_can_cost():
    plain, robust = DynamicGaussian(0.5), DynamicGaussian(0.5, outlier_z=2.0)
    for g in (plain, robust):
        g.add(np.linspace(0.5, 1.0, 11))  # mu 1, sigma 0.25
    m = np.array([1.0, 0.8, 0.5, 0.2, 0.0])  # z = 0, 0.8, 2, 3.2, 4
    np.testing.assert_allclose(robust.log_likelihood(m[:3]), plain.log_likelihood(m[:3]))
    np.testing.assert_allclose(robust.log_likelihood(m[2:]), -2.0)  # flat beyond 2 sigmas
    assert plain.log_likelihood(m[4]) == pytest.approx(-8.0)
    with pytest.raises(ValueError):
        DynamicGaussian(0.5, outlier_z=0.0)


def test_merge_keeps_the_best_particle_best():
    """§3.2.2 as printed, exp(LogMax - log pi), would make the best particle the worst."""
    a = np.log(np.array([0.1, 0.7, 0.2]))
    b = np.array([-5.0, -1.0, -3.0]) * 100  # a sharper, unnormalised measurement
    w = np.exp(merge([a, b]))
    assert np.argmax(w) == 1 and w.sum() == pytest.approx(1.0)
    # normalising each factor first is a constant shift: same as summing log-likelihoods
    np.testing.assert_allclose(merge([a, b]), normalise_log(a + b), atol=1e-12)


def test_normalise_log_survives_extreme_values():
    w = normalise_log(np.array([-1e6, -1e6 - 1.0, -np.inf]))
    np.testing.assert_allclose(
        np.exp(w), [1 / (1 + np.exp(-1)), np.exp(-1) / (1 + np.exp(-1)), 0.0]
    )


def test_bad_lambda_is_refused():
    with pytest.raises(ValueError):
        DynamicGaussian(1.0)
