# SPDX-License-Identifier: BSD-3-Clause
"""The thesis's Figure 2.3 experiment as a test.

The thesis's Figure 2.3 experiment as a test: sweep a limb across the image; each
measurement must peak where the limb really is.  Plus occlusion and the helpers.
"""

from conftest import tsai_camera
import cv2
import numpy as np
import pytest

from body_tracker import measurements as M
from body_tracker.body import BodyShape, build_model
from body_tracker.overlay import _polygons
from body_tracker.projection import Sampling, area_layout, place, project_limbs
from body_tracker.pyramid import Pyramid


@pytest.fixture(scope="module")
def scene():
    rng = np.random.default_rng(3)
    cam = tsai_camera(center=(0.0, -4.0, 0.6), target=(0.0, 0.0, 0.5), kappa1=4e-4)
    model = build_model("single_limb", BodyShape.from_stature(1.8))
    truth = model.neutral_state()
    truth[:3] = [0.05, 0.0, 0.75]
    truth[model.dof_index("pitch")] = 0.2
    bg = cv2.GaussianBlur((rng.random((486, 640, 3)) * 255).astype(np.uint8), (0, 0), 3)
    cv2.line(bg, (0, 350), (640, 330), (255, 255, 255), 5)  # a countertop-like edge
    cv2.rectangle(bg, (400, 100), (470, 420), (40, 40, 40), -1)  # a limb-like dark bar
    img = bg.copy()
    quad = _polygons(model, cam, truth[None])[0, 0]
    # a shaded, textured limb: darker towards its silhouette, stripes along it
    mask = np.zeros(img.shape[:2], np.uint8)
    cv2.fillConvexPoly(mask, np.round(quad).astype(np.int32), 255, cv2.LINE_AA)
    dist = cv2.distanceTransform((mask > 127).astype(np.uint8), cv2.DIST_L2, 5)
    shade = np.clip(dist / max(dist.max(), 1), 0.35, 1.0)[..., None]
    stripes = (0.85 + 0.15 * np.sin(np.arange(486) / 3.0))[:, None, None]
    limb = np.array([60, 90, 210], np.float32) * shade * stripes
    a = (mask / 255.0)[..., None]
    img = (img * (1 - a) + limb * a).astype(np.uint8)
    img = np.clip(img + rng.normal(0, 3, img.shape), 0, 255).astype(np.uint8)
    offsets = np.linspace(-0.25, 0.25, 101)  # metres sideways, ~50 px each way
    states = np.repeat(truth[None], offsets.size, axis=0)
    states[:, 0] += offsets
    return dict(cam=cam, model=model, truth=truth, img=img, bg=bg, states=states, offsets=offsets)


def _sweep(scene, name):
    cam, model = scene["cam"], scene["model"]
    proj = project_limbs(cam, model.limb_geometry(scene["states"]))
    frame = M.CameraFrame(Pyramid(scene["img"]), Pyramid(scene["bg"]), 0.1)
    t0 = M.Template.capture(
        M.CameraFrame(Pyramid(scene["img"])),
        project_limbs(cam, model.limb_geometry(scene["truth"][None])),
    )
    return M.measure(frame, proj, [name], Sampling(), template=t0)[name][0][:, 0]


@pytest.mark.parametrize("name", M.MEASUREMENTS)
def test_measurement_peaks_at_the_true_limb(scene, name):
    v = _sweep(scene, name)
    centre = np.argmin(np.abs(scene["offsets"]))
    assert np.all((v >= 0) & (v <= 1))
    # the true position attains the maximum (background subtraction has a plateau; coverage
    # counts foreground found on a 4-pixel grid)
    assert v[centre] >= v.max() - (0.05 if name == "coverage" else 0.02)
    far = np.abs(scene["offsets"]) > 0.15
    assert v[centre] > np.percentile(v[far], 90) + 0.02
    if name not in (
        "background",
        "coverage",
    ):  # the others must have a sharp peak: best within 1.5 cm
        assert abs(scene["offsets"][np.argmax(v)]) <= 0.015


def test_edge_finds_the_half_detections(scene):
    """Figure 2.3's false peaks: one silhouette line on the other edge of the limb."""
    v = _sweep(scene, "edge")
    off = scene["offsets"]
    width_m = 2 * 0.032 * 1.8 * 0.85  # roughly the calf's mean diameter
    side = np.abs(np.abs(off) - width_m) < 0.02
    between = (np.abs(off) > 0.3 * width_m) & (np.abs(off) < 0.7 * width_m)
    assert v[side].max() > v[between].min()


def test_ridge_level_from_limb_width():
    w = np.array([2.0, 6.0, 10.0, 40.0])
    s = np.maximum(0, -24 + 4.45 * w)
    expected = np.clip(np.round(np.log(3 * s + 1) / np.log(4)), 0, 3)
    np.testing.assert_array_equal(M.ridge_levels(w, 4), expected)
    assert M.ridge_levels(np.array([5.0]), 4)[0] == 0  # s = 0 -> level 0


