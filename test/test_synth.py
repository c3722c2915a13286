# SPDX-License-Identifier: BSD-3-Clause
"""Tests of the synthetic MoBo generator (body_tracker/synth/).

One short sequence is rendered once per module; the motion and parameter-range
tests use :func:`plan_sequence`, which draws everything without rendering.
"""

from pathlib import Path
import re

import cv2
import numpy as np
import pytest

from body_tracker import synth
from body_tracker.body import JOINT_NAMES, build_model
from body_tracker.calibration import load_calibration
from body_tracker.camera import TsaiCamera
from body_tracker.joints import read_joints
from body_tracker.mobo import MoboSequence

FRAMES = 6
BACKGROUNDS = 3
SEED = 3
CAMERAS = ["vr03_7", "vr05_7", "vr07_7"]


@pytest.fixture(scope="module")
def seq(tmp_path_factory):
    return synth.synthesize(
        tmp_path_factory.mktemp("synth") / "out", frames=FRAMES, seed=SEED, backgrounds=BACKGROUNDS
    )


def silhouette(seq, cam, k):
    m = cv2.imread(
        str(seq.root / f"moboBgSub/04002/slowWalk/{cam}/sil1{k:04d}.pbm"), cv2.IMREAD_GRAYSCALE
    )
    return m > 127


def frame(seq, cam, k):
    return cv2.imread(str(seq.root / f"moboJpg/04002/slowWalk/{cam}/im22_{k:08d}.jpg")).astype(
        float
    )


def backgrounds(seq, cam):
    folder = seq.root / f"moboJpg/04002/bgImage/{cam}"
    return [cv2.imread(str(p)).astype(float) for p in sorted(folder.iterdir())]


def background(seq, cam):
    return np.median(backgrounds(seq, cam), axis=0)


def all_files(root: Path):
    return sorted(p.relative_to(root).as_posix() for p in root.rglob("*") if p.is_file())


# -- layout -----------------------------------------------------------------------------


@pytest.mark.slow
def test_layout_is_exactly_the_mobo_format(seq):
    expected = ["calibration.yaml", "ground_truth.csv"]
    for cam in CAMERAS:
        expected += [f"moboJpg/04002/slowWalk/{cam}/im22_{k:08d}.jpg" for k in range(FRAMES)]
        expected += [
            f"moboJpg/04002/bgImage/{cam}/backgroundImage22_{k:08d}.jpg"
            for k in range(BACKGROUNDS)
        ]
        expected += [f"moboBgSub/04002/slowWalk/{cam}/sil1{k:04d}.pbm" for k in range(FRAMES)]
    assert all_files(seq.root) == sorted(expected)
    assert seq.cameras == CAMERAS and seq.frames == FRAMES
    assert seq.calibration_path == seq.root / "calibration.yaml"
    assert seq.truth_path == seq.root / "ground_truth.csv"


def test_images_are_640x486_colour_and_pbm_binary(seq):
    for path in seq.root.rglob("*.jpg"):
        img = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
        assert img.shape == (486, 640, 3)
        assert path.read_bytes()[:2] == b"\xff\xd8"
    for path in seq.root.rglob("*.pbm"):
        data = path.read_bytes()
        assert re.match(rb"P4\n640 486\n", data)
        assert len(data) == len(b"P4\n640 486\n") + 486 * 640 // 8
        m = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
        assert m.shape == (486, 640) and set(np.unique(m)) <= {0, 255}
        assert 0.01 < (m == 255).mean() < 0.3  # white = person, a minority of the image


def test_mobo_reader_accepts_the_sequence(seq):
    mobo = MoboSequence(seq.root, "04002", "slowWalk", CAMERAS)
    assert len(mobo) == FRAMES
    assert [im.shape for im in mobo.frame(0)] == [(486, 640, 3)] * 3
    for cam in CAMERAS:
        assert len(mobo.background_files(cam)) == BACKGROUNDS
        assert len(mobo.silhouette_files(cam)) == FRAMES


def test_calibration_round_trips_as_tsai(seq):
    calib = load_calibration(seq.calibration_path)
    assert calib.world_frame == "world" and list(calib.cameras) == CAMERAS
    assert "tsai:" in seq.calibration_path.read_text()
    pts = seq.joints.reshape(-1, 3)
    for name, cam in calib.cameras.items():
        assert isinstance(cam, TsaiCamera) and cam.kappa1 != 0.0
        assert 6.0 <= cam.f <= 12.0 and abs(cam.sx - 1) < 0.01
        assert abs(cam.cx - 320) <= 10 and abs(cam.cy - 243) <= 10
        np.testing.assert_allclose(
            cam.project(pts), seq.calibration.cameras[name].project(pts), atol=1e-9
        )


