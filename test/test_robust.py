# SPDX-License-Identifier: BSD-3-Clause
"""Priors a person obeys (the ground), loss detection and recovery: docs/experiments/stress.md."""

from conftest import tsai_camera
import numpy as np
import pytest

from body_tracker.body import ANKLE_HEIGHT, JOINT_NAMES, build_model
from body_tracker.errors import InputError
from body_tracker.tracker import FLOOR_TOLERANCE, GroundContact, Tracker, TrackerConfig


def test_ground_contact_penalises_a_floating_or_sinking_body():
    model = build_model("walking", limits="anatomical")
    g = GroundContact.of(model, 0.05)
    s = model.neutral_state()  # the ankles at 0.039 of stature above the floor
    states = np.repeat(s[None], 4, axis=0)
    states[1, 2] += 0.33  # floated up, as on the light-step sequence
    states[2, 2] -= 0.1  # sunk into the floor
    states[3, model.dof_index("right_knee_flexion")] = (
        1.0  # one foot lifted: the other still stands
    )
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


def test_ground_contact_stands_where_the_initial_pose_stands():
    """A treadmill's belt or a stage: the floor is the initial pose's, not z = 0."""
    model = build_model("full", limits="anatomical")
    s = model.neutral_state()
    raised = s.copy()
    raised[model.dof_index("z")] += 0.08  # on a belt 8 cm above the calibration's z = 0
    g = GroundContact.of(model, 0.05, raised)
    assert g.height == pytest.approx(ANKLE_HEIGHT * model.shape.stature + 0.08, abs=1e-9)
    lp = g.log_prior(model.limb_geometry(np.stack([raised, s])))
    assert lp[0] == pytest.approx(0.0, abs=1e-12)  # standing on the belt costs nothing
    np.testing.assert_allclose(lp[1], -0.5 * (0.08 / 0.05) ** 2, rtol=1e-6)
    # a foot lifted in the initial pose: the other (lower) ankle gives the floor
    lifted = raised.copy()
    lifted[model.dof_index("right_knee_flexion")] = 1.0
    assert GroundContact.of(model, 0.05, lifted).height == pytest.approx(g.height, abs=1e-9)
    # an ankle within the tolerance of its height over z = 0: the pose's own error
    near = s.copy()
    near[model.dof_index("z")] += 0.8 * FLOOR_TOLERANCE
    nominal = ANKLE_HEIGHT * model.shape.stature
    assert GroundContact.of(model, 0.05, near).height == pytest.approx(nominal)
    low = s.copy()
    low[model.dof_index("z")] -= 1.5 * FLOOR_TOLERANCE  # a floor below z = 0
    assert GroundContact.of(model, 0.05, low).height == pytest.approx(
        nominal - 1.5 * FLOOR_TOLERANCE, abs=1e-9
    )
    # another pass of the same person keeps the first pass's floor
    assert GroundContact.of(model, 0.05, s, height=g.height).height == g.height
    # the tracker takes it from its initial joints
    joints = model.joint_positions(raised[None])[0]
    config = TrackerConfig(model="full", measurements=("edge",), particles=10, threads=1)
    tr = Tracker(config, [tsai_camera()], joints)
    assert tr.ground.height == pytest.approx(g.height, abs=2e-3)


def test_loss_rule_counts_views():
    from body_tracker.recovery import LossMonitor, RecoveryConfig

    mon = LossMonitor(RecoveryConfig(loss_support=0.4))
    assert mon.update(1, np.array([0.1, 0.1, 0.1])) == ""  # no reference yet: never lost
    mon = LossMonitor(RecoveryConfig(loss_support=0.4))
    mon.remember(
        np.array([0.9, 0.25, 0.8])
    )  # the first frame: one view's support is low all along
    assert mon.update(1, np.array([0.85, 0.2, 0.8])) == ""  # low, but as low as ever: not lost
    assert mon.update(2, np.array([0.9, 0.05, 0.8])) == ""  # one view off (an occluder): not lost
    np.testing.assert_array_equal(
        mon.lost_views(np.array([0.0, 0.2, np.nan])), [True, False, True]
    )
    assert mon.update(3, np.array([0.1, 0.2, 0.05])) == "lost" and mon.due()
    mon.since_spread += 1
    assert mon.update(4, np.array([0.1, 0.2, 0.05])) == "" and not mon.due()
    assert len(mon.history) == 3  # lost frames do not lower the reference
    assert mon.update(5, np.array([0.8, 0.2, 0.7])) == "recovered" and mon.status == "tracking"
    assert (mon.losses, mon.recoveries) == (1, 1)
    with pytest.raises(InputError, match="recovery"):
        TrackerConfig(recovery=RecoveryConfig(loss_support=1.5)).validate()


