# SPDX-License-Identifier: BSD-3-Clause
"""Automatic initialisation (body_tracker.initialisation, ``track --init auto``)."""

from __future__ import annotations

import numpy as np
import pytest

from body_tracker.background import person_masks
from body_tracker.body import BodyShape, build_model
from body_tracker.calibration import load_calibration
from body_tracker.cli import main
from body_tracker.evaluation import evaluate
from body_tracker.initialisation import (
    FOOT_LIFT,
    STAY,
    STAY_SPAN,
    THIGH_TILT,
    Hull,
    auto_initialise,
    feet_grounded,
    foreground_moves,
    has_travelled,
    held_ghost,
    silhouette_iou,
    solid,
    stays_in_place,
    thighs_hanging,
    visual_hull,
)
from body_tracker.joints import read_joints
from body_tracker.mobo import MoboSequence
from body_tracker.synth import synthesize
from body_tracker.tracker import TrackerConfig


def _person(model, x=0.3, y=-0.2, yaw=0.7):
    s = model.neutral_state()
    s[model.dof_index("x")], s[model.dof_index("y")] = x, y
    s[model.dof_index("z")] += 0.0
    s[model.dof_index("yaw")] = yaw
    return s


def test_hull_finds_height_and_position(three_cameras):
    """The visual hull finds the person's height and position.

    Bounds: top within 6 cm of the model's crown, position within 5 cm (measured
    under 3 cm and 1 cm).  (Its heading is not tested: three views carve a hull whose
    cross-section follows the cameras as much as the chest, 0.8 rad off here, which is
    why the search tries four headings when the person does not walk.)
    """
    model = build_model("full", BodyShape.from_stature(1.8))
    state = _person(model)
    masks = [
        person_masks(model, state[None], cam, 1.0, 0.0, extremities=False)[0]
        for cam in three_cameras
    ]
    hull = visual_hull(three_cameras, [solid(m) for m in masks])
    geom = model.limb_geometry(state[None])
    crown = float(geom.end[0, model.limb_names.index("head"), 2])
    assert abs(hull.top - crown) < 0.06, (hull.top, crown)
    assert hull.floor == pytest.approx(0.0, abs=0.1)
    centre = hull.band(0.45, 0.60)[:, :2].mean(axis=0)
    assert np.linalg.norm(centre - state[:2]) < 0.05


def test_no_person_is_a_clear_error(three_cameras):
    from body_tracker.errors import InputError

    blank = [np.zeros((c.height, c.width), bool) for c in three_cameras]
    with pytest.raises(InputError, match="auto initialisation"):
        visual_hull(three_cameras, blank)


def test_overlap_is_one_for_the_model_itself(three_cameras):
    model = build_model("walking")
    state = _person(model)
    masks = [person_masks(model, state[None], cam, 1.0, 0.0)[0] for cam in three_cameras]
    assert silhouette_iou(model, state, three_cameras, masks) == pytest.approx(1.0)
    moved = state.copy()
    moved[0] += 0.3
    assert silhouette_iou(model, moved, three_cameras, masks) < 0.7


def test_a_start_keeps_both_feet_near_the_floor():
    """A standing or walking start has both ankles within FOOT_LIFT of the hull's floor.

    A leg lifted to the hip (the search put it on a ghost in the background) is not
    grounded; neither is a body floating above the floor.
    """
    model = build_model("full", BodyShape.from_stature(1.75))
    state = model.neutral_state()
    hull = Hull(points=np.zeros((1, 3)), floor=0.0, top=1.75)
    assert feet_grounded(model, state, hull)
    walking = state.copy()  # mid-swing: thigh forward, knee bent
    walking[model.dof_index("right_hip_flexion")] = 0.4
    walking[model.dof_index("right_knee_flexion")] = 0.9
    assert feet_grounded(model, walking, hull)
    raised = state.copy()
    raised[model.dof_index("right_hip_flexion")] = 1.5
    assert not feet_grounded(model, raised, hull)
    assert not feet_grounded(model, state, Hull(hull.points, -FOOT_LIFT - 0.1, 1.75))


def test_an_automatic_start_stands_on_its_hulls_floor():
    """The ground prior's height for a found start: the hull's floor plus the ankle's height.

    The stature is measured from the hull's floor, so the ground is there too, whether
    the hull's lowest voxels lie on z = 0 or on a raised floor.
    """
    from body_tracker.body import ANKLE_HEIGHT
    from body_tracker.initialisation import AutoInit

    model = build_model("full", BodyShape.from_stature(1.7))
    state = model.neutral_state()
    for floor in (0.0, 0.3):
        found = AutoInit(
            joints=model.joint_positions(state[None])[0],
            state=state,
            model=model,
            stature=1.7,
            yaw=0.0,
            score=1.0,
            facing="travel",
            hull=Hull(points=np.zeros((1, 3)), floor=floor, top=floor + 1.7),
        )
        assert found.ground_height == pytest.approx(floor + ANKLE_HEIGHT * 1.7)


