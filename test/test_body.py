# SPDX-License-Identifier: BSD-3-Clause
import numpy as np
import pytest

from body_tracker.body import (
    HEAD_EXTENT,
    HEAD_FAR_SCALE,
    JOINT_NAMES,
    STATIC_WEIGHTS,
    BodyShape,
    build_model,
    foot_segment,
    rotation_about,
)

TABLE_1_1 = {
    "x": 1,
    "y": 1,
    "z": 1,
    "yaw": 1,
    "pitch": 1,
    "roll": 1,
    "right_hip_flexion": 1,
    "left_hip_flexion": 1,
    "right_knee_flexion": 1,
    "left_knee_flexion": 1,
    "right_shoulder_flexion": 1,
    "left_shoulder_flexion": 1,
    "right_elbow_flexion": 1,
    "left_elbow_flexion": 1,
    "neck_flexion": 1,
    "neck_lateral": 1,
}


def test_walking_model_is_table_1_1():
    m = build_model("walking")
    assert m.dim == 16 and set(m.dof_names) == set(TABLE_1_1)
    assert len(m.limbs) == 10 and m.known_joints().all()


@pytest.mark.parametrize(
    "name, torso, dim, limbs, known",
    [
        ("lower_body", True, 12, 6, 9),
        ("lower_body", False, 10, 5, 7),
        ("single_limb", True, 5, 1, 2),
        ("full", True, 26, 12, 15),
    ],
)
def test_other_models(name, torso, dim, limbs, known):
    m = build_model(name, torso=torso)
    assert (m.dim, len(m.limbs), int(m.known_joints().sum())) == (dim, limbs, known)


def test_neutral_pose_is_an_upright_person():
    shape = BodyShape.from_stature(1.8)
    m = build_model("walking", shape)
    j = dict(zip(JOINT_NAMES, m.joint_positions(m.neutral_state()[None])[0]))
    assert (
        j["head"][2]
        > j["thorax"][2]
        > j["pelvis"][2]
        > j["right_knee"][2]
        > j["right_ankle"][2]
        > 0
    )
    assert j["head"][2] == pytest.approx(1.8, abs=0.05)
    assert j["left_hip"][1] > 0 > j["right_hip"][1]  # y is the person's left
    np.testing.assert_allclose(j["pelvis"], 0.5 * (j["left_hip"] + j["right_hip"]), atol=1e-12)


def test_forward_kinematics_is_vectorised_consistently(rng):
    m = build_model("full")
    states = m.clip(m.neutral_state() + rng.normal(0, 0.4, size=(64, m.dim)))
    together = m.joint_positions(states)
    one_by_one = np.stack([m.joint_positions(s[None])[0] for s in states])
    np.testing.assert_allclose(together, one_by_one, atol=1e-12)
    g = m.limb_geometry(states, whole=True)
    lengths = np.linalg.norm(g.end - g.start, axis=-1)
    np.testing.assert_allclose(
        lengths, np.broadcast_to([lb.length for lb in m.limbs], lengths.shape)
    )
    # cross-section axes stay orthonormal to the limb axis
    for c in (g.cross1, g.cross2):
        np.testing.assert_allclose(np.sum(c * g.axis, -1), 0.0, atol=1e-12)
        np.testing.assert_allclose(np.linalg.norm(c, axis=-1), 1.0)


def test_flexion_signs_match_their_names():
    m = build_model("walking")
    s = m.neutral_state()
    base = dict(zip(JOINT_NAMES, m.joint_positions(s[None])[0]))
    for dof, joint in (
        ("right_hip_flexion", "right_knee"),
        ("left_shoulder_flexion", "left_elbow"),
    ):
        t = s.copy()
        t[m.dof_index(dof)] = 0.5
        moved = dict(zip(JOINT_NAMES, m.joint_positions(t[None])[0]))
        assert moved[joint][0] > base[joint][0] + 0.1  # forward is +x
    t = s.copy()
    t[m.dof_index("right_knee_flexion")] = 1.0
    moved = dict(zip(JOINT_NAMES, m.joint_positions(t[None])[0]))
    assert moved["right_ankle"][0] < base["right_ankle"][0] - 0.1  # the foot goes back