def test_ground_truth_matches_the_rendered_states(seq):
    truth = read_joints(seq.truth_path)
    assert list(truth.frames) == list(range(FRAMES))
    assert np.isfinite(truth.positions).all() and truth.positions.shape == (FRAMES, 15, 3)
    model = build_model("full", seq.shape, spine=False)
    np.testing.assert_allclose(truth.positions, model.joint_positions(seq.states), atol=2e-6)
    np.testing.assert_allclose(truth.positions, seq.joints, atol=2e-6)


# -- the images agree with the cameras ---------------------------------------------------


def test_projected_joints_and_limb_axes_fall_on_the_person(seq):
    calib = load_calibration(seq.calibration_path)
    inner = [
        JOINT_NAMES.index(n) for n in JOINT_NAMES if n != "head"
    ]  # head = crown apex, on the outline
    geom = build_model("full", seq.shape, spine=False).limb_geometry(seq.states)
    for cam in calib.cameras.values():
        for k in range(FRAMES):
            mask = silhouette(seq, cam.name, k)
            for pts in (
                seq.joints[k, inner],
                0.5 * (geom.start[k] + geom.end[k]),
                0.75 * geom.start[k] + 0.25 * geom.end[k],
            ):
                uv = np.rint(cam.project(pts)).astype(int)
                assert mask[uv[:, 1], uv[:, 0]].sum() >= len(pts) - 1, (cam.name, k)


def test_silhouette_outline_is_where_the_exact_projection_puts_the_surface(seq):
    plan = synth.plan_sequence(frames=FRAMES, seed=SEED)
    np.testing.assert_array_equal(plan.states, seq.states)
    centres, axes = plan.feet
    for k in (0, FRAMES - 1):
        surf = synth._person_surface(
            plan.person, plan.states[k : k + 1], centres[k : k + 1], axes[k : k + 1]
        )
        for cam in plan.calibration.cameras.values():
            rows, cols = np.nonzero(silhouette(seq, cam.name, k))
            uv = cam.project(surf.verts[0])
            box = np.array([cols.min(), rows.min(), cols.max(), rows.max()])
            exact = np.array([*uv.min(axis=0), *uv.max(axis=0)])
            assert np.abs(exact - box).max() < 1.6, (cam.name, k, exact - box)


def test_distortion_is_applied_exactly():
    """A dot on the pinhole canvas lands where cam.project puts its 3D point.

    Even in the corners.
    """
    plan = synth.plan_sequence(frames=2, seed=SEED)
    cam = plan.calibration.cameras["vr03_7"]
    view = synth._View(cam, plan.scene, plan.person.light, np.random.default_rng(0))
    for u, v in ((15, 15), (620, 20), (25, 470), (630, 476), (320, 243)):
        x, y = cam.pixels_to_normalized(u, v)
        canvas = np.rint(
            [view.fx * x + view.cx - view.ox, view.fy * y + view.cy - view.oy]
        ).astype(int)
        ray = np.array(
            [
                (canvas[0] + view.ox - view.cx) / view.fx,
                (canvas[1] + view.oy - view.cy) / view.fy,
                1.0,
            ]
        )
        point = cam.center + 3.0 * ray @ cam.rotation
        dot = np.zeros((view.h1, view.w1), np.float32)
        dot[canvas[1], canvas[0]] = 1.0
        image = view._distort(dot)
        rows, cols = np.mgrid[0 : image.shape[0], 0 : image.shape[1]]
        centroid = np.array([(image * cols).sum(), (image * rows).sum()]) / image.sum()
        exact = cam.project(point)
        assert np.abs(centroid - exact).max() < 0.25, (u, v, centroid, exact)
        if (u, v) != (320, 243):
            assert (
                np.abs(cam.project(point, detail="linear") - exact).max() > 2.0
            )  # distortion matters here


