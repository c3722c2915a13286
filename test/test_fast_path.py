# SPDX-License-Identifier: BSD-3-Clause
"""The compiled fast path equals the plain reference (test/reference.py) per limb.

Random particles around a walking pose, three Tsai cameras with radial distortion of
both signs and an OpenCV camera with radial and tangential distortion, legs and arms
that hide each other, particles partly or wholly outside the image, and textured
images, so that every branch of the fast path (occluder culling, map regions, the
orientation bins, nearest-pixel reads) meets a case the reference computes plainly.
"""

from conftest import tsai_camera
import cv2
import numpy as np
import pytest
import reference as ref

from body_tracker import measurements as M
from body_tracker.body import build_model
from body_tracker.camera import OpenCVCamera, look_at
from body_tracker.projection import (
    Sampling,
    area_layout,
    edge_layout,
    fixed_layout,
    place,
    project_limbs,
)
from body_tracker.pyramid import Pyramid

pytestmark = pytest.mark.slow

TOL = 1e-4


def _opencv_camera():
    rot, t = look_at(np.array([0.5, -4.5, 1.4]), np.array([0.0, 0.0, 0.9]))
    k = np.array([[610.0, 0.4, 318.0], [0.0, 605.0, 247.0], [0.0, 0.0, 1.0]])
    return OpenCVCamera(
        "cv", 640, 486, k, [-0.21, 0.08, 0.0012, -0.0009, -0.01], cv2.Rodrigues(rot)[0].ravel(), t
    )


CAMERAS = [
    tsai_camera("side", (0.3, -4.5, 1.0), kappa1=4e-4),
    tsai_camera("oblique", (3.5, -3.0, 1.8), kappa1=-3e-4),
    tsai_camera("front", (4.2, 0.4, 1.3), kappa1=6e-4),
    _opencv_camera(),
]


@pytest.fixture(scope="module")
def scene():
    rng = np.random.default_rng(7)
    model = build_model("walking")
    base = model.neutral_state()
    base[:3] = [0.0, 0.0, 0.95]
    for name, angle in (
        ("right_hip", 0.45),
        ("left_hip", -0.35),
        ("right_knee", 0.6),
        ("left_knee", 0.2),
        ("right_shoulder", -0.4),
        ("left_shoulder", 0.5),
        ("right_elbow", 0.7),
    ):
        base[model.dof_index(name + "_flexion")] = angle
    states = np.repeat(base[None], 9, axis=0)
    states[1:] += rng.normal(0, 1, states[1:].shape) * np.where(model.is_angle, 0.25, 0.06)
    states[-2, :3] = [0.0, -1.6, 0.95]  # partly outside the images of the cameras
    states[-1, :3] = [8.0, 9.0, 0.95]  # far outside some views
    states = model.clip(states)
    texture = cv2.GaussianBlur((rng.random((486, 640, 3)) * 255).astype(np.uint8), (0, 0), 2.0)
    cv2.rectangle(texture, (250, 80), (380, 420), (30, 60, 200), -1)
    bg = cv2.GaussianBlur((rng.random((486, 640, 3)) * 255).astype(np.uint8), (0, 0), 3.0)
    return dict(model=model, states=states, image=texture, background=bg)


# strong Tsai distortion: |k Ru^2| passes 0.05 inside the image, so both of the kernel's ways to
# undistort (Newton's steps, the closed form) meet the reference's closed form
WIDE = [
    tsai_camera("wide+", (0.3, -4.5, 1.0), kappa1=5e-3),
    tsai_camera("wide-", (0.3, -4.5, 1.0), kappa1=-5e-3),
]


