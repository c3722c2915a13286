# SPDX-License-Identifier: BSD-3-Clause
"""Backgrounds with the person present.

Backgrounds with the person present: the masked temporal median (body_tracker.background)
against the plain one, on a synthetic sequence whose true background is known.
"""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from body_tracker.background import (
    backgrounds_from_sets,
    colour_ghost,
    estimate_background,
    estimate_method,
    ghost_fraction,
    joints_for_frames,
    masked_median,
    person_masks,
    posed_states,
    sample_frames,
    stable_background,
)
from body_tracker.calibration import load_calibration
from body_tracker.cli import main
from body_tracker.joints import JointTrack, read_joints
from body_tracker.mobo import MoboSequence, read_image, silhouette_path, temporal_median
from body_tracker.synth import synthesize
from body_tracker.tracker import Tracker, TrackerConfig

FRAMES = 16


@pytest.fixture(scope="module")
def synth(tmp_path_factory):
    return synthesize(tmp_path_factory.mktemp("bg"), frames=FRAMES, seed=1)


def test_masked_median_is_the_median_of_the_unmasked_frames(rng):
    frames = [rng.integers(0, 256, (9, 7, 3), dtype=np.uint8) for _ in range(6)]
    masks = rng.random((6, 9, 7)) < 0.4
    masks[:, 4, 3] = True  # never seen: inpainted from its neighbours
    image, unseen = masked_median(frames, masks, rows_per_chunk=4)
    stack = np.stack(frames).astype(float)
    stack[masks] = np.nan
    with np.errstate(all="ignore"), pytest.warns(RuntimeWarning):
        expected = np.nanmedian(stack, axis=0)
    seen = ~unseen
    assert unseen.sum() == (masks.all(axis=0)).sum() and unseen[4, 3]
    np.testing.assert_allclose(image[seen], np.round(expected[seen]), atol=0.51)
    lo, hi = image[seen].min(axis=0), image[seen].max(axis=0)
    assert np.all(image[4, 3] >= lo) and np.all(image[4, 3] <= hi)


@pytest.mark.slow
def test_masked_median_is_closer_to_the_true_background(synth):
    """The masked median against the plain one, inside and outside the person's region.

    Bounds: inside the region the person ever covers, the masked median's mean
    error (max over channels, grey levels) is under 0.45 of the plain median's and under 8
    (margins over what it reaches: the unmasked floor shadow is most of what is left);
    its ghost fraction is within 0.05 of the true background's (the person's own
    colours that match the scene), and the plain median's is 0.1 above it in some camera.
    """
    seq = MoboSequence(synth.root, synth.subject, synth.walk, synth.cameras)
    cal = load_calibration(synth.calibration_path)
    truth = read_joints(synth.truth_path)
    idx = sample_frames(len(seq), FRAMES)
    model, states = posed_states("full", joints_for_frames(truth, idx))
    excess = []
    for ci, name in enumerate(synth.cameras):
        cam = cal.cameras[name]
        frames = [seq.frame(k)[ci] for k in idx]
        true = seq.background(name)
        sil = np.array(
            [
                read_image(silhouette_path(synth.root, synth.subject, synth.walk, name, k), 0) > 0
                for k in idx
            ]
        )
        union = sil.any(axis=0)
        est = estimate_background(frames, cam, model, states)
        plain = np.median(np.stack(frames), axis=0).astype(np.uint8)

        def err(img):
            return np.abs(img.astype(float) - true.astype(float)).max(axis=2)[union].mean()

        assert err(est.image) < 0.45 * err(plain) and err(est.image) < 8.0, (
            name,
            err(est.image),
            err(plain),
        )
        # the widened mask holds the rendered person (feet, hands, hair included)
        wide = person_masks(model, states, cam)
        assert np.mean([m[s].mean() for m, s in zip(wide, sil)]) > 0.97
        cores = person_masks(model, states, cam, 1.0, 0.0, extremities=False)
        true_ghost = ghost_fraction(true, frames, cores)
        assert est.ghost < true_ghost + 0.05, (name, est.ghost, true_ghost)
        excess.append(ghost_fraction(plain, frames, cores) - est.ghost)
        assert est.unseen < 0.05
    assert max(excess) > 0.1, excess


