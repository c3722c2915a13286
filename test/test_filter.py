# SPDX-License-Identifier: BSD-3-Clause
import numpy as np

from body_tracker.body import build_model
from body_tracker.diagnostics import effective_sample_size
from body_tracker.filter import ParticleFilter, annealing_exponent
from body_tracker.likelihood import normalise_log
from body_tracker.prior import PriorConfig, TemporalPrior


def _track(seed, steps=40, particles=500, layers=1, **prior):
    model = build_model("single_limb")
    truth0 = model.neutral_state()
    pf = ParticleFilter(
        TemporalPrior(model, PriorConfig(**prior)),
        particles,
        np.random.default_rng(seed),
        layers=layers,
    )
    pf.initialise(truth0)
    errs = []
    for t in range(steps):
        truth = truth0.copy()
        truth[0] += 0.02 * t  # walks along x at 2 cm per frame
        truth[model.dof_index("pitch")] = 0.3 * np.sin(t / 6)

        def loglik(states, layer):
            return -0.5 * np.sum(((states - truth) / 0.02) ** 2, axis=1)

        est = pf.step(loglik)
        errs.append(np.abs(est.mean - truth))
    return np.array(errs), est


def test_condensation_follows_a_moving_target():
    errs, est = _track(1, position_sigma=0.02, angle_sigma=0.05, root_angle_sigma=0.05)
    assert errs[10:, 0].mean() < 0.01 and errs[10:, 4].mean() < 0.03
    assert est.top_weights[0] >= est.top_weights[-1] and 1 <= est.ess <= 500


def test_same_seed_same_result_different_seed_different():
    a, _ = _track(5, steps=5)
    b, _ = _track(5, steps=5)
    c, _ = _track(6, steps=5)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)


def test_constant_velocity_keeps_up_with_steady_motion():
    slow, _ = _track(2, position_sigma=0.005, velocity=0.0)
    fast, _ = _track(2, position_sigma=0.005, velocity=1.0)
    assert fast[15:, 0].mean() < 0.5 * slow[15:, 0].mean()


def test_weighted_mean_of_yaw_is_circular():
    model = build_model("single_limb")
    pf = ParticleFilter(TemporalPrior(model), 2, np.random.default_rng(0))
    pf.initialise(model.neutral_state())
    pf.states[:, model.dof_index("yaw")] = [np.pi - 0.1, -np.pi + 0.1]
    mean = pf.estimate().mean[model.dof_index("yaw")]
    assert abs(abs(mean) - np.pi) < 1e-9


def test_ess_threshold_skips_resampling_when_weights_are_even():
    model = build_model("single_limb")
    pf = ParticleFilter(TemporalPrior(model), 100, np.random.default_rng(0), ess_threshold=0.5)
    pf.initialise(model.neutral_state())
    pf.step(lambda s, layer: np.zeros(len(s)))
    before = pf.states.copy()
    pf.step(lambda s, layer: np.zeros(len(s)))
    # not resampled: every particle moved on from itself (by at most a few sigma)
    assert np.all(np.abs(pf.states - before)[:, :3] < 0.2)


def test_annealing_layers_track_a_sharp_likelihood_better_with_the_same_particles():
    # a prior three times broader than the likelihood: plain CONDENSATION wastes most particles
    plain = np.mean(
        [
            _track(s, particles=50, position_sigma=0.06, angle_sigma=0.1)[0][5:, 0].mean()
            for s in range(4)
        ]
    )
    annealed = np.mean(
        [
            _track(s, particles=50, layers=3, position_sigma=0.06, angle_sigma=0.1)[0][
                5:, 0
            ].mean()
            for s in range(4)
        ]
    )
    assert annealed < 0.7 * plain


def test_annealing_exponent_keeps_the_asked_effective_sample_size():
    ll = np.random.default_rng(0).normal(0, 20, 1000)
    flat = np.full(1000, -np.log(1000))
    beta = annealing_exponent(flat, ll, 500)
    assert 0 < beta < 1
    ess = effective_sample_size(np.exp(normalise_log(flat + beta * ll)))
    assert abs(ess - 500) < 5
    assert annealing_exponent(flat, np.zeros(1000), 500) == 1.0


def _bimodal(states, layer):
    """Two equal modes along x, 0.3 m apart: a filter's resampling picks one by chance."""
    x = states[:, 0]
    return np.logaddexp(-0.5 * ((x - 0.15) / 0.02) ** 2, -0.5 * ((x + 0.15) / 0.02) ** 2)


def _islands_filter(islands, seed=0, particles=400, layers=2):
    model = build_model("single_limb")
    pf = ParticleFilter(
        TemporalPrior(model, PriorConfig(position_sigma=0.05)),
        particles,
        np.random.default_rng(seed),
        layers=layers,
        islands=islands,
    )
    pf.initialise(model.neutral_state())
    return pf


def test_islands_never_mix_and_each_weighs_one_over_k():
    pf = _islands_filter(4)
    pf.states[:, 1] = np.repeat(100.0 * np.arange(4), 100)  # y tags each island, 100 m apart
    pf.previous = pf.states.copy()  # no velocity from the tags
    for _ in range(5):
        est = pf.step(_bimodal)
    tags = np.round(pf.states[:, 1] / 100.0).reshape(4, 100)
    assert np.all(tags == np.arange(4.0)[:, None])  # every particle descends from its island
    sums = pf.weights.reshape(4, 100).sum(axis=1)
    np.testing.assert_allclose(sums, 0.25, atol=1e-12)
    means = [
        pf.weights[k * 100 : (k + 1) * 100] @ pf.states[k * 100 : (k + 1) * 100] * 4
        for k in range(4)
    ]
    np.testing.assert_allclose(est.mean[:3], np.mean(means, axis=0)[:3], atol=1e-12)


def test_one_island_is_the_filter_draw_for_draw():
    a = _islands_filter(1, seed=3)
    model = build_model("single_limb")
    c = ParticleFilter(
        TemporalPrior(model, PriorConfig(position_sigma=0.05)),
        400,
        np.random.default_rng(3),
        layers=2,
    )
    c.initialise(model.neutral_state())
    for _ in range(3):
        ea, ec = a.step(_bimodal), c.step(_bimodal)
    np.testing.assert_array_equal(ea.mean, ec.mean)
    np.testing.assert_array_equal(a.log_weights, c.log_weights)