@pytest.mark.parametrize("cam", CAMERAS + WIDE, ids=lambda c: c.name)
def test_limb_parameters_follow_the_camera_model(scene, cam):
    geom = scene["model"].limb_geometry(scene["states"])
    if cam in WIDE:  # the scene meets both ways
        p = cam.to_camera(np.concatenate([geom.start, geom.end]).reshape(-1, 3))
        p = p[p[:, 2] > 0]
        w = np.abs(cam.kappa1) * (np.hypot(p[:, 0], p[:, 1]) / p[:, 2] * cam.f) ** 2
        assert (w < 0.05).any() and (w > 0.05).any()
    proj = project_limbs(cam, geom)
    lb = ref.limbs(cam, geom)
    np.testing.assert_allclose(proj.start_px, lb["px"][0], atol=1e-9)
    np.testing.assert_allclose(proj.end_px, lb["px"][2], atol=1e-9)
    whole = np.isfinite(lb["px"]).all(
        axis=(0, 3)
    )  # a limb with a point beyond the lens's fold is unusable
    np.testing.assert_allclose(proj.mid_px[whole], lb["px"][1][whole], atol=1e-9)
    np.testing.assert_allclose(proj.half0, lb["h0"], atol=1e-9)
    np.testing.assert_allclose(proj.half1[whole], lb["h1"][whole], atol=1e-9)
    np.testing.assert_allclose(proj.view_cosine, lb["view"], atol=1e-9)


@pytest.mark.parametrize("occlusion", [True, False])
@pytest.mark.parametrize("cam", CAMERAS, ids=lambda c: c.name)
def test_positions_and_visibility_equal_the_reference(scene, cam, occlusion):
    geom = scene["model"].limb_geometry(scene["states"])
    proj = project_limbs(cam, geom)
    lb = ref.limbs(cam, geom)
    hidden = 0
    for layout in (edge_layout(proj, Sampling()), area_layout(proj, Sampling())):
        samples = place(proj, layout, occlusion=occlusion)
        for n in range(len(scene["states"])):
            x, y, depth = ref.positions(lb, n, layout)
            ok = ref.visible(lb, n, layout, x, y, depth, cam.width, cam.height, occlusion)
            fin = np.isfinite(x)
            np.testing.assert_allclose(samples.x[n][fin], x[fin], atol=1e-7)
            np.testing.assert_allclose(samples.y[n][fin], y[fin], atol=1e-7)
            np.testing.assert_array_equal(samples.valid[n], ok)
            inside = (x >= 1) & (x <= cam.width - 2) & (y >= 1) & (y <= cam.height - 2)
            hidden += int((inside & ~ok).sum())
    if occlusion:
        assert hidden > 50  # the scene does exercise occlusion
    else:
        assert hidden == 0


def _equal_to_the_reference(frame, cam, geom, proj, names, template=None, gain=False):
    """Assert the fast path's measurements of ``frame`` equal the reference's; return them."""
    fast = M.measure(frame, proj, names, Sampling(), True, template)
    slow = ref.measure(
        cam,
        geom,
        frame.pyramid,
        frame.background,
        names,
        edge_layout(proj, Sampling()),
        area_layout(proj, Sampling()),
        0.12,
        template,
        exposure=frame.exposure if gain else None,
    )
    for name in names:
        np.testing.assert_array_equal(fast[name][1], slow[name][1], err_msg=name)
        np.testing.assert_allclose(fast[name][0], slow[name][0], atol=TOL, err_msg=name)
    return fast


@pytest.mark.parametrize("exposure", M.EXPOSURES)
@pytest.mark.parametrize("cam", CAMERAS, ids=lambda c: c.name)
def test_measurements_equal_the_reference(scene, cam, exposure):
    model, states = scene["model"], scene["states"]
    image = scene["image"]
    if (
        exposure == "gain"
    ):  # a darker, bluer frame than the background's: gains and contrasts differ from 1
        image = np.clip(image * np.array([1.3, 0.8, 0.6]), 0, 255).astype(np.uint8)
    pyr, bg = Pyramid(image), Pyramid(scene["background"])
    geom = model.limb_geometry(states)
    proj = project_limbs(cam, geom)
    start = project_limbs(cam, model.limb_geometry(states[:1]))
    template = M.Template.capture(M.CameraFrame(Pyramid(scene["image"])), start)
    frame = M.CameraFrame(pyr, bg, 0.12, exposure)
    if exposure == "gain":
        assert np.ptp(frame.exposure.gain) > 0.2 and np.ptp(frame.exposure.contrast) > 0.2
    names = ("edge", "ridge", "background", "template")
    fast = _equal_to_the_reference(frame, cam, geom, proj, names, template, exposure == "gain")
    assert (
        fast["edge"][1][:-1].any() and not fast["edge"][1].all()
    )  # seen and unseen limbs both occur