def test_a_start_keeps_both_thighs_hanging():
    """A standing or walking start has both thighs within THIGH_TILT of straight down.

    A stride (the thigh 0.4 rad forward, the other 0.3 back) passes on a body turned 0.7 rad;
    a thigh raised past THIGH_TILT with the knee folded back under it (the foot still near
    the floor: a leg fitted to a ghost of the shorts) does not, forward or back.
    """
    model = build_model("full", BodyShape.from_stature(1.75))
    state = _person(model)
    assert thighs_hanging(model, state)
    stride = state.copy()
    stride[model.dof_index("right_hip_flexion")] = 0.4
    stride[model.dof_index("right_knee_flexion")] = 0.9
    stride[model.dof_index("left_hip_flexion")] = -0.3
    assert thighs_hanging(model, stride)
    tilt = np.radians(THIGH_TILT)
    for sign in (1.0, -1.0):
        folded = state.copy()
        folded[model.dof_index("left_hip_flexion")] = sign * (tilt + 0.1)
        folded[model.dof_index("left_knee_flexion")] = tilt + 0.1  # the shin hangs down
        assert not thighs_hanging(model, folded)
        hull = Hull(points=np.zeros((1, 3)), floor=0.0, top=1.75)
        if sign > 0:
            assert feet_grounded(model, folded, hull)  # the foot alone does not tell
    limb = build_model("single_limb", BodyShape.from_stature(1.75))  # no hip: passes
    assert thighs_hanging(limb, limb.neutral_state())


@pytest.fixture(scope="module")
def walk(tmp_path_factory):
    return synthesize(tmp_path_factory.mktemp("auto"), frames=11, seed=1)


@pytest.mark.slow
def test_auto_initialisation_of_a_synthetic_walk(walk):
    """The automatic initialisation finds the first pose of a synthetic walk.

    Bound: the pose found from the foreground of frame 0 (and frame 10 for the way the
    person walks) within 90 mm mean of the truth (measured 43 mm with the 24 search rounds
    now, 38 with 8, 58 with three restarts instead of the six; the standing template
    it starts from is 300-400 mm off).  The later sets are tried nearest first: the first
    here (frame 0 again) has not moved, so frame 10 gives the direction.
    """
    seq = MoboSequence(walk.root, walk.subject, walk.walk, walk.cameras)
    cams = load_calibration(walk.calibration_path).select(walk.cameras)
    truth = read_joints(walk.truth_path).row(0)
    a = auto_initialise(
        cams,
        seq.frame(0),
        [seq.background(c) for c in walk.cameras],
        model="walking",
        later=[seq.frame(0), seq.frame(10)],
        config=TrackerConfig(model="walking", particles=300, seed=0),
    )
    assert a.facing == "travel"
    assert 1.6 < a.stature < 2.0
    err = np.nanmean(np.linalg.norm(a.joints - truth, axis=1)) * 1000
    assert err < 90.0, err


def test_the_full_models_start_is_searched_with_the_rigid_torso(walk):
    """With the spine on, the start is the rigid torso's search, seed for seed.

    The search's body has no spine, whatever the setting: the tracker fits its own body,
    spine and all, to the joints found.
    """
    seq = MoboSequence(walk.root, walk.subject, walk.walk, walk.cameras)
    cams = load_calibration(walk.calibration_path).select(walk.cameras)
    found = [
        auto_initialise(
            cams,
            seq.frame(0),
            [seq.background(c) for c in walk.cameras],
            model="full",
            later=[seq.frame(10)],
            config=TrackerConfig(
                model="full", spine=spine, particles=60, layers=1, seed=0, threads=1
            ),
            rounds=3,
            restarts=1,
        )
        for spine in (True, False)
    ]
    assert not any(a.model.has_spine for a in found)
    np.testing.assert_array_equal(found[0].joints, found[1].joints)
    moved = [n for n in found[0].model.dof_names if n.endswith("_flexion")]
    assert any(found[0].state[found[0].model.dof_index(n)] != 0.0 for n in moved)  # searched