def test_countertop_shows_its_dark_top_and_light_front(seq):
    """The countertop's long high-contrast edges are where the cameras say they are."""
    c = seq.countertop  # corner index 4 ix + 2 iy + iz
    grid = np.linspace(0.08, 0.92, 9)
    top = (
        c[1] + grid[:, None, None] * (c[5] - c[1]) + grid[None, :, None] * (c[3] - c[1])
    ).reshape(-1, 3)
    # side faces as (bottom edge start, bottom edge end, outward normal)
    sides = [
        (c[0], c[2], c[0] - c[4]),
        (c[4], c[6], c[4] - c[0]),
        (c[0], c[4], c[0] - c[2]),
        (c[2], c[6], c[2] - c[0]),
    ]
    checked = 0
    for cam in seq.calibration.cameras.values():
        if cam.center[2] < 1.4:  # the top is seen too obliquely from low cameras
            continue
        img = cv2.cvtColor(background(seq, cam.name).astype(np.uint8), cv2.COLOR_BGR2GRAY).astype(
            float
        )
        # visible sides between the dark kick plate (below 0.1 m) and the drawer line (0.72 m)
        front = np.array(
            [
                a + f * (b - a) + [0.0, 0.0, z]
                for a, b, n in sides
                if n @ (cam.center - (a + b) / 2) > 0
                for f in grid
                for z in (0.25, 0.4, 0.55)
            ]
        )
        uv_top, uv_front = cam.project(top), cam.project(front)
        in_top, in_front = cam.in_image(uv_top, -5), cam.in_image(uv_front, -5)
        if in_top.sum() < 20 or in_front.sum() < 10:
            continue
        dark = img[np.rint(uv_top[in_top, 1]).astype(int), np.rint(uv_top[in_top, 0]).astype(int)]
        light = img[
            np.rint(uv_front[in_front, 1]).astype(int), np.rint(uv_front[in_front, 0]).astype(int)
        ]
        dark, light = np.median(dark), np.median(light)
        assert dark < 80 and light > max(2.5 * dark, dark + 40), cam.name
        checked += 1
    assert checked >= 1


def test_person_is_inside_every_image_and_sized_like_mobo(seq):
    for cam in CAMERAS:
        for k in range(FRAMES):
            mask = silhouette(seq, cam, k)
            assert not (
                mask[:8].any() or mask[-8:].any() or mask[:, :8].any() or mask[:, -8:].any()
            )
            rows = np.nonzero(mask.any(axis=1))[0]
            assert 190 <= rows[-1] - rows[0] + 1 <= 370
    assert all(190 <= h <= 370 for h in seq.person_height_px.values())


def test_backgrounds_are_the_empty_scene(seq):
    for cam in CAMERAS:
        bg = background(seq, cam)
        singles = backgrounds(seq, cam)
        noise = np.std(singles[0] - singles[1])
        assert 1.5 < noise < 8.0  # fresh sensor noise in each background render
        for k in (0, FRAMES - 1):
            img, mask = frame(seq, cam, k), silhouette(seq, cam, k)
            near = cv2.dilate(mask.astype(np.uint8), np.ones((25, 25), np.uint8)) > 0
            diff = np.abs(img - bg).mean(axis=2)
            assert (
                diff[~near].mean() < 5.0
            )  # same scene (only noise and the person's soft shadow differ)
            assert diff[mask].mean() > 15.0  # the person is in the frame, not in the background


def test_frames_are_textured_and_shaded(seq):
    for cam in CAMERAS:
        img = frame(seq, cam, 0)
        mask = silhouette(seq, cam, 0)
        grey = cv2.cvtColor(img.astype(np.uint8), cv2.COLOR_BGR2GRAY).astype(float)
        inner = cv2.erode(mask.astype(np.uint8), np.ones((5, 5), np.uint8)) > 0
        assert grey[inner].std() > 12  # clothing texture and shading, not a flat blob
        edges = cv2.Canny(cv2.GaussianBlur(grey.astype(np.uint8), (5, 5), 1.0), 40, 100) > 0
        assert edges[~mask].mean() > 0.01  # a cluttered background


# -- determinism -------------------------------------------------------------------------


@pytest.mark.slow
def test_same_seed_gives_identical_files_and_other_seeds_differ(seq, tmp_path):
    again = synth.synthesize(tmp_path / "again", frames=FRAMES, seed=SEED, backgrounds=BACKGROUNDS)
    files = all_files(seq.root)
    assert all_files(again.root) == files
    for name in files:
        assert (seq.root / name).read_bytes() == (again.root / name).read_bytes(), name
    other = synth.synthesize(
        tmp_path / "other", frames=2, seed=SEED + 1, backgrounds=1, silhouettes=False
    )
    assert not any(p.suffix == ".pbm" for p in other.root.rglob("*"))
    for name in (
        "calibration.yaml",
        "moboJpg/04002/slowWalk/vr03_7/im22_00000000.jpg",
        "moboJpg/04002/bgImage/vr05_7/backgroundImage22_00000000.jpg",
    ):
        assert (seq.root / name).read_bytes() != (other.root / name).read_bytes()
    assert other.stature != seq.stature


