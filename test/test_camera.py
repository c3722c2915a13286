# SPDX-License-Identifier: BSD-3-Clause
from conftest import tsai_camera
import cv2
import numpy as np
import pytest

from body_tracker.camera import OpenCVCamera, angles_zyx, distort_radius, rotation_zyx


@pytest.mark.parametrize("kappa1", [6e-4, -4e-4, 1e-9, -1e-9, 0.0])
def test_tsai_projection_agrees_with_closed_form_backprojection(kappa1, rng):
    cam = tsai_camera(kappa1=kappa1)
    pts = rng.uniform([-1.5, -1.0, 0.0], [1.5, 1.0, 2.0], size=(2000, 3))
    pix = cam.project(pts)
    assert np.all(np.isfinite(pix))
    # pixel -> distorted sensor point -> undistorted, in closed form (no iteration)
    x, y = cam.pixels_to_normalized(pix[:, 0], pix[:, 1])
    pc = cam.to_camera(pts)
    np.testing.assert_allclose(x, pc[:, 0] / pc[:, 2], atol=1e-9, rtol=0)
    np.testing.assert_allclose(y, pc[:, 1] / pc[:, 2], atol=1e-9, rtol=0)


@pytest.mark.parametrize("kappa1", [1e-3, 5e-4, -5e-4, -2e-3])
def test_distortion_cubic_is_solved_exactly(kappa1):
    ru = np.concatenate([[0.0, 1e-12, 1e-6], np.linspace(0.01, 3.0, 300)])
    rd = distort_radius(ru, kappa1)
    np.testing.assert_allclose(rd * (1 + kappa1 * rd**2), ru, rtol=1e-13, atol=1e-15)
    # the physical root: continuous from rd = ru at the centre, monotonic
    assert rd[0] == 0.0 and np.all(np.diff(rd) > 0)


def test_negative_kappa_beyond_the_fold_has_no_preimage():
    k = -1e-2
    fold = 2.0 / (3.0 * np.sqrt(3.0 * -k))  # max of rd (1 + k rd^2)
    rd = distort_radius(np.array([0.5 * fold, 0.999 * fold, 1.01 * fold]), k)
    assert np.isfinite(rd[:2]).all() and np.isnan(rd[2])


def test_points_behind_the_camera_do_not_project(camera):
    behind = camera.center - 2.0 * camera.optical_axis()
    assert np.isnan(camera.project(behind[None])).all()


def test_rotation_angles_round_trip(rng):
    for _ in range(50):
        rx, ry, rz = rng.uniform(-3, 3), rng.uniform(-1.5, 1.5), rng.uniform(-3, 3)
        r = rotation_zyx(rx, ry, rz)
        np.testing.assert_allclose(rotation_zyx(*angles_zyx(r)), r, atol=1e-12)


def test_opencv_model_matches_cv2_project_points(rng):
    k = np.array([[900.0, 0.0, 330.0], [0.0, 905.0, 250.0], [0.0, 0.0, 1.0]])
    for d in (
        [-0.2, 0.08, 0.001, -0.002],
        [-0.2, 0.08, 0.001, -0.002, -0.01],
        [-0.2, 0.08, 0.001, -0.002, -0.01, 0.01, 0.002, 0.001],
    ):
        cam = OpenCVCamera("o", 640, 486, k, d, [0.1, -0.2, 0.05], [0.1, -0.5, 4.0])
        pts = rng.uniform(-1, 1, size=(500, 3))
        ref, _ = cv2.projectPoints(pts, cam.rvec, cam.translation, k, np.asarray(d))
        np.testing.assert_allclose(cam.project(pts), ref.reshape(-1, 2), atol=1e-6)
        # and back through cv2's iterative undistortion
        x, y = cam.pixels_to_normalized(*cam.project(pts).T)
        pc = cam.to_camera(pts)
        np.testing.assert_allclose(x, pc[:, 0] / pc[:, 2], atol=1e-7)


def test_local_scale_matches_finite_differences(camera, rng):
    p = rng.uniform([-0.5, -0.5, 0.2], [0.5, 0.5, 1.8], size=(100, 3))
    ray = camera.view_vectors(p)
    side = np.cross(ray, [0.0, 0.0, 1.0])
    side /= np.linalg.norm(side, axis=1, keepdims=True)
    eps = 1e-4
    fd = np.linalg.norm(
        camera.project(p + eps * side) - camera.project(p - eps * side), axis=1
    ) / (2 * eps)
    np.testing.assert_allclose(camera.pixels_per_metre(p), fd, rtol=0.01)


def test_plumb_bob_fit_of_tsai_is_close(camera):
    kmat, d, rms = camera.plumb_bob()
    assert kmat[0, 2] == camera.cx and kmat[1, 1] == pytest.approx(camera.f / camera.dpy)
    assert d.shape == (5,) and d[2] == d[3] == 0.0
    assert rms < 0.05  # pixels


def test_view_vectors_point_at_the_camera(camera):
    v = camera.view_vectors(np.zeros((1, 3)))
    np.testing.assert_allclose(v[0], camera.center / np.linalg.norm(camera.center))