FORCED_AT, RECOVER_WITHIN, FRAMES = 4, 2, 10


@pytest.fixture(scope="module")
def walk(tmp_path_factory):
    from body_tracker.synth import synthesize

    return synthesize(tmp_path_factory.mktemp("loss"), frames=FRAMES, seed=1, backgrounds=1)


def _track(walk, recovery: bool):
    """lower_body on a short walk; at frame FORCED_AT every particle is moved 1 m away."""
    from body_tracker.calibration import load_calibration
    from body_tracker.evaluation import evaluate
    from body_tracker.joints import JointTrack, read_joints
    from body_tracker.mobo import MoboSequence
    from body_tracker.recovery import RecoveryConfig
    from body_tracker.tracker import Tracker

    seq = MoboSequence(walk.root, walk.subject, walk.walk, walk.cameras)
    truth = read_joints(walk.truth_path)
    cfg = TrackerConfig(
        model="lower_body",
        particles=250,
        measurements=("edge", "background"),
        seed=0,
        recovery=RecoveryConfig(enabled=recovery),
    )
    tracker = Tracker(
        cfg,
        load_calibration(walk.calibration_path).select(walk.cameras),
        truth.positions[0],
        [seq.background(c) for c in walk.cameras],
    )
    estimates, errors = [], []
    for k in range(FRAMES):
        if k == FORCED_AT:
            tracker.filter.states[:, 0] += 1.0
            tracker.filter.previous[:, 0] += 1.0
        est = tracker.step(seq.frame(k))
        estimates.append(est)
        ev = evaluate(JointTrack(np.array([k]), est.joints[None]), truth)
        errors.append(ev.mean_mm)
    return estimates, np.array(errors)


@pytest.mark.slow
def test_a_forced_loss_is_detected_and_recovered(walk):
    """A lost person is found again.

    Particles moved 1 m away are seen off the foreground at once, re-spread around the
    triangulated foreground, and the person is tracked again within RECOVER_WITHIN frames.
    """
    est, err = _track(walk, recovery=True)
    assert all(e.status == "tracking" and e.event == "" for e in est[1:FORCED_AT])
    assert est[FORCED_AT].event == "lost" and est[FORCED_AT].respread
    assert min(est[FORCED_AT].support[0], est[FORCED_AT].support[2]) < 0.1  # the side views see it
    back = [k for k in range(FORCED_AT + 1, FRAMES) if est[k].event == "recovered"]
    assert back and back[0] <= FORCED_AT + RECOVER_WITHIN
    assert all(e.status == "tracking" for e in est[back[0] :])
    assert err[FORCED_AT + RECOVER_WITHIN :].max() < 100.0, err
    # the offline log and its --diagnostics JSON report the loss and the recovery
    import json

    from body_tracker.offline import _diagnostics, _watch_note

    row = json.loads(json.dumps(_diagnostics(FORCED_AT, est[FORCED_AT])))
    assert (
        row["event"] == "lost"
        and row["status"] == "lost"
        and row["respread"]
        and len(row["support"]) == 3
    )
    assert "LOST" in _watch_note(est[FORCED_AT]) and "recovered" in _watch_note(est[back[0]])
    assert _watch_note(est[1]) == ""
    # without recovery the filter stays lost: the test above can fail
    est_off, err_off = _track(walk, recovery=False)
    assert err_off[FORCED_AT:].min() > 500.0 and all(e.event == "" for e in est_off)


def test_arms_swing_in_opposition():
    """The arm posture prior's preferences.

    The arm posture prior prefers the arms swinging in opposition about their initial
    pose: a swing flipped forward-for-back, or a forearm folded up, costs more than the walk.
    """
    from body_tracker.tracker import ArmPosture

    model = build_model("walking", limits="anatomical")
    rs, ls, re = (
        model.dof_index(n)
        for n in ("right_shoulder_flexion", "left_shoulder_flexion", "right_elbow_flexion")
    )
    s0 = model.neutral_state()
    s0[[rs, ls, re]] = [0.3, -0.3, 0.3]
    prior = ArmPosture.of(model, s0, 0.3)
    states = np.repeat(s0[None], 4, axis=0)
    states[1, [rs, ls]] = [-0.3, 0.3]  # half a stride later: both arms swung through
    states[2, rs] = -0.3  # the right arm flipped back while the left is back too
    states[3, re] = 1.5  # the forearm folded up
    lp = prior.log_prior(states)
    assert lp[1] == pytest.approx(lp[0])
    assert lp[2] < lp[0] - 5 and lp[3] < lp[0] - 5
    assert ArmPosture.of(model, s0, 0.0) is None and ArmPosture.of(model, s0, np.inf) is None
    assert ArmPosture.of(build_model("lower_body"), np.zeros(12), 0.3) is None


