# SPDX-License-Identifier: BSD-3-Clause
from conftest import tsai_camera
import numpy as np
import pytest
import yaml

from body_tracker.calibration import Calibration, load_calibration, save_calibration
from body_tracker.camera import OpenCVCamera
from body_tracker.errors import InputError

EXAMPLE = """
/**:
  ros__parameters:
    world_frame: world
    cameras: [vr03_7, vr05_7]
    vr03_7:
      model: tsai
      image_width: 640
      image_height: 486
      tsai:
        ncx: 640.0
        nfx: 640.0
        dx: 0.0098
        dy: 0.0098
        dpx: 0.0098
        dpy: 0.0098
        cx: 320.0
        cy: 243.0
        sx: 1.0
        f: 8.0
        kappa1: 0.0005
        tx: 0.0
        ty: 0.0
        tz: 4000.0
        rx: 0.0
        ry: 0.0
        rz: 0.0
    vr05_7:
      model: opencv
      image_width: 640
      image_height: 486
      opencv:
        k: [800.0, 0.0, 320.0, 0.0, 800.0, 243.0, 0.0, 0.0, 1.0]
        d: [-0.1, 0.01, 0.0, 0.0, 0.0]
        rvec: [0.0, 0.0, 0.0]
        tvec: [0.0, 0.0, 4.0]
"""


def _write(tmp_path, text):
    p = tmp_path / "calibration.yaml"
    p.write_text(text)
    return p


def test_reads_the_spec_example(tmp_path):
    cal = load_calibration(_write(tmp_path, EXAMPLE))
    assert cal.world_frame == "world" and list(cal.cameras) == ["vr03_7", "vr05_7"]
    tsai, ocv = cal.cameras["vr03_7"], cal.cameras["vr05_7"]
    assert tsai.model == "tsai" and tsai.f == 8.0 and tsai.kappa1 == 0.0005
    np.testing.assert_allclose(tsai.center, [0.0, 0.0, -4.0])  # tz in mm -> metres
    assert isinstance(ocv, OpenCVCamera) and ocv.d.size == 5
    # the principal point projects from straight ahead in both
    for cam in (tsai, ocv):
        np.testing.assert_allclose(
            cam.project(np.array([[0.0, 0.0, 0.0]]))[0], [320.0, 243.0], atol=1e-9
        )


def test_round_trip_keeps_every_value_and_writes_decimal_points(tmp_path):
    cams = {
        "a": tsai_camera("a", kappa1=-3e-4),
        "b": OpenCVCamera(
            "b",
            640,
            480,
            np.diag([700.0, 710.0, 1.0]) + [[0, 0, 320], [0, 0, 240], [0, 0, 0]],
            [-0.1, 0.02, 0.001, 0.0],
            [0.1, 0.2, 0.3],
            [0.0, 1.0, 5.0],
        ),
    }
    path = tmp_path / "out.yaml"
    save_calibration(path, Calibration("map", cams))
    text = path.read_text()
    doc = yaml.safe_load(text)["/**"]["ros__parameters"]
    assert doc["a"]["tsai"]["sx"] == 1.0 and "sx: 1.0" in text  # a double, not the integer 1
    back = load_calibration(path)
    assert back.world_frame == "map" and list(back.cameras) == ["a", "b"]
    for name, cam in cams.items():
        np.testing.assert_allclose(back.cameras[name].rotation, cam.rotation, atol=1e-12)
        np.testing.assert_allclose(back.cameras[name].translation, cam.translation, atol=1e-12)
        p = np.array([[0.2, 0.3, 1.0]])
        np.testing.assert_allclose(back.cameras[name].project(p), cam.project(p), atol=1e-9)


@pytest.mark.parametrize(
    "edit, message",
    [
        (lambda t: t.replace("        f: 8.0\n", ""), "camera 'vr03_7' tsai: missing key 'f'"),
        (lambda t: t.replace("f: 8.0", "f: .nan"), "'f' is not finite"),
        (lambda t: t.replace("f: 8.0", "f: -8.0"), "'f' must be positive"),
        (lambda t: t.replace("f: 8.0", "f: 0.0"), "'f' must be positive"),
        (lambda t: t.replace("kappa1: 0.0005", "kappa1: abc"), "'kappa1' must be a number"),
        (lambda t: t.replace("model: opencv", "model: fisheye"), "unknown model 'fisheye'"),
        (
            lambda t: t.replace("cameras: [vr03_7, vr05_7]", "cameras: [vr03_7, vr09_7]"),
            "camera 'vr09_7' has no parameters",
        ),
        (lambda t: t.replace("k: [800.0, 0.0,", "k: [800.0,"), "'k' must be a list of 9"),
        (lambda t: t.replace("ros__parameters", "parameters"), "no 'ros__parameters'"),
        (lambda t: t + "\n  bad: [unclosed\n", "not valid YAML"),
        (
            lambda t: t.replace(
                "image_width: 640\n      image_height: 486\n      tsai",
                "image_width: 0\n      image_height: 486\n      tsai",
            ),
            "'image_width' must be positive",
        ),
    ],
)
def test_bad_files_name_the_file_camera_and_key(tmp_path, edit, message):
    path = _write(tmp_path, edit(EXAMPLE))
    with pytest.raises(InputError) as err:
        load_calibration(path)
    text = str(err.value)
    assert message in text and str(path) in text and "\n" not in text


