# SPDX-License-Identifier: BSD-3-Clause
import numpy as np
import pytest

from body_tracker.body import JOINT_NAMES, BodyShape, build_model
from body_tracker.errors import InputError
from body_tracker.fitting import fit_body


def _walker_joints(rng):
    full = build_model("full", BodyShape.from_stature(1.83))
    s = full.neutral_state()
    for name, v in dict(
        x=0.4,
        y=-0.3,
        yaw=2.5,
        pitch=0.04,
        roll=-0.03,
        right_hip_flexion=0.35,
        left_hip_flexion=-0.25,
        right_knee_flexion=0.15,
        left_knee_flexion=0.7,
        right_hip_abduction=0.05,
        left_hip_abduction=0.06,
        right_shoulder_abduction=0.1,
        left_shoulder_abduction=0.12,
        right_shoulder_flexion=-0.3,
        left_shoulder_flexion=0.3,
        right_elbow_flexion=0.3,
        left_elbow_flexion=0.2,
        neck_flexion=0.1,
    ).items():
        s[full.dof_index(name)] += v
    return full.joint_positions(s[None])[0]


@pytest.mark.parametrize(
    "model, torso",
    [
        ("walking", True),
        ("lower_body", True),
        ("lower_body", False),
        ("full", True),
        ("single_limb", True),
    ],
)
def test_fit_reproduces_the_initial_joints(model, torso, rng):
    joints = _walker_joints(rng)
    m, state = fit_body(model, joints, torso=torso)
    got = m.joint_positions(state[None])[0]
    known = m.known_joints()
    assert np.max(np.linalg.norm(got[known] - joints[known], axis=1)) < 1e-4
    assert np.isnan(got[~known]).all()


def test_the_full_models_ankles_keep_their_neutral_angle(rng):
    """The joints CSV has no toes: fitting it leaves the ankles at their neutral angle."""
    joints = _walker_joints(rng)
    m, state = fit_body("full", joints)
    for side in ("right", "left"):
        assert state[m.dof_index(f"{side}_ankle_flexion")] == 0.0
    got = m.joint_positions(state[None])[0]
    assert np.max(np.linalg.norm(got - joints, axis=1)) < 1e-4


def test_stature_scales_the_radii(rng):
    joints = _walker_joints(rng)
    m, _ = fit_body("walking", joints)
    assert m.shape.stature == pytest.approx(1.83, rel=0.05)
    small, _ = fit_body("walking", joints * 0.8)
    assert small.shape.segments["right_thigh"][1][0] == pytest.approx(
        0.8 * m.shape.segments["right_thigh"][1][0], rel=0.02
    )


def test_missing_joints_are_named(rng):
    joints = _walker_joints(rng)
    joints[JOINT_NAMES.index("left_wrist")] = np.nan
    joints[JOINT_NAMES.index("head"), 2] = np.nan
    with pytest.raises(InputError, match=r"init.csv frame 0: .*missing: head, left_wrist"):
        fit_body("walking", joints, where="init.csv frame 0")
    legs = _walker_joints(rng)
    legs[JOINT_NAMES.index("left_wrist")] = np.nan
    m, _ = fit_body("lower_body", legs)  # the lower body does not need wrists
    assert m.name == "lower_body"


@pytest.mark.parametrize(
    "drop",
    [
        ("left_wrist", "right_wrist"),
        (
            "left_wrist",
            "right_wrist",
            "left_elbow",
            "right_elbow",
            "left_shoulder",
            "right_shoulder",
        ),
    ],
)
def test_joints_the_pose_leaves_free_take_their_neutral_angle_at_once(rng, drop):
    """A lower_body pose without wrists is fitted quickly.

    A lower_body pose without wrists (or arms): the full-model fit behind it must not
    spend its evaluation budget on arm angles nothing determines (the start-up fit takes
    at most a second).
    """
    from body_tracker.fitting import determined_dofs

    joints = _walker_joints(rng)
    for name in drop:
        joints[JOINT_NAMES.index(name)] = np.nan
    full = build_model("full", BodyShape.from_stature(1.83))
    known = full.known_joints() & np.all(np.isfinite(joints), axis=1)
    free = determined_dofs(full, known, full.neutral_state())
    names = np.array(full.dof_names)
    assert not any(n.startswith(("left_elbow", "right_elbow")) for n in names[free])
    if "left_elbow" in drop:
        assert not any(n.startswith(("left_shoulder", "right_shoulder")) for n in names[free])
    assert all(
        free[full.dof_index(n)] for n in ("x", "yaw", "right_knee_flexion", "left_hip_flexion")
    )
    m, state = fit_body("lower_body", joints)
    got = m.joint_positions(state[None])[0]
    known = m.known_joints()
    assert np.max(np.linalg.norm(got[known] - joints[known], axis=1)) < 1e-4