def _swaying_person(rng, frames=40, share=0.6):
    """A static textured scene with camera noise and a textured "person" that sways in place.

    The person (a shaded, speckled rectangle) stands at one place in the first ``share``
    of the frames, swaying by a few pixels from frame to frame, and at another after that:
    the median of the frames shows it at the first place.  Returns (frames, scene, where).
    """
    h, w = 60, 80
    scene = cv2.GaussianBlur(rng.integers(0, 256, (h, w, 3), dtype=np.uint8), (0, 0), 1.5)
    scene = cv2.normalize(scene, None, 20, 235, cv2.NORM_MINMAX)
    yy, xx = np.mgrid[0:30, 0:16]
    body = np.stack([120 + 3 * xx + 2 * yy, 90 + 4 * yy, 60 + 6 * xx], axis=2)
    body = np.clip(body + rng.normal(0, 12, body.shape), 0, 255)  # skin, shading, speckle
    where = np.zeros((h, w), bool)
    out = []
    for k in range(frames):
        img = scene.astype(float)
        if k < share * frames:
            x0, y0 = 20 + int(round(3 * np.sin(1.3 * k))), 15 + int(round(2 * np.cos(0.9 * k)))
            where[y0 : y0 + 30, x0 : x0 + 16] = True
        else:
            x0, y0 = 58, 15
        img[y0 : y0 + 30, x0 : x0 + 16] = body
        out.append(np.clip(img + rng.normal(0, 0.8, img.shape), 0, 255).round().astype(np.uint8))
    return out, scene, where


def test_stable_background_sees_the_scene_behind_a_person_who_stays(rng):
    """The still-pixel mode against the median, where a swaying person stays 60 % of the time.

    Bounds: where the person stood (the median holds them there: mean difference from the
    scene over 40 grey levels), the stable background differs from the scene by under 4
    levels on average (measured over five seeds: 0.05-0.11 against the median's 48-59);
    elsewhere both are the scene within 2 levels.
    """
    frames, scene, where = _swaying_person(rng)
    stable = stable_background(frames, count=19).astype(float)
    median = np.median(np.stack(frames), axis=0)
    err = lambda img, m: np.abs(img - scene.astype(float)).max(axis=2)[m].mean()  # noqa: E731
    covered = where & (
        np.mean([np.abs(f.astype(float) - scene).max(axis=2) > 30 for f in frames], axis=0) > 0.5
    )
    assert covered.sum() > 100
    assert err(median, covered) > 40, err(median, covered)
    assert err(stable, covered) < 4, err(stable, covered)
    elsewhere = ~where
    elsewhere[:, 55:] = False  # the person's second place
    assert err(stable, elsewhere) < 2 and err(median, elsewhere) < 2


def test_stable_background_falls_back_to_the_median_where_nothing_keeps_still(rng):
    """Pixels never still take the median of the samples; a still pair gives its own value.

    Consecutive frames differ by 30 grey levels or more (over the tolerance), except
    frames 4 and 5, which agree in the left half of the image.
    """
    n = 12
    frames = [rng.integers(0, 6, (8, 10, 3)) + (37 * k) % 200 for k in range(n)]
    frames[5][:, :5] = frames[4][:, :5]
    frames = [f.astype(np.uint8) for f in frames]
    got = stable_background(frames, count=n - 1)
    samples = np.stack([frames[k + d] for k in range(n - 1) for d in (0, 1)])
    np.testing.assert_array_equal(got[:, 5:], np.round(np.median(samples, axis=0))[:, 5:])
    np.testing.assert_array_equal(got[:, :5], frames[4][:, :5])
    np.testing.assert_array_equal(stable_background(frames[:1]), frames[0])  # its own background