def test_limits_reflect_and_yaw_wraps():
    m = build_model("walking")
    k = m.dof_index("right_knee_flexion")
    s = np.tile(m.neutral_state(), (3, 1))
    s[:, k] = [-0.25, 1.0, 2.9]
    s[:, m.dof_index("yaw")] = [3.5, 0.0, -7.0]
    c = m.clip(s)
    lo, hi = m.low[k], m.high[k]
    np.testing.assert_allclose(c[:, k], [2 * lo + 0.25, 1.0, 2 * hi - 2.9])
    assert np.all(np.abs(c[:, m.dof_index("yaw")]) <= np.pi)


def test_static_weights_recovered_from_tables_3_2_and_3_3():
    names = [
        "thigh",
        "calf",
        "thigh",
        "calf",
        "torso",
        "upper_arm",
        "forearm",
        "upper_arm",
        "forearm",
        "head",
    ]
    w = np.array([STATIC_WEIGHTS[n] for n in names])
    w = 10 * w / w.sum()
    # camera 3 of the thesis: merged weight / view-dependent weight is proportional to the
    # static weight.  The printed Table 3.2 lost its L. Forearm row; the weights sum to 10.
    view = np.array(
        [
            1.756245,
            1.434011,
            0.563740,
            0.254320,
            1.011449,
            0.419396,
            0.864819,
            1.578187,
            0.0,
            1.326396,
        ]
    )
    view[8] = 10.0 - view.sum()
    merged = np.array(
        [
            0.698835,
            1.902044,
            0.224320,
            0.337326,
            0.067078,
            0.027814,
            1.720619,
            0.104664,
            1.574621,
            3.342680,
        ]
    )
    ratio = merged / view
    np.testing.assert_allclose(10 * ratio / ratio.sum(), w, rtol=2e-4)


def test_rotation_about_is_a_rotation(rng):
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    r = rotation_about(axis, rng.uniform(-3, 3, size=10))
    np.testing.assert_allclose(
        r @ np.swapaxes(r, -1, -2), np.broadcast_to(np.eye(3), r.shape), atol=1e-12
    )
    np.testing.assert_allclose(r @ axis, np.broadcast_to(axis, (10, 3)), atol=1e-12)


def test_the_head_cylinder_is_the_head_not_the_neck_or_the_crown():
    m = build_model("walking")
    s = m.neutral_state()[None]
    whole, cyl = m.limb_geometry(s, whole=True), m.limb_geometry(s)
    h = m.limb_names.index("head")
    neck, crown = whole.start[0, h], whole.end[0, h]
    lo, hi = HEAD_EXTENT
    np.testing.assert_allclose(cyl.start[0, h], neck + lo * (crown - neck), atol=1e-12)
    np.testing.assert_allclose(cyl.end[0, h], neck + hi * (crown - neck), atol=1e-12)
    r0, r1 = whole.radii0[h], whole.radii1[h]
    np.testing.assert_allclose(cyl.radii0[h], r0 + lo * (r1 - r0))
    np.testing.assert_allclose(cyl.radii1[h], (r0 + hi * (r1 - r0)) * HEAD_FAR_SCALE)
    assert np.all(cyl.radii1[h] < cyl.radii0[h])  # narrowing towards the crown
    # every other limb is its whole segment; the head keypoint stays the crown
    others = [i for i in range(len(m.limbs)) if i != h]
    np.testing.assert_allclose(cyl.start[:, others], whole.start[:, others])
    np.testing.assert_allclose(cyl.end[:, others], whole.end[:, others])
    np.testing.assert_allclose(
        m.joint_positions(s)[0, JOINT_NAMES.index("head")], crown, atol=1e-12
    )