@pytest.mark.parametrize("cam", CAMERAS[::3], ids=lambda c: c.name)
def test_background_alone_equals_the_reference(scene, cam):
    """Edge + background alone runs the interior loop compiled without ridge and template."""
    model, states = scene["model"], scene["states"]
    pyr, bg = Pyramid(scene["image"]), Pyramid(scene["background"])
    geom = model.limb_geometry(states)
    proj = project_limbs(cam, geom)
    frame = M.CameraFrame(pyr, bg, 0.12)
    fast = _equal_to_the_reference(frame, cam, geom, proj, ("edge", "background"))
    assert fast["background"][0].max() > 0.5  # the foreground is read


def test_template_capture_reads_the_first_frame(scene):
    cam, model = CAMERAS[0], scene["model"]
    pyr = Pyramid(scene["image"])
    proj = project_limbs(cam, model.limb_geometry(scene["states"][:1]))
    tpl = M.Template.capture(M.CameraFrame(pyr), proj)
    lay = fixed_layout(len(model.limbs), 24, 8)
    x, y, _ = ref.positions(ref.limbs(cam, proj.geometry), 0, lay)
    expected = ref.colours(pyr, np.floor(x + 0.5), np.floor(y + 0.5))
    np.testing.assert_allclose(tpl.values.reshape(-1, expected.shape[1]), expected, atol=1e-5)


def test_coverage_equals_the_reference(scene):
    cam, model = CAMERAS[1], scene["model"]
    frame = M.CameraFrame(Pyramid(scene["image"]), Pyramid(scene["background"]), 0.12)
    geom = model.limb_geometry(scene["states"])
    proj = project_limbs(cam, geom)
    fast = M.measure(frame, proj, ["coverage"])["coverage"][0][:, 0]
    np.testing.assert_allclose(
        fast, ref.coverage(cam, geom, frame.foreground_points()), atol=1e-12
    )
    assert 0 < fast.max() < 1


def test_maps_grow_with_the_particles_and_keep_their_values(scene):
    """A later layer's particles beyond the region rebuild the maps over the union."""
    cam, model = CAMERAS[0], scene["model"]
    frame = M.CameraFrame(Pyramid(scene["image"]), Pyramid(scene["background"]), 0.12)
    near = project_limbs(cam, model.limb_geometry(scene["states"][:3]))
    far = project_limbs(cam, model.limb_geometry(scene["states"][-2:]))
    first = M.measure(frame, near, ["edge", "background"])
    box = frame.box
    M.measure(frame, far, ["edge"])
    assert frame.box != box and all(min(a, b) == a for a, b in zip(frame.box[:2], box[:2]))
    again = M.measure(frame, near, ["edge", "background"])
    for name in first:
        np.testing.assert_allclose(again[name][0], first[name][0], atol=1e-6)