def test_far_leg_hides_behind_the_near_one():
    model = build_model("walking")
    cam = tsai_camera(center=(0.0, -5.0, 0.9), target=(0.0, 0.0, 0.9), kappa1=0.0)
    proj = project_limbs(cam, model.limb_geometry(model.neutral_state()[None]))
    samples = place(proj, area_layout(proj, Sampling()))
    frac = {
        name: samples.valid[0][samples.layout.limb == i].mean()
        for i, name in enumerate(model.limb_names)
    }
    # the right leg is nearer (camera at -y); the hanging right hand covers the top of its thigh
    assert frac["right_calf"] > 0.95 and frac["right_thigh"] > 0.8
    assert frac["left_thigh"] < 0.2 and frac["left_calf"] < 0.2
    _, visible = M.measure(
        M.CameraFrame(Pyramid(np.zeros((486, 640, 3), np.uint8))), proj, ["edge"]
    )["edge"]
    assert not visible[0, model.limb_names.index("left_upper_arm")]  # wholly behind the torso
    assert visible[0, model.limb_names.index("right_upper_arm")]
    off = place(proj, area_layout(proj, Sampling()), occlusion=False)
    assert off.valid.all()


def test_coverage_counts_the_foreground_inside_the_limbs():
    from body_tracker import kernels

    # one particle, two horizontal limbs of half-width 5 px; a second particle misses the lower one
    start = np.array([[[10.0, 20.0], [10.0, 60.0]], [[10.0, 20.0], [10.0, 200.0]]])
    end = start + np.array([100.0, 0.0])
    params = np.zeros((2, 2, kernels.N_PARAMS))
    params[..., [kernels.P0X, kernels.P0Y]] = start
    params[..., [kernels.C1X, kernels.C1Y]] = end - start  # straight axes
    params[..., [kernels.P2X, kernels.P2Y]] = end
    params[..., kernels.H0] = 5.0
    pts = np.array(
        [[50.0, 20.0], [50.0, 24.0], [50.0, 60.0], [50.0, 63.0], [300.0, 20.0]], np.float32
    )
    v = kernels.coverage(
        params, np.ascontiguousarray(pts[:, 0]), np.ascontiguousarray(pts[:, 1]), 1.0
    )
    np.testing.assert_allclose(v, [4 / 5, 2 / 5])


def _halved(img):
    """An image with even values and the same image at exactly half its brightness."""
    even = (img & 0xFE).astype(np.uint8)
    return even, even // 2


@pytest.mark.parametrize("name", ["background", "coverage", "edge", "ridge", "template"])
def test_gain_exposure_is_invariant_to_half_brightness(scene, name):
    """Exposure compensation undoes a brightness change.

    exposure="gain": a frame at half brightness (the background unchanged) gives the same
    values as the frame itself; the thesis's measurements change.
    """
    cam, model = scene["cam"], scene["model"]
    full, half = _halved(scene["img"])
    bg = Pyramid(scene["bg"])
    proj = project_limbs(cam, model.limb_geometry(scene["states"]))
    start = project_limbs(cam, model.limb_geometry(scene["truth"][None]))
    values = {}
    for mode in M.EXPOSURES:
        for key, img in (("full", full), ("half", half)):
            frame = M.CameraFrame(Pyramid(img), bg, 0.1, mode)
            # the template is taken from the full-brightness first frame, as a tracker would
            t0 = M.Template.capture(M.CameraFrame(Pyramid(full), bg, 0.1, mode), start)
            values[mode, key] = M.measure(frame, proj, [name], Sampling(), template=t0)[name][0]
    np.testing.assert_allclose(values["gain", "half"], values["gain", "full"], atol=1e-5)
    assert np.abs(values["thesis", "half"] - values["thesis", "full"]).max() > 0.02
    frame = M.CameraFrame(Pyramid(half), bg, 0.1, "gain")
    np.testing.assert_allclose(
        frame.exposure.gain,
        0.5 * M.CameraFrame(Pyramid(full), bg, 0.1, "gain").exposure.gain,
        rtol=1e-6,
    )


def test_exposure_finds_per_channel_gains_despite_the_person(scene):
    """Exposure compensation under a white-balance drift and a large foreground.

    A white-balance drift (red up, blue down) and a large foreground object: the gains
    are the drift's, because the changed pixels are left out of the second median.
    """
    img = scene["img"].astype(np.float32)
    cv2.rectangle(
        img, (100, 60), (260, 420), (250, 20, 200), -1
    )  # an occluder the background lacks
    drift = np.array([0.8, 1.0, 1.2], np.float32)  # BGR: blue down, red up
    frame = np.clip(img * drift, 0, 255).astype(np.uint8)
    exp = M.estimate_exposure(Pyramid(frame), Pyramid(scene["bg"]), 0.1)
    np.testing.assert_allclose(exp.gain, drift, atol=0.02)