def test_anatomical_limits_are_narrower_and_keep_a_walk():
    """Anatomical joint ranges against the thesis's.

    A walking knee flexes to 1.6 rad, not the thesis's 2.5; the full model keeps ranges
    for any motion; every anatomical range lies inside the thesis's.
    """
    from body_tracker.body import JOINT_LIMITS, joint_limits

    assert JOINT_LIMITS == ("anatomical", "thesis")
    for name in ("walking", "lower_body", "full"):
        thesis = build_model(name, limits="thesis")
        anat = build_model(name, limits="anatomical")
        assert np.all(anat.low >= thesis.low) and np.all(anat.high <= thesis.high)
        assert np.any(anat.high < thesis.high)
    walk = build_model("walking", limits="anatomical")
    k = walk.dof_index("right_knee_flexion")
    assert walk.high[k] == 1.6 and build_model("walking").high[k] == 2.5
    full = build_model("full", limits="anatomical")
    assert full.high[full.dof_index("right_knee_flexion")] > 2.0  # a squat is allowed there
    # the gait of the generator (hip -12..+35 deg, knee 5..57 deg) lies well inside
    s = walk.neutral_state()
    s[[walk.dof_index(n) for n in ("right_hip_flexion", "right_knee_flexion")]] = [0.61, 1.0]
    np.testing.assert_array_equal(walk.clip(s[None])[0], s)
    s[k] = 2.2  # a calf folded up behind the thigh is reflected back below the limit
    assert walk.clip(s[None])[0, k] <= 1.6
    with pytest.raises(ValueError, match="joint limits"):
        joint_limits("walking", "loose")


def test_the_full_models_feet_stand_on_their_soles_and_follow_the_calves():
    """Winter's foot: 0.152 of stature long, the sole 0.039 below the ankle, heel 0.035 behind.

    The foot turns with the calf (knee flexion tips the toes down, hip rotation turns
    them out) and about its 1-DOF ankle (positive flexion lifts the toes); the other
    models have no feet.
    """
    h = 1.8
    m = build_model("full", BodyShape.from_stature(h))
    assert m.dim == 26 and m.dof_names[-2:] == ("right_ankle_flexion", "left_ankle_flexion")
    for other in ("walking", "lower_body"):
        assert not any(n.endswith("_sole") for n in build_model(other).limb_names)
    s = m.neutral_state()
    g = m.limb_geometry(s[None])
    a = JOINT_NAMES.index("right_ankle")
    ankle = m.joint_positions(s[None])[0, a]
    f = m.limb_names.index("right_sole")
    foot = m.joints[m.limbs[f].joint]
    assert m.limbs[f].kind == "foot" and foot.name == "right_foot" and not foot.axes
    assert m.joints[foot.parent].name == "right_ankle"
    _, pos = m.forward(s[None])
    np.testing.assert_allclose(pos[0, foot.parent], ankle)  # the CSV's ankle is the ankle joint
    start, end = g.start[0, f], g.end[0, f]
    # the sole (the cylinder's lower edge) is flat on the floor at both ends
    sole = [p[2] - r[1] for p, r in ((start, g.radii0[f]), (end, g.radii1[f]))]
    np.testing.assert_allclose(sole, 0.0, atol=1e-3 * h)
    assert ankle[2] == pytest.approx(0.039 * h)
    assert start[0] - ankle[0] == pytest.approx(-0.035 * h)  # the heel behind the ankle
    assert end[0] - ankle[0] == pytest.approx((0.152 - 0.035) * h)  # the toes in front
    assert abs(start[1] - ankle[1]) < 1e-12 and abs(end[1] - ankle[1]) < 1e-12
    assert 2 * g.radii1[f][0] == pytest.approx(0.055 * h)  # the foot's breadth at the toes
    _, axis, _, _ = foot_segment(h)
    assert m.limbs[f].length == pytest.approx(np.linalg.norm(axis))

    def toe_from_ankle(state):
        geo = m.limb_geometry(state[None])
        return geo.end[0, f] - m.joint_positions(state[None])[0, a]

    bent = s.copy()
    bent[m.dof_index("right_knee_flexion")] = 1.0
    d = toe_from_ankle(bent)
    assert d[2] < -0.1 * h  # the calf points back, the toes down
    np.testing.assert_allclose(np.linalg.norm(d), np.linalg.norm(toe_from_ankle(s)))
    turned = s.copy()
    turned[m.dof_index("right_hip_rotation")] = 0.5
    assert toe_from_ankle(turned)[1] < -0.05 * h  # the right foot turns out, to the right
    lifted = s.copy()
    lifted[m.dof_index("right_ankle_flexion")] = 0.3
    d0, d1 = toe_from_ankle(s), toe_from_ankle(lifted)
    np.testing.assert_allclose(d1, rotation_about(np.array([0.0, -1, 0]), 0.3) @ d0, atol=1e-12)
    assert d1[2] > d0[2] + 0.02 * h
    np.testing.assert_allclose(m.joint_positions(lifted[None]), m.joint_positions(s[None]))
    # the left foot moves with nothing of the right leg
    lf = m.limb_names.index("left_sole")
    np.testing.assert_allclose(m.limb_geometry(bent[None]).end[0, lf], g.end[0, lf])
    lo, hi = m.low[m.dof_index("left_ankle_flexion")], m.high[m.dof_index("left_ankle_flexion")]
    assert -1.0 < lo < -0.8 and 0.3 < hi < 0.6