def test_maps_built_in_threads_give_the_same_estimates(scene):
    """With two threads the maps (one task per map, all cameras together) give the same numbers."""
    from body_tracker.tracker import Tracker, TrackerConfig

    model = scene["model"]
    joints = model.joint_positions(scene["states"][:1])[0]
    images = [scene["image"]] * len(CAMERAS)
    backgrounds = [scene["background"]] * len(CAMERAS)
    runs = []
    for threads in (1, 2):
        cfg = TrackerConfig(
            model="walking",
            particles=60,
            layers=2,
            seed=4,
            threads=threads,
            measurements=("edge", "ridge", "background", "template", "coverage"),
        )
        tracker = Tracker(cfg, CAMERAS, joints, backgrounds)
        if threads > 1 and tracker._pool is None:
            pytest.skip("numba has one thread here: no map threads to compare")
        runs.append([tracker.step(images).state for _ in range(3)])
    np.testing.assert_array_equal(np.array(runs[0]), np.array(runs[1]))


def test_each_frame_estimates_its_gain_and_contrast_once(scene, monkeypatch):
    """The map tasks of one frame share its exposure: one estimate per camera and frame."""
    from body_tracker.tracker import Tracker, TrackerConfig

    calls = {"gain": 0, "contrast": 0}
    for what in calls:
        real = getattr(M, f"estimate_{what}")

        def counted(*args, _real=real, _what=what, **kwargs):
            calls[_what] += 1
            return _real(*args, **kwargs)

        monkeypatch.setattr(M, f"estimate_{what}", counted)
    joints = scene["model"].joint_positions(scene["states"][:1])[0]
    cfg = TrackerConfig(
        model="walking",
        particles=40,
        layers=2,
        seed=1,
        threads=2,
        measurements=("edge", "ridge", "background", "template", "coverage"),
    )
    tracker = Tracker(cfg, CAMERAS, joints, [scene["background"]] * len(CAMERAS))
    frames = 3
    for _ in range(frames):
        tracker.step([scene["image"]] * len(CAMERAS))
    # every frame's background maps need the gain (the first frame's too: its template and
    # the loss watch's support); the edge and ridge maps, which need the contrast, are first
    # read on the second frame; the filter's layers and the loss watch share each estimate
    cams = len(CAMERAS)
    assert calls == {"gain": frames * cams, "contrast": (frames - 1) * cams}


@pytest.mark.parametrize("name", ["walking", "lower_body", "full", "single_limb"])
def test_forward_kinematics_equal_the_reference(name):
    model = build_model(name)
    rng = np.random.default_rng(3)
    states = model.neutral_state()[None] + rng.normal(0, 1, (50, model.dim)) * np.where(
        model.is_angle, 0.8, 0.3
    )
    rot, pos = model.forward(states)
    ref_rot, ref_pos = ref.forward(model, states)
    np.testing.assert_allclose(rot, ref_rot, atol=1e-12)
    np.testing.assert_allclose(pos, ref_pos, atol=1e-12)


@pytest.mark.parametrize("whole", [False, True])
@pytest.mark.parametrize("name", ["walking", "lower_body", "full", "single_limb"])
def test_limb_geometry_equals_the_reference(name, whole):
    model = build_model(name)
    rng = np.random.default_rng(4)
    states = model.neutral_state()[None] + rng.normal(0, 1, (40, model.dim)) * np.where(
        model.is_angle, 0.8, 0.3
    )
    geom = model.limb_geometry(states, whole=whole)
    for got, want in zip(
        (geom.start, geom.end, geom.cross1, geom.cross2),
        ref.limb_geometry(model, states, whole),
    ):
        assert got.flags.c_contiguous
        np.testing.assert_allclose(got, want, atol=1e-12)


def test_the_schema_and_command_line_import_without_numba_or_the_optimiser():
    """The schema, the command line and the light nodes' modules start without them.

    numba is imported when a loop is first called, scipy.optimize by the fit that needs it.
    """
    import subprocess
    import sys

    code = (
        "import sys, body_tracker.settings, body_tracker.cli, body_tracker.measurements\n"
        "heavy = [m for m in ('numba', 'scipy.optimize') if m in sys.modules]\n"
        "assert not heavy, heavy\n"
        "from body_tracker import kernels\n"
        "kernels.set_threads(1)\n"
        "assert 'numba' in sys.modules\n"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