def test_backgrounds_from_held_sets_are_each_cameras_estimate(rng):
    """The node's background_sets: sets of images (one per camera) give one estimate each."""
    cams = [_swaying_person(rng, frames=20) for _ in range(2)]
    sets = [[cams[0][0][k], cams[1][0][k]] for k in range(20)]
    stable = backgrounds_from_sets(sets, "stable")
    median = backgrounds_from_sets(sets, "median")
    for ci, (frames, scene, where) in enumerate(cams):
        np.testing.assert_array_equal(stable[ci], stable_background(frames, count=19))
        np.testing.assert_array_equal(median[ci], temporal_median(frames))
    with pytest.raises(ValueError, match="at least 2 sets"):
        backgrounds_from_sets(sets[:1], "median")
    with pytest.raises(ValueError, match="unknown background estimate 'mode'"):
        backgrounds_from_sets(sets, "mode")


def test_the_estimate_follows_the_start():
    """The still-pixel mode for an automatic start, the temporal median for a given pose."""
    assert estimate_method(auto=True) == "stable"
    assert estimate_method(auto=False) == "median"


def test_joints_rows_are_held_until_the_next_one():
    track = JointTrack(np.array([4, 0]), np.stack([np.full((15, 3), 4.0), np.zeros((15, 3))]))
    rows = joints_for_frames(track, [0, 2, 4, 9])
    assert [r[0, 0] for r in rows] == [0.0, 0.0, 4.0, 4.0]