@pytest.mark.slow
def test_has_travelled_tells_a_walk_from_a_person_in_place(walk):
    """At its 11th set the node asks whether the hull moved over TRAVEL since the first."""
    seq = MoboSequence(walk.root, walk.subject, walk.walk, walk.cameras)
    cams = load_calibration(walk.calibration_path).select(walk.cameras)
    bgs = [seq.background(c) for c in walk.cameras]
    assert has_travelled(cams, seq.frame(0), seq.frame(10), bgs, 0.12)
    assert not has_travelled(cams, seq.frame(0), seq.frame(0), bgs, 0.12)
    blank = [np.asarray(b) for b in bgs]  # no person in the first set: not yet
    assert not has_travelled(cams, blank, seq.frame(10), bgs, 0.12)


def test_foreground_moves_follow_the_walker(walk):
    """The foreground's centre moves with the person's pelvis; none where nobody is seen.

    Bound: within 0.1 m of the true pelvis's horizontal move (the centre is the whole
    silhouette's, arms and legs swinging; measured 0.01-0.03 m).
    """
    seq = MoboSequence(walk.root, walk.subject, walk.walk, walk.cameras)
    cams = load_calibration(walk.calibration_path).select(walk.cameras)
    bgs = [seq.background(c) for c in walk.cameras]
    truth = read_joints(walk.truth_path)
    later = [5, 10]
    moves = foreground_moves(cams, seq.frame(0), [seq.frame(k) for k in later] + [bgs], bgs, 0.12)
    pelvis = [np.linalg.norm((truth.row(k)[0] - truth.row(0)[0])[:2]) for k in later]
    np.testing.assert_allclose(moves[:2], pelvis, atol=0.1)
    assert np.isnan(moves[2])  # the empty scene: nobody seen
    assert np.all(np.isnan(foreground_moves(cams, bgs, [seq.frame(5)], bgs, 0.12)))


def test_the_ghost_of_held_sets_is_told_by_their_span_and_the_persons_move(walk):
    """The node's background_sets: ``ghost: auto`` decided over the held sets.

    Twelve copies of frame 0 over 3 s: the person stays, the ghost is held as the person;
    over 1 s the sets are too short to tell; a person gone from the later sets (the empty
    scene) is not seen to stay; a setting other than auto is kept.
    """
    seq = MoboSequence(walk.root, walk.subject, walk.walk, walk.cameras)
    cams = load_calibration(walk.calibration_path).select(walk.cameras)
    bgs = [seq.background(c) for c in walk.cameras]
    still = [seq.frame(0)] * 12
    ghost, why = held_ghost("auto", cams, still, 3.0, bgs, 0.1)
    assert ghost == "person" and "moved 0.00 m" in why, why
    ghost, why = held_ghost("auto", cams, still, STAY_SPAN - 1.0, bgs, 0.1)
    assert ghost == "background" and "too short" in why, why
    gone = [seq.frame(0)] + [bgs] * 11
    ghost, why = held_ghost("auto", cams, gone, 3.0, bgs, 0.1)
    assert ghost == "background" and "not seen" in why, why
    assert held_ghost("person", cams, gone, 0.5, bgs, 0.1) == ("person", "as set")


def test_stays_in_place_is_the_median_move_under_stay():
    """More than half of the sets that see the person within STAY of the start."""
    near, far = 0.5 * STAY, 2.0 * STAY
    assert stays_in_place(np.array([near, near, far]))
    assert not stays_in_place(np.array([near, far, far]))
    assert stays_in_place(np.array([near, np.nan, np.nan]))  # unseen sets do not count
    assert not stays_in_place(np.array([np.nan, np.nan]))  # nobody seen: nothing held
    assert not stays_in_place(np.array([]))


@pytest.mark.slow
def test_track_init_auto(walk, tmp_path, capsys):
    """``track --init auto`` tracks a synthetic walk from the foreground alone.

    ``track --init auto`` starts without an initial pose; bound: 110 mm mean over the
    11 frames (measured 58 mm, 59 before the written joints were smoothed, 53 with 8
    search rounds; from the true first pose 24 mm).
    """
    out = tmp_path / "auto.csv"
    rc = main(
        [
            "track",
            "--mobo",
            str(walk.root),
            "--subject",
            walk.subject,
            "--walk",
            walk.walk,
            "--cameras",
            ",".join(walk.cameras),
            "--calib",
            str(walk.calibration_path),
            "--init",
            "auto",
            "--out",
            str(out),
            "--model",
            "walking",
            "--particles",
            "300",
            "--threads",
            "1",
        ]
    )
    assert rc == 0
    assert "auto initialisation: stature" in capsys.readouterr().err
    ev = evaluate(read_joints(out), read_joints(walk.truth_path))
    assert ev.frames == 11 and ev.mean_mm < 110.0, ev.mean_mm
