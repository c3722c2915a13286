# SPDX-License-Identifier: BSD-3-Clause
"""Tempered final weights (filter.ParticleFilter temper / target_ess; TrackerConfig.temper)."""

from __future__ import annotations

import numpy as np
import pytest

from body_tracker.body import build_model
from body_tracker.diagnostics import effective_sample_size
from body_tracker.errors import InputError
from body_tracker.filter import ParticleFilter
from body_tracker.prior import TemporalPrior
from body_tracker.settings import TEMPER
from body_tracker.tracker import TrackerConfig


def _filter(**kw):
    model = build_model("single_limb")
    f = ParticleFilter(TemporalPrior(model), 400, np.random.default_rng(3), **kw)
    f.initialise(model.neutral_state())
    return f


def _sharp(states, layer):
    return -0.5 * ((states[:, 0] - 0.01) / 0.002) ** 2  # far sharper than the prior's spread


def test_temper_is_the_power_of_the_likelihood():
    plain, tempered = _filter(), _filter(temper=0.3)
    plain.step(_sharp)
    tempered.step(_sharp)
    # same random stream: the same propagated particles, weights to the power 0.3
    np.testing.assert_allclose(tempered.states, plain.states)
    lw = np.log(plain.weights) * 0.3
    lw -= np.log(np.exp(lw - lw.max()).sum()) + lw.max()
    np.testing.assert_allclose(np.log(tempered.weights), lw, atol=1e-9)
    assert effective_sample_size(tempered.weights) > 1.5 * effective_sample_size(plain.weights)


def test_target_ess_keeps_that_many_particles():
    f = _filter(target_ess=0.2)
    f.step(_sharp)
    assert effective_sample_size(f.weights) == pytest.approx(0.2 * 400, rel=0.02)
    g = _filter(target_ess=0.2)  # a flat likelihood needs no tempering
    g.step(lambda s, layer: np.zeros(len(s)))
    assert effective_sample_size(g.weights) == pytest.approx(400)


def test_bad_values_are_refused():
    with pytest.raises(ValueError):
        _filter(temper=0.0)
    with pytest.raises(ValueError):
        _filter(target_ess=1.5)
    with pytest.raises(InputError, match="temper"):
        TrackerConfig(temper=2.0).validate()
    with pytest.raises(InputError, match="target_ess"):
        TrackerConfig(target_ess=-0.1).validate()


def test_default_temper_by_model():
    assert TrackerConfig(model="full").effective_temper == TEMPER["full"] == 0.3
    assert TrackerConfig(model="walking").effective_temper == 1.0
    assert TrackerConfig(model="full", temper=1.0).effective_temper == 1.0