def test_background_command_writes_where_track_finds_it(synth, tmp_path, capsys):
    args = [
        "background",
        "--mobo",
        str(synth.root),
        "--subject",
        synth.subject,
        "--walk",
        synth.walk,
        "--cameras",
        ",".join(synth.cameras),
        "--calib",
        str(synth.calibration_path),
        "--joints",
        str(synth.truth_path),
        "--count",
        "8",
    ]
    # the synthetic sequence has true backgrounds: not replaced unless asked
    assert main(args) == 2
    err = capsys.readouterr().err
    assert (
        len(err.strip().splitlines()) == 1
        and "already holds background images (give --overwrite" in err
    )
    assert main(args + ["--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert out.count("ghost") == len(synth.cameras)
    # the output root is a MoBo root whose bgImage the sequence's reader takes
    for name in synth.cameras:
        img = read_image(
            tmp_path
            / "moboJpg"
            / synth.subject
            / "bgImage"
            / name
            / "backgroundImage22_00000000.jpg"
        )
        assert img.shape == seq_shape(synth)
    assert main(args[:-2] + ["--count", "4", "--out", str(tmp_path)]) == 2  # already there now
    capsys.readouterr()


def seq_shape(synth):
    return read_image(
        MoboSequence(synth.root, synth.subject, synth.walk, synth.cameras).frame_files(0)[0]
    ).shape


def _ghost_setup(synth):
    """Cameras, frame 0, the true backgrounds and ones that hold the person of frame 0.

    The ghosted background is the true one with the rendered person of frame 0 pasted
    in: what the temporal median shows where a person stood for most of the frames.
    """
    seq = MoboSequence(synth.root, synth.subject, synth.walk, synth.cameras)
    cal = load_calibration(synth.calibration_path)
    cams = [cal.cameras[n] for n in synth.cameras]
    frame0 = seq.frame(0)
    true, ghosted = [], []
    for ci, name in enumerate(synth.cameras):
        sil = read_image(silhouette_path(synth.root, synth.subject, synth.walk, name, 0), 0) > 0
        bg = seq.background(name)
        g = bg.copy()
        g[sil] = frame0[ci][sil]
        true.append(bg)
        ghosted.append(g)
    return cams, frame0, true, ghosted


def test_a_ghost_in_an_estimated_background_is_held_as_the_person(synth):
    """ghost: person, on a background that shows the person standing where frame 0 has them.

    Bounds: the held share of the model's silhouette is over 0.8 with the ghost (the
    pasted person covers the narrower model; a few of its pixels match the scene anyway);
    held pixels read 1 in the background map; the initial pose's background measurement
    is higher with them held than with the ghost taken as background (by 0.2 of its
    range); an estimate 2.5 m above releases all but 5 % of them.
    """
    cams, frame0, true, ghosted = _ghost_setup(synth)
    truth = read_joints(synth.truth_path).positions
    cfg = dict(model="walking", particles=20, layers=1, threads=1, measurements=("background",))

    def started(backgrounds, ghost, estimated):
        tr = Tracker(
            TrackerConfig(ghost=ghost, **cfg),
            cams,
            truth[0],
            backgrounds,
            estimated=[estimated] * len(cams),
        )
        tr.step(frame0)
        return tr

    held = started(ghosted, "person", True)
    assert all(s > 0.8 for s in held.held_share), held.held_share
    as_is = started(ghosted, "background", True)
    assert as_is.held == [None] * len(cams) and as_is.held_share == [None] * len(cams)
    image = started(ghosted, "person", False)  # an image of the empty scene: taken as it is
    assert image.held == [None] * len(cams)

    state = held.initial_state[None]
    geom = held.model.limb_geometry(state)
    frames_held, frames_as_is = held.frames(frame0), as_is.frames(frame0)
    v_held = held.measure(state, frames_held, geom)["background"][0]
    v_as_is = as_is.measure(state, frames_as_is, geom)["background"][0]
    for ci in range(len(cams)):
        assert v_held[ci].mean() > v_as_is[ci].mean() + 0.2, (ci, v_held[ci], v_as_is[ci])
        f = frames_held[ci]
        x0, y0, x1, y1 = f.box
        assert np.all(f.map("foreground")[held.held[ci][y0 : y1 + 1, x0 : x1 + 1]] == 1.0)
    before = [h.sum() for h in held.held]
    held._release_ghosts(held.initial_state)  # the estimate where it was: all stay held
    assert [h.sum() for h in held.held] == before

    # once the estimate has left them, held pixels are the scene's again
    away = held.initial_state.copy()
    away[held.model.dof_index("z")] += 2.5  # above the head: off the person in every view
    held._release_ghosts(away)
    assert all(h.sum() < 0.05 * s for h, s in zip(held.held, before)), [
        (h.sum(), s) for h, s in zip(held.held, before)
    ]


def test_colour_ghost_is_the_person_coloured_part_that_touches_the_person():
    """By colour: the ghost beside the person is found, a person-coloured thing apart is not.

    A grey scene with a skin-coloured person; the estimated background shows the same
    person 20 px to the right (a ghost) and has a skin-coloured patch of the scene 20 px
    clear of the person's widened silhouette.  Bounds: the ghost's pixels 0.9 found, the
    patch's none, no grey pixel; P(person | colour) over 0.9 for the skin, under 0.1 for
    the grey.
    """
    rng = np.random.default_rng(3)
    grey, skin = np.array([120, 125, 130]), np.array([150, 180, 230])
    scene = np.clip(grey + rng.normal(0, 6, (200, 200, 3)), 0, 255).astype(np.uint8)
    scene[60:140, 42:52] = skin  # part of the scene, in every frame
    person = np.zeros((200, 200), bool)
    person[50:150, 80:120] = True
    wide = np.zeros_like(person)
    wide[40:160, 72:128] = True
    frame = scene.copy()
    frame[person] = skin
    background = scene.copy()
    background[50:150, 100:140] = skin  # the ghost: where the person stood most of the time
    ghost = colour_ghost(frame, background, person, wide)
    assert ghost is not None
    shown = np.zeros_like(person)
    shown[50:150, 100:140] = True
    assert ghost.mask[shown].mean() > 0.9
    assert not ghost.mask[60:140, 42:52].any()  # the scene's own patch, apart from the person
    assert not ghost.mask[~shown].any()
    p = ghost.person(np.array([skin, grey], np.float32) / 255.0)
    assert p[0] > 0.9 and p[1] < 0.1, p


def test_a_ghost_by_colour_reads_the_person_where_they_stand_on_it(synth):
    """ghost: person, on a background holding the person of a later frame.

    The ghosted background is the true one with the rendered person of frame 3 pasted in
    (the temporal median of a person who stood there most of the time).  Bounds: the
    colour ghost covers over 0.6 of that pasted silhouette and under 0.02 of the rest of
    the image; in frame 3, where the person stands on the ghost, the foreground map reads
    over 0.7 on average there with the ghost told by colour, under 0.2 taken as it is,
    and so does the whole frame's foreground mask at pyramid level 2.
    """
    seq = MoboSequence(synth.root, synth.subject, synth.walk, synth.cameras)
    cal = load_calibration(synth.calibration_path)
    cams = [cal.cameras[n] for n in synth.cameras]
    frame0, frame3 = seq.frame(0), seq.frame(3)
    sils, ghosted = [], []
    for ci, name in enumerate(synth.cameras):
        sil = read_image(silhouette_path(synth.root, synth.subject, synth.walk, name, 3), 0) > 0
        g = seq.background(name).copy()
        g[sil] = frame3[ci][sil]
        sils.append(sil)
        ghosted.append(g)
    truth = read_joints(synth.truth_path).positions
    cfg = dict(model="walking", particles=20, layers=1, threads=1, measurements=("background",))
    trackers = {}
    for ghost in ("person", "background"):
        tr = Tracker(
            TrackerConfig(ghost=ghost, **cfg), cams, truth[0], ghosted, estimated=[True] * 3
        )
        tr.step(frame0)
        trackers[ghost] = tr
    by_colour, as_is = trackers["person"], trackers["background"]
    assert as_is.colour_ghosts == [None] * len(cams)
    for ci, (g, sil) in enumerate(zip(by_colour.colour_ghosts, sils)):
        assert g is not None
        assert g.mask[sil].mean() > 0.6, (ci, g.mask[sil].mean())
        assert g.mask[~sil].mean() < 0.02, (ci, g.mask[~sil].mean())
    for tr, low, high in ((by_colour, 0.7, 1.0), (as_is, 0.0, 0.2)):
        for f, sil, g in zip(tr.frames(frame3), sils, by_colour.colour_ghosts):
            ys, xs = np.nonzero(sil)
            f.cover((xs.min(), ys.min(), xs.max(), ys.max()))
            x0, y0, x1, y1 = f.box
            there = (sil & g.mask)[y0 : y1 + 1, x0 : x1 + 1]
            mean = float(f.map("foreground")[there].mean())
            assert low <= mean <= high, (tr.config.ghost, mean)
            # the whole frame's foreground mask (the loss recovery's, the limb search's) too
            m2 = f.foreground_mask(2)
            small = cv2.resize(
                (sil & g.mask).astype(np.uint8), m2.shape[::-1], interpolation=cv2.INTER_AREA
            )
            share = float(m2[small > 0].mean())
            assert low <= share <= high, (tr.config.ghost, share)


@pytest.fixture(scope="module")
def walk10(tmp_path_factory):
    """16 frames of a walk at 10 frames/s: the walker covers about 1.5 m."""
    return synthesize(tmp_path_factory.mktemp("walk10"), frames=16, seed=1, fps=10.0)


def _median_only(synth, root, order):
    """A MoBo sequence of ``synth``'s frames in ``order``, with no background images.

    Its backgrounds are then the temporal median of its own frames.
    """
    import shutil

    from body_tracker.mobo import frame_path

    for cam in synth.cameras:
        for k, src in enumerate(order):
            dst = frame_path(root, synth.subject, synth.walk, cam, k)
            dst.parent.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(frame_path(synth.root, synth.subject, synth.walk, cam, src), dst)
    return root


def _job(synth, root, init=None, ghost="auto"):
    """A one-frame offline ``track`` job of ``root`` (initial pose: the truth's first row)."""
    from body_tracker.offline import TrackJob

    return TrackJob(
        mobo=root,
        subject=synth.subject,
        walk=synth.walk,
        cameras=list(synth.cameras),
        calib=synth.calibration_path,
        init=synth.truth_path if init is None else init,
        out=root / "result.csv",
        config=TrackerConfig(model="walking", particles=20, layers=1, threads=1, ghost=ghost),
        frames=1,
        progress=False,
    )


def _decided(synth, root, ghost="auto"):
    """The ghost setting a one-frame offline ``track`` of ``root`` decided."""
    from body_tracker.offline import track

    return track(_job(synth, root, ghost=ghost)).ghost


def test_ghost_auto_holds_the_person_only_where_the_person_stays(walk10, tmp_path):
    """ghost: auto decides by whether the person stays in place over the sequence.

    The walk itself (the walker leaves the start within half a second) takes its median as
    it is; the same frames shuffled among the first four (the person within 0.3 m of the
    start: a walk on the spot) hold the person.  An image of the empty scene and an explicit
    setting are never overridden, nor an automatic start on the temporal median.
    """
    from body_tracker.initialisation import AUTO
    from body_tracker.offline import _ghost

    walk = _median_only(walk10, tmp_path / "walk", range(16))
    spot = _median_only(walk10, tmp_path / "spot", [0, 1, 2, 3, 2, 1] * 2 + [0, 1, 2, 3])
    assert _decided(walk10, walk) == "background"
    assert _decided(walk10, spot) == "person"
    assert _decided(walk10, walk10.root) == "background"  # bgImage: nothing to decide
    assert _decided(walk10, spot, ghost="background") == "background"
    assert _decided(walk10, walk, ghost="person") == "person"

    seq = MoboSequence(spot, walk10.subject, walk10.walk, walk10.cameras)
    cal = load_calibration(walk10.calibration_path)
    job = _job(walk10, spot, init=AUTO)
    source = {c: "temporal median" for c in walk10.cameras}
    # an automatic start on the median is 13-20 cm off: its silhouette would hold the
    # wrong pixels; on the still-pixel mode (the automatic start's default) it holds them
    assert _ghost(job, cal.select(walk10.cameras), seq, seq.frame(5), source) == "background"
    still = {c: "still-pixel mode" for c in walk10.cameras}
    assert _ghost(job, cal.select(walk10.cameras), seq, seq.frame(5), still) == "person"


def test_the_background_estimate_is_chosen_by_the_start(walk10, tmp_path):
    """``--background-estimate``: auto takes the still-pixel mode for an automatic start only.

    A one-frame track of the walk on the spot with ``stable`` says so per camera and still
    holds the person (the ghost decision reads any estimated background); an unknown
    estimate is refused in one line naming the option.
    """
    from body_tracker.errors import InputError
    from body_tracker.initialisation import AUTO
    from body_tracker.offline import _estimate, track

    spot = _median_only(walk10, tmp_path / "spot", [0, 1, 2, 3, 2, 1] * 2 + [0, 1, 2, 3])
    job = _job(walk10, spot)
    assert _estimate(job) == "median"
    assert _estimate(_job(walk10, spot, init=AUTO)) == "stable"
    job.background_estimate = "stable"
    s = track(job)
    assert all(s.backgrounds[c].startswith("still-pixel mode (") for c in walk10.cameras)
    assert s.ghost == "person"
    job.background_estimate = "mode"
    with pytest.raises(InputError, match="--background-estimate 'mode'"):
        track(job)


def test_a_second_pass_tracks_on_the_medians_masked_at_the_first_ones_estimates(walk10, tmp_path):
    """``track --passes 2`` on the walk on the spot: the result comes from the second pass.

    Its backgrounds are the medians masked at the first pass's estimates (the summary
    says so and the ghost is not held: there is nothing left to hold); more than one pass
    with no temporal median to estimate again, or fewer than one, is refused.
    """
    from body_tracker.errors import InputError
    from body_tracker.offline import REFINED, track

    spot = _median_only(walk10, tmp_path / "spot", [0, 1, 2, 3, 2, 1] * 2 + [0, 1, 2, 3])
    job = _job(walk10, spot)
    job.frames, job.passes = 4, 2
    s = track(job)
    assert s.passes == 2 and s.frames == 4 and s.ghost == "background"
    assert s.backgrounds == {c: REFINED for c in walk10.cameras}
    assert len(read_joints(job.out).frames) == 4
    job.passes = 1
    assert track(job).ghost == "person"  # one pass: the median's ghost held as the person
    for root, passes, said in ((walk10.root, 2, "no camera's background"), (spot, 0, "1")):
        job = _job(walk10, root)
        job.passes = passes
        with pytest.raises(InputError, match=f"--passes {passes}: .*{said}"):
            track(job)


def test_a_pass_masks_the_person_out_of_the_medians_for_the_next(walk10, tmp_path):
    """The medians estimated again at a pass's estimates lose the ghost of the person.

    On the walk on the spot (its median shows the walker), the backgrounds masked at the
    true poses of the tracked frames are closer to the empty scene than the plain median
    where the person ever stood (measured mean absolute difference 3.0-7.6 against
    13.3-25.4 grey levels); a background image of the empty scene is kept as it is.
    """
    from types import SimpleNamespace

    from body_tracker.background import person_masks, posed_states
    from body_tracker.offline import REFINED, _backgrounds, _Pass, _refined_backgrounds

    spot = _median_only(walk10, tmp_path / "spot", [0, 1, 2, 3, 2, 1] * 2 + [0, 1, 2, 3])
    order = [0, 1, 2, 3, 2, 1] * 2 + [0, 1, 2, 3]
    seq = MoboSequence(spot, walk10.subject, walk10.walk, walk10.cameras)
    images, source = _backgrounds(seq)
    truth = read_joints(walk10.truth_path)
    model, states = posed_states("walking", truth.positions[order])
    cams = load_calibration(walk10.calibration_path).select(walk10.cameras)
    tracker = SimpleNamespace(model=model, cameras=cams)
    run = _Pass(
        frames=list(range(len(order))),
        rows=[],
        states=list(states),
        ess=[],
        seconds=0.0,
        checks=[],
    )
    job = _job(walk10, spot)
    refined, said = _refined_backgrounds(job, tracker, seq, run, images, source)
    empty = MoboSequence(walk10.root, walk10.subject, walk10.walk, walk10.cameras)
    for ci, (cam, camera) in enumerate(zip(walk10.cameras, cams)):
        assert said[cam] == REFINED
        where = person_masks(model, states[:4], camera, 1.0, 0.0).any(axis=0)
        scene = empty.background(cam).astype(float)
        before = np.abs(images[ci].astype(float) - scene)[where].mean()
        after = np.abs(refined[ci].astype(float) - scene)[where].mean()
        assert after < 0.6 * before, (cam, before, after)
    kept = {c: "bgImage" for c in walk10.cameras}
    again, said = _refined_backgrounds(job, tracker, seq, run, images, kept)
    assert said == kept and all(a is b for a, b in zip(again, images))


def test_differs_is_the_one_foreground_rule():
    """Some channel differs by more than the threshold of the range (strictly), any dtype."""
    from body_tracker.background import differs

    bg = np.full((2, 3, 3), 100, np.uint8)
    img = bg.copy()
    img[0, 0, 2] = 121  # 21 > 0.08 * 255 = 20.4
    img[0, 1, 0] = 80  # 20 below: not more than the threshold
    img[1, 2, 1] = 0  # 100 below: no wrap-around of uint8
    got = differs(img, bg, 0.08)
    assert got.tolist() == [[True, False, False], [False, False, True]]
    # the pyramids' [0, 1] intensities: the same pixels
    assert (differs(img / 255.0, bg / 255.0, 0.08, full_scale=1.0) == got).all()