def test_missing_file(tmp_path):
    with pytest.raises(InputError, match="does not exist"):
        load_calibration(tmp_path / "nope.yaml")


def test_select_names_unknown_cameras(tmp_path):
    cal = load_calibration(_write(tmp_path, EXAMPLE))
    with pytest.raises(InputError, match="no camera vr16_7"):
        cal.select(["vr03_7", "vr16_7"])


def _example_with(**changes):
    doc = yaml.safe_load(EXAMPLE)
    params = doc["/**"]["ros__parameters"]
    for path, value in changes.items():
        table = params
        keys = path.split("__")
        for k in keys[:-1]:
            table = table[k]
        table[keys[-1]] = value
    return yaml.safe_dump(doc)


@pytest.mark.parametrize(
    "changes, needle",
    [
        ({"vr03_7__image_width": 640.7}, "'image_width' must be a whole number of pixels"),
        ({"vr05_7__image_height": 1e9}, "'image_height' must be a whole number of pixels"),
        ({"vr05_7__opencv__rvec": [1e308, 0.0, 0.0]}, "'rvec' is not a rotation in radians"),
        ({"vr05_7__opencv__tvec": [0.0, 0.0, 1e308]}, "m from the world origin"),
        ({"vr03_7__tsai__tz": 1e12}, "m from the world origin"),
        ({"vr03_7__tsai__rx": 1e300}, "rx, ry, rz is not a rotation in radians"),
        (
            {"vr05_7__opencv__tvec": [0.0, 0.0, -4.0]},
            "faces away from the scene",
        ),  # the scene behind it
        (
            {"vr03_7__tsai__tz": -4000.0},
            "faces away from the scene",
        ),  # the world -> camera sign slipped
        (
            {"vr05_7__opencv__k": [800.0, 0.0, 320.0, 0.0, 8e7, 243.0, 0.0, 0.0, 1.0]},
            "not plausible",
        ),
        (
            {"vr05_7__opencv__k": [800.0, 0.0, 320.0, 0.0, 800.0, 243.0, 0.0, 0.0, 0.0]},
            "not a camera matrix",
        ),
        (
            {"vr05_7__opencv__k": [800.0, 0.0, 32000.0, 0.0, 800.0, 243.0, 0.0, 0.0, 1.0]},
            "principal point",
        ),
        ({"vr03_7__tsai__cx": -5000.0}, "principal point"),
        ({"cameras": ["vr03_7", "vr03_7"]}, "names 'vr03_7' twice"),
        ({"cameras": ["vr03_7", "2d"]}, "camera name '2d'"),
        ({"cameras": ["vr03_7", "a b"]}, "camera name 'a b'"),
        ({"cameras": ["vr03_7", "c" * 300]}, "300 characters, more than 200"),
        ({"vr03_7__tsai__kappa1": 1e6}, "kappa1 = 1e+06 puts the image corners"),
        ({"vr03_7__tsai__kappa1": -0.05}, "folds the distortion back"),
        ({"vr05_7__opencv__d": [1e9, 0.0, 0.0, 0.0, 0.0]}, "distortion d = [1000000000.0"),
        ({"vr05_7__opencv__d": [-5.0, 0.0, 0.0, 0.0, 0.0]}, "folds back"),
    ],
)
def test_implausible_calibrations_are_refused_by_name(tmp_path, changes, needle):
    path = _write(tmp_path, _example_with(**changes))
    with pytest.raises(InputError, match=".*".join([str(path).replace(".", r"\.")])) as e:
        load_calibration(path)
    assert needle in str(e.value), str(e.value)
    camera = [c for c in ("vr03_7", "vr05_7") if any(k.startswith(c) for k in changes)]
    if camera:
        assert f"camera '{camera[0]}'" in str(e.value)


@pytest.mark.parametrize("kappa1", [-5e-3, -4e-4, 0.0, 6e-4, 5e-3, 0.3])
def test_lens_like_distortions_pass(kappa1):
    assert tsai_camera(kappa1=kappa1).distortion_problem() is None


@pytest.mark.parametrize(
    "d", [[-0.1, 0.01, 0.0, 0.0, 0.0], [0.5, 0.2, 0.0, 0.0, 0.0], [-0.3, 0.1, 0.0, 0.0, 0.0]]
)
def test_lens_like_opencv_distortions_pass(d):
    cam = tsai_camera()
    ocv = OpenCVCamera("o", 640, 486, cam.intrinsic_matrix(), d, np.zeros(3), [0.0, 0.0, 4.0])
    assert ocv.distortion_problem() is None


def test_a_pose_no_camera_sees_is_refused_naming_the_camera():
    from body_tracker.calibration import check_pose_in_views, scene_warnings

    seeing, beside = tsai_camera("a"), tsai_camera("b", center=(0.0, -4.0, 1.0), target=(1, -4, 1))
    pose = np.zeros((15, 3))
    pose[:, 2] = np.linspace(0.1, 1.7, 15)
    pose[3] = np.nan  # unknown joints are not asked for
    check_pose_in_views([seeing], pose, "init.csv frame 0")
    with pytest.raises(InputError, match=r"init.csv frame 0: camera 'b' sees none of its joints"):
        check_pose_in_views([seeing, beside], pose, "init.csv frame 0")
    assert scene_warnings([seeing]) == []
    (line,) = scene_warnings([seeing, beside])
    assert line.startswith("camera 'b': none of the world origin")
