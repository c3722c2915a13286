# SPDX-License-Identifier: BSD-3-Clause
"""The temporal prior's adaptive noise and planted stance foot (prior.py)."""

import numpy as np
import pytest

from body_tracker.body import build_model
from body_tracker.filter import ParticleFilter
from body_tracker.prior import PriorConfig, TemporalPrior
from body_tracker.settings import ADAPT_GAIN


def _model():
    return build_model("full", limits="anatomical")


def _standing_on_left(model):
    """A person on the left foot, the right leg lifted forward (hip and knee flexed)."""
    s = model.neutral_state()
    s[model.dof_index("right_hip_flexion")] = 0.6
    s[model.dof_index("right_knee_flexion")] = 0.8
    return s


def _particles(model, state, n, rng, spread=0.05):
    s = np.repeat(state[None], n, axis=0)
    return model.clip(s + rng.standard_normal(s.shape) * spread * model.is_angle)


def test_the_lower_ankle_is_planted_for_every_particle_of_a_full_share():
    model = _model()
    prior = TemporalPrior(model, PriorConfig(stance_share=1.0, velocity=0.5))
    state = _standing_on_left(model)
    prior.reset(state)
    assert prior.stance == 1  # ANKLES[1]: the left, the lower one
    rng = np.random.default_rng(3)
    before = _particles(model, state, 200, rng)
    previous = _particles(model, state, 200, rng)
    after = prior.propagate(before, previous, rng)
    np.testing.assert_allclose(prior.feet(after, 1), prior.feet(before, 1), atol=1e-9)
    # the body moved about the foot: the root and the other ankle did not stay
    root = [model.dof_index(n) for n in ("x", "y", "z")]
    assert np.abs(after[:, root] - before[:, root]).max() > 0.01
    assert np.linalg.norm(prior.feet(after, 0) - prior.feet(before, 0), axis=1).mean() > 0.01


def test_a_share_of_the_particles_is_planted_the_others_diffuse():
    model = _model()
    prior = TemporalPrior(model, PriorConfig(stance_share=0.5))
    state = _standing_on_left(model)
    prior.reset(state)
    rng = np.random.default_rng(4)
    before = _particles(model, state, 1000, rng)
    after = prior.propagate(before, before, rng)
    kept = np.linalg.norm(prior.feet(after, 1) - prior.feet(before, 1), axis=1) < 1e-9
    assert 0.4 < kept.mean() < 0.6
    # a free particle's foot moves with the root's noise (2 cm a frame) and the leg's
    assert (
        np.median(np.linalg.norm(prior.feet(after, 1) - prior.feet(before, 1), axis=1)[~kept])
        > 0.02
    )


def test_the_foot_stays_planted_through_the_annealing_layers():
    model = _model()
    state = _standing_on_left(model)
    prior = TemporalPrior(model, PriorConfig(stance_share=1.0))
    pf = ParticleFilter(prior, 300, np.random.default_rng(5), layers=3)
    pf.initialise(state)
    foot = prior.feet(state[None], 1)[0]
    knee = model.dof_index("left_knee_flexion")
    # the image favours a bent stance knee: the body must sink about the planted foot
    pf.step(lambda s, layer: -0.5 * ((s[:, knee] - 0.4) / 0.1) ** 2)
    np.testing.assert_allclose(prior.feet(pf.states, 1), foot[None].repeat(300, 0), atol=1e-9)
    assert pf.estimate().mean[model.dof_index("z")] < state[model.dof_index("z")] - 0.005


def test_a_sliding_foot_is_not_planted_and_then_nothing_is_drawn():
    model = _model()
    prior = TemporalPrior(model, PriorConfig(stance_share=1.0, stance_speed=0.03))
    plain = TemporalPrior(model, PriorConfig())
    state = _standing_on_left(model)
    prior.reset(state)
    slid = state.copy()
    slid[model.dof_index("x")] -= 0.05  # the whole body, feet too, 5 cm back (a treadmill)
    prior.observe(slid)
    assert prior.stance is None
    parts = _particles(model, slid, 50, np.random.default_rng(6))
    a = prior.propagate(parts, parts, np.random.default_rng(7))
    b = plain.propagate(parts, parts, np.random.default_rng(7))
    np.testing.assert_array_equal(a, b)
    prior.observe(slid)  # still now: planted again
    assert prior.stance == 1


