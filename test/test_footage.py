# SPDX-License-Identifier: BSD-3-Clause
"""Real footage: a shared four-camera capture.

Real footage: ../shared/data/pose2sim_balancing (four calibrated cameras, one person,
Pose2Sim's triangulated keypoints).  Our OpenCV camera model against the calibration
and the videos as they were recorded, and the edge measurement on real images.  The
keypoints are a peer method's estimate, not motion capture: they are used where being
a few centimetres off cannot change the outcome.  Skips cleanly where ../shared is absent.
"""

from pathlib import Path
import tomllib

import cv2
import numpy as np
import pytest

from body_tracker.body import JOINT_NAMES
from body_tracker.camera import OpenCVCamera
from body_tracker.errors import InputError
from body_tracker.fitting import fit_body
from body_tracker.measurements import CameraFrame, measure
from body_tracker.projection import project_limbs
from body_tracker.pyramid import Pyramid
from body_tracker.tracker import Tracker, TrackerConfig

DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "pose2sim_balancing"
pytestmark = pytest.mark.skipif(
    not (DATA / "Calib_qualisys.toml").is_file(), reason=f"real footage not present at {DATA}"
)

# Pose2Sim marker -> our joint (formats.md §3); pelvis is the midpoint of the hips
_MARKERS = {
    "thorax": "Neck",
    "head": "Head",
    "right_hip": "RHip",
    "right_knee": "RKnee",
    "right_ankle": "RAnkle",
    "left_hip": "LHip",
    "left_knee": "LKnee",
    "left_ankle": "LAnkle",
    "right_shoulder": "RShoulder",
    "right_elbow": "RElbow",
    "right_wrist": "RWrist",
    "left_shoulder": "LShoulder",
    "left_elbow": "LElbow",
    "left_wrist": "LWrist",
}


@pytest.fixture(scope="module")
def cameras():
    calib = tomllib.loads((DATA / "Calib_qualisys.toml").read_text())
    out = []
    for key in sorted(k for k, v in calib.items() if isinstance(v, dict) and "matrix" in v):
        c = calib[key]
        w, h = (int(round(s)) for s in c["size"])
        out.append(
            (
                key,
                OpenCVCamera(
                    c["name"], w, h, c["matrix"], c["distortions"], c["rotation"], c["translation"]
                ),
                c,
            )
        )
    assert len(out) == 4
    return out


@pytest.fixture(scope="module")
def keypoints():
    """(frames, markers, 3) in the calibration's world frame, and the marker names."""
    lines = (DATA / "BalancingTrial_0-100.trc").read_text().splitlines()
    names = [n for n in lines[3].split("\t")[2:] if n]
    rows = np.array(
        [
            [float(v) for v in line.split("\t")[2 : 2 + 3 * len(names)]]
            for line in lines[5:]
            if line.strip()
        ]
    )
    xyz = rows.reshape(len(rows), len(names), 3)
    return xyz[..., [2, 0, 1]], names  # the .trc is Y-up: its (X, Y, Z) is the world's (Z, X, Y)


def _joints(xyz, names) -> np.ndarray:
    j = np.full((len(JOINT_NAMES), 3), np.nan)
    for ours, theirs in _MARKERS.items():
        j[JOINT_NAMES.index(ours)] = xyz[names.index(theirs)]
    j[0] = 0.5 * (xyz[names.index("RHip")] + xyz[names.index("LHip")])
    return j


def _frame(camera_key: str, index: int) -> np.ndarray:
    path = DATA / f"{camera_key.replace('_', '')}.mp4"
    cap = cv2.VideoCapture(str(path))
    try:
        cap.set(cv2.CAP_PROP_POS_FRAMES, index)
        ok, img = cap.read()
    finally:
        cap.release()
    assert ok, path
    return img


def test_our_projection_is_opencvs_on_the_real_calibration(cameras, keypoints):
    xyz, _ = keypoints
    pts = xyz.reshape(-1, 3)
    for _, cam, c in cameras:
        ours = cam.project(pts)
        theirs, _ = cv2.projectPoints(
            pts,
            np.array(c["rotation"]),
            np.array(c["translation"]),
            np.array(c["matrix"]),
            np.array(c["distortions"]),
        )
        np.testing.assert_allclose(ours, theirs.reshape(-1, 2), atol=1e-6)
        # the person is in front of every camera and inside every image
        assert np.all(cam.depth(pts) > 0.5) and np.all(cam.in_image(ours))
        # back-projection gives the rays through the points
        rays = cam.backproject(ours)
        to_pts = pts - cam.center
        to_pts /= np.linalg.norm(to_pts, axis=1, keepdims=True)
        assert np.max(np.linalg.norm(rays - to_pts, axis=1)) < 1e-7


def test_a_video_narrower_than_its_calibration_is_refused_by_name(cameras, keypoints):
    """cam01 and cam02 were encoded 1080 wide while the calibration says 1088.

    That is codec padding; cam03 and cam04 agree.

    The tracker refuses such a frame with one message naming the camera and both sizes
    rather than tracking on shifted pixels.
    """
    sizes = {key: _frame(key, 0).shape for key, _, _ in cameras}
    for key, cam, _ in cameras:
        assert sizes[key][0] == cam.height and sizes[key][2] == 3
    assert [key for key, cam, _ in cameras if sizes[key][1] != cam.width] == ["cam_01", "cam_02"]
    xyz, names = keypoints
    cams = [cam for _, cam, _ in cameras]
    tracker = Tracker(
        TrackerConfig(model="lower_body", particles=8, measurements=("edge",)),
        cams,
        _joints(xyz[0], names),
    )
    with pytest.raises(
        InputError, match=r"camera cam_01: frame image is 1080x1920, calibration says 1088x1920"
    ):
        tracker.step([_frame(key, 0) for key, _, _ in cameras])


@pytest.mark.slow
def test_edges_prefer_the_person_to_the_person_shifted_aside(cameras, keypoints):
    """Figure 2.3's experiment on real images.

    Figure 2.3's experiment on real images: the edge measurement of the legs posed at
    the peer's keypoints against the same legs moved 12 cm to either side of each view.
    One view in clutter can be fooled (cam_01, frame 0: a bystander's edges); over the
    cameras and frames the person wins.
    """
    xyz, names = keypoints
    wins, total, margin = 0, 0, []
    for k in (0, 25, 50, 75, 99):
        model, state = fit_body("lower_body", _joints(xyz[k], names), torso=False)
        for key, cam, _ in cameras:
            pyr = Pyramid(_frame(key, k))
            # aside: horizontal and orthogonal to this camera's view of the pelvis
            view = cam.view_vectors(state[None, :3])[0]
            aside = np.cross(view, [0.0, 0.0, 1.0])
            aside /= np.linalg.norm(aside)
            states = np.repeat(state[None], 3, axis=0)
            states[1, :3] += 0.12 * aside
            states[2, :3] -= 0.12 * aside
            proj = project_limbs(cam, model.limb_geometry(states))
            v, vis = measure(CameraFrame(pyr), proj, ["edge"])["edge"]
            score = np.where(vis, v, 0.0).mean(axis=1)
            wins += int(score[0] > score[1]) + int(score[0] > score[2])
            total += 2
            margin.append(score[0] / max(score[1], score[2]))
    assert wins >= 0.85 * total, (wins, total)
    assert np.median(margin) > 1.3, margin