class _Foreground:
    """A stand-in for a CameraFrame whose foreground is a given level-0 silhouette."""

    def __init__(self, mask: np.ndarray):
        self.mask = mask

    def foreground_mask(self, level: int = 2) -> np.ndarray:
        import cv2

        h, w = self.mask.shape
        size = (-(-w // 2**level), -(-h // 2**level))
        return cv2.resize(self.mask.astype(np.uint8), size, interpolation=cv2.INTER_AREA) > 0


def _raised_right_arm(model):
    """A standing person with the right arm raised sideways, and the same with it hanging."""
    person = model.neutral_state()
    person[model.dof_index("yaw")] = 0.4
    person[model.dof_index("right_shoulder_abduction")] = 1.4
    person[model.dof_index("right_elbow_flexion")] = 0.3
    hanging = person.copy()
    hanging[model.dof_index("right_shoulder_abduction")] = 0.1
    hanging[model.dof_index("right_elbow_flexion")] = 0.1
    return person, hanging


def test_limb_search_finds_an_arm_the_estimate_left(three_cameras):
    """An arm raised while the estimate's hangs is found, and only that arm.

    The silhouettes of a person with the right arm raised; an estimate with it hanging
    (inside the torso's widened silhouette): the right arm's drawn poses put at least
    SEARCH_GAIN more of their samples on unexplained foreground than the estimate's
    (measured 0.6-0.7 over five seeds), the left arm (where the person's is) is not
    found, and from the person's own pose nothing is.  A forearm raised above the elbow
    while the estimate's points straight on is found as the forearm alone.
    """
    from body_tracker.background import person_masks
    from body_tracker.body import BodyShape
    from body_tracker.recovery import SEARCH_GAIN, SEARCH_TOP, find_lost_chains, search_chains
    from body_tracker.settings import default_limb_search

    model = build_model("full", BodyShape.from_stature(1.75))
    person, hanging = _raised_right_arm(model)
    frames = [
        _Foreground(person_masks(model, person[None], cam, 1.0, 0.0)[0]) for cam in three_cameras
    ]
    rng = np.random.default_rng(0)
    found = find_lost_chains(model, three_cameras, frames, hanging, search_chains("arms"), rng)
    assert [c.name for c in found] == ["right_arm"]
    arm = found[0]
    assert arm.gain >= SEARCH_GAIN and arm.states.shape == (SEARCH_TOP, model.dim)
    moved = [model.dof_names[i] for i in arm.dofs]
    assert moved == [
        "right_shoulder_flexion",
        "right_shoulder_abduction",
        "right_shoulder_rotation",
        "right_elbow_flexion",
    ]
    rest = np.setdiff1d(np.arange(model.dim), arm.dofs)
    assert np.array_equal(arm.states[:, rest], np.repeat(hanging[None, rest], SEARCH_TOP, 0))
    # the best drawn pose lifts the arm: its wrist well above the hanging one
    joints = model.joint_positions(np.stack([hanging, arm.states[0]]))
    wrist = JOINT_NAMES.index("right_wrist")
    assert joints[1, wrist, 2] - joints[0, wrist, 2] > 0.3
    assert not find_lost_chains(model, three_cameras, frames, person, search_chains("limbs"), rng)
    # the forearm alone: raised above the elbow in the person, straight on in the estimate
    person[model.dof_index("right_shoulder_rotation")] = 1.0
    person[model.dof_index("right_elbow_flexion")] = 1.4
    straight = person.copy()
    straight[model.dof_index("right_elbow_flexion")] = 0.0
    frames = [
        _Foreground(person_masks(model, person[None], cam, 1.0, 0.0)[0]) for cam in three_cameras
    ]
    found = find_lost_chains(model, three_cameras, frames, straight, search_chains("arms"), rng)
    assert [c.name for c in found] == ["right_forearm"]
    assert [model.dof_names[i] for i in found[0].dofs] == [
        "right_shoulder_rotation",
        "right_elbow_flexion",
    ]
    assert not find_lost_chains(model, three_cameras, frames, person, search_chains("arms"), rng)
    assert search_chains("off") == ()
    assert default_limb_search("full") == "arms" and default_limb_search("walking") == "off"
    with pytest.raises(ValueError, match="limb_search"):
        search_chains("hands")


def test_limb_search_moves_part_of_the_particles(three_cameras):
    """The found arm's poses go to SEARCH_SHARE of the particles, their other joints kept.

    After the move: the weights are even; SEARCH_SHARE of the particles have the right
    arm within 5 sigma (SEARCH_NOISE) of one of the poses found, the others keep the arm
    they had; no particle's other degrees of freedom change (the particles are resampled
    first, so each is one of the old ones but for the arm).
    """
    from body_tracker.body import BodyShape
    from body_tracker.filter import ParticleFilter
    from body_tracker.prior import PriorConfig, TemporalPrior
    from body_tracker.recovery import (
        SEARCH_NOISE,
        SEARCH_SHARE,
        FoundChain,
        move_to_chains,
    )

    model = build_model("full", BodyShape.from_stature(1.75))
    person, hanging = _raised_right_arm(model)
    rng = np.random.default_rng(1)
    f = ParticleFilter(TemporalPrior(model, PriorConfig()), 400, rng)
    f.initialise(hanging, spread=np.where(model.is_angle, 0.02, 0.01))
    old = f.states.copy()
    arm = ("right_shoulder_", "right_elbow_")
    dofs = np.array([i for i, n in enumerate(model.dof_names) if n.startswith(arm)])
    found = FoundChain("right_arm", dofs, np.repeat(person[None], 3, 0), gain=0.7)
    move_to_chains(f, model, [found], rng)
    assert np.allclose(f.weights, 1.0 / f.n)
    near = np.all(np.abs(f.states[:, dofs] - person[dofs]) < 5 * SEARCH_NOISE, axis=1)
    assert near.sum() == round(SEARCH_SHARE * f.n)
    rest = np.setdiff1d(np.arange(model.dim), dofs)
    for s in f.states:
        assert np.any(np.all(old[:, rest] == s[rest], axis=1))
    assert np.array_equal(f.previous[near], f.states[near])  # no velocity


def test_the_tracker_raises_an_arm_it_left_hanging(three_cameras):
    """End to end: the tracker started with the right arm hanging finds it raised.

    Flat-coloured silhouettes of a person with the right arm raised on a plain background;
    the tracker (full model, 300 particles) starts from the same pose with the arm hanging.
    With the limb search (the full model's default) the arm is searched again at the
    first step after the start, and over the last three of eight frames the estimate's
    right wrist stands over 0.3 m above where it hung (the raised wrist is 0.48 m above
    the hanging one; measured 0.53-0.55; a single frame after a find can still fall back,
    0.36 -> 0.12 at the fourth); without it, it stays within 0.15 m (measured 0.02).
    """
    from body_tracker.background import person_masks
    from body_tracker.body import BodyShape
    from body_tracker.recovery import RecoveryConfig
    from body_tracker.tracker import Tracker

    model = build_model("full", BodyShape.from_stature(1.75))
    person, hanging = _raised_right_arm(model)
    backgrounds, images = [], []
    for cam in three_cameras:
        bg = np.full((cam.height, cam.width, 3), 90, np.uint8)
        img = bg.copy()
        img[person_masks(model, person[None], cam, 1.0, 0.0)[0]] = (200, 150, 120)
        backgrounds.append(bg)
        images.append(img)
    wrist = JOINT_NAMES.index("right_wrist")
    start = model.joint_positions(hanging[None])[0]
    rises = {}
    for search in ("auto", "off"):
        cfg = TrackerConfig(
            model="full",
            particles=300,
            layers=2,
            threads=1,
            seed=0,
            recovery=RecoveryConfig(limb_search=search),
        )
        tr = Tracker(cfg, three_cameras, start, backgrounds)
        found, rise = [], []
        for _ in range(8):
            found.append(tr.step(images).searched)
            assert tr.last_state is not None
            rise.append(
                float(model.joint_positions(tr.last_state[None])[0, wrist, 2] - start[wrist, 2])
            )
        rises[search] = rise[-3:]
        if search == "auto":
            assert found[0] == () and "right_arm" in found[1], found
    assert min(rises["auto"]) > 0.3 and max(map(abs, rises["off"])) < 0.15, rises