def test_without_adaptation_or_stance_the_prior_is_the_plain_diffusion():
    model = _model()
    prior = TemporalPrior(model, PriorConfig(adapt_gain=0.0))
    rng = np.random.default_rng(8)
    s = _particles(model, model.neutral_state(), 40, rng)
    p = _particles(model, model.neutral_state(), 40, rng)
    out = prior.propagate(s, p, np.random.default_rng(9))
    noise = np.random.default_rng(9).standard_normal(s.shape) * prior.sigma
    expected = model.clip(s + prior.velocity * prior.step_of(s, p) + noise)
    np.testing.assert_array_equal(out, expected)
    prior.observe(model.neutral_state())
    prior.observe(model.neutral_state() + 0.3)
    np.testing.assert_array_equal(prior.noise_sigma, prior.sigma)


def test_adaptive_sigma_rises_while_a_joint_moves_and_falls_back():
    model = _model()
    c = PriorConfig(adapt_gain=2.0, adapt_frames=5, adapt_floor=0.5, adapt_ceiling=2.0)
    prior = TemporalPrior(model, c)
    state = model.neutral_state()
    prior.reset(state)
    elbow, knee = model.dof_index("right_elbow_flexion"), model.dof_index("left_knee_flexion")
    s = state.copy()
    for t in range(1, 5):  # until five frames are seen: the configured sigma
        s[elbow] += 0.1  # the elbow bends by 0.1 rad a frame
        prior.observe(s)
        np.testing.assert_array_equal(prior.noise_sigma, prior.sigma)
    for t in range(5, 12):
        s[elbow] += 0.1
        prior.observe(s)
    assert prior.noise_sigma[elbow] == pytest.approx(2.0 * prior.sigma[elbow])  # the ceiling
    assert prior.noise_sigma[knee] == pytest.approx(0.5 * prior.sigma[knee])  # still: the floor
    s[elbow] += 0.03  # 0.03 rad a frame: gain 2 gives 0.06 rad, between floor and ceiling
    prior.observe(s)
    for t in range(5):
        s[elbow] += 0.03
        prior.observe(s)
    assert prior.noise_sigma[elbow] == pytest.approx(0.06)
    for _ in range(5):  # the elbow keeps still
        prior.observe(s)
    assert prior.noise_sigma[elbow] == pytest.approx(0.5 * prior.sigma[elbow])
    prior.scale = 3.0  # recovery's widening still applies on top
    assert prior.noise_sigma[elbow] == pytest.approx(1.5 * prior.sigma[elbow])


def test_frame_to_frame_jitter_does_not_widen_the_noise():
    """An estimate that jitters about a still pose is not a moving joint."""
    model = _model()
    prior = TemporalPrior(model, PriorConfig(adapt_gain=2.0, adapt_frames=10))
    state = model.neutral_state()
    prior.reset(state)
    rng = np.random.default_rng(10)
    for t in range(30):  # half a sigma of jitter on every DOF each frame, about a still pose
        prior.observe(state + 0.5 * prior.sigma * rng.choice([-1, 1], model.dim))
    # single steps of up to a sigma; gain 2 on their RMS would give twice the sigma
    np.testing.assert_allclose(prior.noise_sigma, 0.5 * prior.sigma)  # the floor


def test_same_seed_same_particles():
    model = _model()
    state = _standing_on_left(model)

    def run(seed):
        prior = TemporalPrior(model, PriorConfig(stance_share=0.5, adapt_gain=2.0))
        pf = ParticleFilter(prior, 100, np.random.default_rng(seed), layers=2)
        pf.initialise(state)
        for _ in range(3):
            pf.step(lambda s, layer: -np.sum((s - state) ** 2, axis=1))
        return pf.states

    np.testing.assert_array_equal(run(1), run(1))
    assert not np.array_equal(run(1), run(2))


