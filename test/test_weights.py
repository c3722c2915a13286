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


def test_the_spines_two_trunk_halves_weigh_what_the_rigid_torso_weighs(three_cameras):
    """With the spine, the torso and the chest share the torso's weight (Limb.share).

    Without view weights every other limb weighs the same and the two halves together
    as much as one of them; the thesis's static weights split the torso's likewise.
    """
    from body_tracker.body import build_model
    from body_tracker.tracker import Tracker, TrackerConfig

    model = build_model("full", spine=True)
    rigid = build_model("full")
    torso, chest = model.limb_names.index("torso"), model.limb_names.index("chest")
    assert model.shares[torso] + model.shares[chest] == 1.0
    assert np.all(np.delete(model.shares, [torso, chest]) == 1.0)
    assert np.isclose(
        model.static_weights[torso] + model.static_weights[chest],
        rigid.static_weights[rigid.limb_names.index("torso")],
    )
    joints = model.joint_positions(model.neutral_state()[None])[0]
    images = [np.full((c.height, c.width, 3), 90, np.uint8) for c in three_cameras]
    for view in (False, True):
        cfg = TrackerConfig(
            model="full", spine=True, particles=8, measurements=("edge",), view_weights=view
        )
        tr = Tracker(cfg, three_cameras, joints)
        states = tr.initial_state[None].repeat(4, axis=0)
        e = np.asarray(tr.measure(states, tr.frames(images))["edge"][2])  # (C, N, L)
        np.testing.assert_allclose(e.sum(axis=-1), len(model.limbs))
        if not view:
            head = model.limb_names.index("head")
            np.testing.assert_allclose(e[..., torso] + e[..., chest], e[..., head])