def test_the_full_models_spine_bends_the_chest_over_the_lower_torso():
    """Halfway up the torso: flexion leans the chest forward, lateral bend to the left.

    The lower torso, the pelvis and the legs stay; the neck, the head, the shoulders and
    the arms go with the chest.  At zero the joints are those of the rigid torso (the
    default, the thesis's and the synthetic renderer's), whose degrees of freedom and
    limbs the spine's, added last, leave at their indices.
    """
    shape = BodyShape.from_stature(1.8)
    m, rigid = build_model("full", shape, spine=True), build_model("full", shape)
    assert m.has_spine and not rigid.has_spine
    others = ("walking", "lower_body", "single_limb")
    assert not any(build_model(n, spine=True).has_spine for n in others)
    assert m.dof_names == rigid.dof_names + ("spine_flexion", "spine_lateral")
    assert m.limb_names == rigid.limb_names + ("chest",)
    s = m.neutral_state()
    base = dict(zip(JOINT_NAMES, m.joint_positions(s[None])[0]))
    np.testing.assert_allclose(
        m.joint_positions(s[None]), rigid.joint_positions(s[None][:, : rigid.dim]), atol=1e-12
    )
    g, gr = m.limb_geometry(s[None]), rigid.limb_geometry(s[None][:, : rigid.dim])
    torso, chest = m.limb_names.index("torso"), m.limb_names.index("chest")
    # the two halves make up the rigid torso: same axis ends and radii
    np.testing.assert_allclose(g.start[0, torso], gr.start[0, torso], atol=1e-12)
    np.testing.assert_allclose(g.end[0, torso], g.start[0, chest], atol=1e-12)
    np.testing.assert_allclose(g.end[0, chest], gr.end[0, torso], atol=1e-12)
    np.testing.assert_allclose(g.radii1[torso], g.radii0[chest])
    np.testing.assert_allclose(g.radii1[chest], gr.radii1[torso])
    legs = [JOINT_NAMES.index(n) for n in JOINT_NAMES if n.endswith(("_hip", "_knee", "_ankle"))]
    for dof, axis, sign in (("spine_flexion", 0, 1.0), ("spine_lateral", 1, 1.0)):
        t = s.copy()
        t[m.dof_index(dof)] = 0.5
        moved = m.joint_positions(t[None])[0]
        np.testing.assert_allclose(moved[legs], m.joint_positions(s[None])[0][legs], atol=1e-12)
        up = dict(zip(JOINT_NAMES, moved))
        assert sign * (up["thorax"][axis] - base["thorax"][axis]) > 0.1
        assert up["thorax"][2] < base["thorax"][2]
        assert up["left_shoulder"][2] < base["left_shoulder"][2] or axis == 0
        gt = m.limb_geometry(t[None])
        np.testing.assert_allclose(gt.end[0, torso], g.end[0, torso], atol=1e-12)
        assert np.linalg.norm(gt.end[0, chest] - g.end[0, chest]) > 0.1
    lo, hi = m.low[m.dof_index("spine_flexion")], m.high[m.dof_index("spine_flexion")]
    assert lo < 0 < hi