@pytest.mark.parametrize(
    "kw, name",
    [
        (dict(stance_share=1.5), "prior.stance_share"),
        (dict(adapt_gain=-2.0), "prior.adapt_gain"),
        (dict(adapt_ceiling=0.5), "prior.adapt_ceiling"),
    ],
)
def test_bad_settings_are_refused_by_name(kw, name):
    with pytest.raises(ValueError, match=name):
        TemporalPrior(_model(), PriorConfig(**kw))


def test_models_without_two_feet_are_never_planted():
    model = build_model("single_limb")
    prior = TemporalPrior(model, PriorConfig(stance_share=1.0))
    prior.reset(model.neutral_state())
    assert prior.stance is None


def test_the_leg_method_moves_the_body_less_than_shifting_the_root():
    """The stance leg's angles take the plant; the root keeps its own (small) noise."""
    model = _model()
    state = _standing_on_left(model)
    state[model.dof_index("left_knee_flexion")] = 0.3  # a slightly bent stance knee
    root = [model.dof_index(n) for n in ("x", "y", "z")]
    moved = {}
    for method in ("leg", "root"):
        prior = TemporalPrior(model, PriorConfig(stance_share=1.0, stance_method=method))
        prior.reset(state)
        rng = np.random.default_rng(11)
        before = _particles(model, state, 500, rng, spread=0.02)
        after = prior.propagate(before, before, rng)
        np.testing.assert_allclose(prior.feet(after, 1), prior.feet(before, 1), atol=1e-9)
        moved[method] = np.sqrt(np.mean(np.sum((after[:, root] - before[:, root]) ** 2, axis=1)))
    # the root's noise alone: 2 cm per axis, 3.5 cm in all
    assert moved["leg"] < 0.045 < 0.07 < moved["root"]


def test_solve_leg_reaches_a_target_within_reach():
    model = _model()
    prior = TemporalPrior(model, PriorConfig(stance_share=1.0))
    state = _standing_on_left(model)
    state[model.dof_index("left_knee_flexion")] = 0.4
    target = prior.feet(state[None], 1)[0] + np.array([0.05, 0.03, -0.02])
    out = prior.solve_leg(state[None], target, 1, iterations=8)
    np.testing.assert_allclose(prior.feet(out, 1)[0], target, atol=1e-4)
    changed = np.flatnonzero(out[0] != state)
    assert set(model.dof_names[i] for i in changed) <= {
        "left_hip_flexion",
        "left_hip_abduction",
        "left_knee_flexion",
    }


def test_no_foot_is_planted_in_double_support():
    model = _model()
    prior = TemporalPrior(model, PriorConfig(stance_share=1.0, stance_margin=0.05))
    state = model.neutral_state()  # both feet on the floor
    prior.reset(state)
    assert prior.stance is None
    state[model.dof_index("right_knee_flexion")] = 0.3  # the right heel rises 2 cm: still both
    prior.observe(state)
    assert prior.stance is None
    state[model.dof_index("right_knee_flexion")] = 0.8  # now clearly in the air
    prior.observe(state)
    assert prior.stance == 1


def test_by_default_the_full_model_narrows_the_noise_of_still_joints_only():
    walking = TemporalPrior(build_model("walking", limits="anatomical"))
    assert walking.adapt_gain == 0.0 and walking.config.stance_share == 0.0
    model = _model()
    prior = TemporalPrior(model)
    assert prior.adapt_gain == ADAPT_GAIN["full"] > 0
    state = model.neutral_state()
    prior.reset(state)
    elbow = model.dof_index("right_elbow_flexion")
    for t in range(12):  # the elbow bends fast, the rest keeps still
        state[elbow] += 0.2
        prior.observe(state)
    assert prior.noise_sigma[elbow] == pytest.approx(prior.sigma[elbow])  # never wider
    others = np.arange(model.dim) != elbow
    np.testing.assert_allclose(prior.noise_sigma[others], 0.5 * prior.sigma[others])
