"""Priors a person obeys (the ground) and loss detection with recovery (issue 8)."""

import numpy as np
import pytest

from body_tracker.body import build_model
from body_tracker.errors import InputError
from body_tracker.tracker import ANKLE_HEIGHT, GroundContact, TrackerConfig


def test_ground_contact_penalises_a_floating_or_sinking_body():
    model = build_model("walking", limits="anatomical")
    g = GroundContact.of(model, 0.05)
    s = model.neutral_state()  # the ankles at 0.039 of stature above the floor
    states = np.repeat(s[None], 4, axis=0)
    states[1, 2] += 0.33  # floated up, as on the light-step sequence
    states[2, 2] -= 0.1  # sunk into the floor
    states[3, model.dof_index("right_knee_flexion")] = 1.0  # one foot lifted: the other still stands
    lp = g.log_prior(model.limb_geometry(states))
    assert lp[0] > -0.01 and lp[3] > -0.01
    np.testing.assert_allclose(lp[1], -0.5 * (0.33 / 0.05) ** 2, rtol=1e-3)
    np.testing.assert_allclose(lp[2], -0.5 * (0.1 / 0.05) ** 2, rtol=1e-3)
    assert g.height == pytest.approx(ANKLE_HEIGHT * model.shape.stature)
    for off in (0.0, np.inf):
        assert GroundContact.of(model, off) is None
    assert GroundContact.of(build_model("single_limb"), 0.05) is None
    with pytest.raises(InputError, match="ground_sigma"):
        TrackerConfig(ground_sigma=-1.0).validate()
    with pytest.raises(InputError, match="joint_limits"):
        TrackerConfig(joint_limits="loose").validate()