# -- the motion and the drawn parameters (no rendering) ----------------------------------


@pytest.mark.parametrize("seed", [1, 2, 7])
def test_walking_motion_is_real(seed):
    plan = synth.plan_sequence(frames=60, seed=seed)
    j = plan.joints
    pelvis = j[:, JOINT_NAMES.index("pelvis")]
    ankles = j[:, [JOINT_NAMES.index("right_ankle"), JOINT_NAMES.index("left_ankle")]]
    travel = pelvis[-1, :2] - pelvis[0, :2]
    heading = travel / np.linalg.norm(travel)
    # pelvis progresses along the path at the drawn speed
    assert 0.9 <= plan.speed <= 1.4
    path_length = np.sum(np.linalg.norm(np.diff(pelvis[:, :2], axis=0), axis=1))
    assert abs(path_length / (59 / 30.0) - plan.speed) < 0.05 * plan.speed
    # the feet alternate: which ankle leads changes at least twice in two seconds
    lead = np.sign((ankles[:, 0, :2] - ankles[:, 1, :2]) @ heading)
    assert np.count_nonzero(np.diff(lead)) >= 2
    # feet on, never through, the floor
    centres, axes = plan.feet
    semi = synth._FOOT_SEMI * plan.shape.stature
    sole = centres[..., 2] - np.sqrt(np.sum((axes[:, :, 2, :] * semi) ** 2, axis=-1))
    assert sole.min() > -1e-6 and np.mean(sole.min(axis=1) < 1e-4) > 0.9
    assert 0.04 <= ankles[..., 2].min() <= 0.08
    # pelvis bobs a few centimetres; joint angles in the ranges of real walking
    assert 0.015 <= np.ptp(pelvis[:, 2]) <= 0.05

    def deg(name):
        return np.degrees(plan.states[:, plan.model.dof_index(name)])

    for side in ("right", "left"):
        hip, knee = deg(f"{side}_hip_flexion"), deg(f"{side}_knee_flexion")
        assert np.ptp(hip) > 30 and -40 < hip.min() and hip.max() < 50
        assert knee.min() < 15 and 45 < knee.max() < 75
        elbow = deg(f"{side}_elbow_flexion")
        assert 5 < elbow.min() and elbow.max() < 40
        assert (
            abs(deg(f"{side}_hip_abduction")).max() < 10
            and abs(deg(f"{side}_hip_rotation")).max() < 6
        )
        # arms swing against the legs
        assert np.corrcoef(deg(f"{side}_shoulder_flexion"), hip)[0, 1] < -0.5


def test_seeds_vary_person_path_and_cameras():
    plans = [synth.plan_sequence(frames=30, seed=s) for s in range(1, 7)]
    statures = [p.shape.stature for p in plans]
    assert all(1.55 <= h <= 1.95 for h in statures) and np.ptp(statures) > 0.1
    assert len({round(p.speed, 3) for p in plans}) == len(plans)
    assert len({round(p.cadence, 1) for p in plans}) == len(plans)
    headings = [np.arctan2(*np.diff(p.states[[0, -1], :2], axis=0)[0][::-1]) for p in plans]
    assert np.ptp(np.unwrap(headings)) > 0.5
    kappas = []
    for p in plans:
        walk = p.states[:, :2].mean(axis=0)
        for cam in p.calibration.cameras.values():
            kappas.append(cam.kappa1)
            assert 6.0 <= cam.f <= 12.0
            assert 0.8 <= cam.center[2] <= 2.5
            assert 4.0 <= np.linalg.norm(cam.center[:2] - walk) <= 7.0
            corner_px = np.hypot(320, 243)  # Ru - Rd = Rd kappa1 Rd^2 at the corner, in pixels
            assert 2.5 <= corner_px * abs(cam.kappa1) * (corner_px * synth.PIXEL_MM) ** 2 <= 16.0
    assert min(kappas) < 0 < max(kappas)


@pytest.mark.slow
def test_long_sequences_stay_in_view():
    plan = synth.plan_sequence(frames=300, seed=4)
    assert synth._fits(
        list(plan.calibration.cameras.values()), plan.person, plan.states, plan.feet, 640, 486
    )
    pelvis = plan.states[:, :2]
    assert np.linalg.norm(pelvis - pelvis.mean(axis=0), axis=1).max() < 2.0
