# SPDX-License-Identifier: BSD-3-Clause
"""scripts/sync_check.py: the shift at which keypoints fit a camera's frames best.

A stick figure swinging its limbs, drawn by one camera that started recording some
frames before the keypoints' first row; the check must find that many frames.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

import cv2
import numpy as np
import pytest

from body_tracker.body import JOINT_NAMES
from body_tracker.camera import OpenCVCamera, look_at

SCRIPT = Path(__file__).resolve().parents[1] / "scripts" / "sync_check.py"
W, H = 120, 160

REST = {  # joint -> (parent, offset at rest in metres, swinging limb)
    "right_hip": ("pelvis", (0.0, -0.1, 0.0), None),
    "left_hip": ("pelvis", (0.0, 0.1, 0.0), None),
    "right_knee": ("right_hip", (0.0, 0.0, -0.45), "leg"),
    "right_ankle": ("right_knee", (0.0, 0.0, -0.45), "leg"),
    "left_knee": ("left_hip", (0.0, 0.0, -0.45), "-leg"),
    "left_ankle": ("left_knee", (0.0, 0.0, -0.45), "-leg"),
    "thorax": ("pelvis", (0.0, 0.0, 0.55), None),
    "head": ("thorax", (0.0, 0.0, 0.25), None),
    "right_shoulder": ("thorax", (0.0, -0.2, 0.0), None),
    "left_shoulder": ("thorax", (0.0, 0.2, 0.0), None),
    "right_elbow": ("right_shoulder", (0.0, 0.0, -0.3), "-arm"),
    "right_wrist": ("right_elbow", (0.0, 0.0, -0.28), "-arm"),
    "left_elbow": ("left_shoulder", (0.0, 0.0, -0.3), "arm"),
    "left_wrist": ("left_elbow", (0.0, 0.0, -0.28), "arm"),
}


@pytest.fixture(scope="module")
def sync_check():
    spec = importlib.util.spec_from_file_location("sync_check", SCRIPT)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _figure(t: float) -> np.ndarray:
    """(15, 3) joints of the figure at instant t: limbs swing in the sagittal plane."""
    pos = {"pelvis": np.array([0.02 * t, 0.0, 1.0])}
    swing = {"leg": 0.6 * np.sin(0.9 * t), "arm": 0.8 * np.sin(0.9 * t + 0.5)}
    for name, (parent, offset, limb) in REST.items():
        off = np.array(offset)
        if limb is not None:
            a = swing[limb.lstrip("-")] * (-1 if limb.startswith("-") else 1)
            off = np.array([-np.sin(a) * off[2], off[1], np.cos(a) * off[2]])
        pos[name] = pos[parent] + off
    return np.array([pos[n] for n in JOINT_NAMES])


def _camera() -> OpenCVCamera:
    rot, t = look_at(np.array([0.3, -4.0, 1.1]), np.array([0.0, 0.0, 0.9]))
    rvec, _ = cv2.Rodrigues(rot)
    k = [[170.0, 0.0, W / 2], [0.0, 170.0, H / 2], [0.0, 0.0, 1.0]]
    return OpenCVCamera("cam", W, H, k, [0.0, 0.0, 0.0, 0.0], rvec.ravel(), t)


def _frames(cam, early: int, n: int) -> list:
    """Frame f shows the figure at instant f - early, bright bones on a textured wall."""
    rng = np.random.default_rng(5)
    wall = cv2.GaussianBlur(rng.integers(40, 120, (H, W, 3), dtype=np.uint8), (7, 7), 0)
    out = []
    for f in range(n):
        img = wall.copy()
        px = cam.project(_figure(f - early))
        for child, (parent, _, _) in REST.items():
            a, b = px[JOINT_NAMES.index(parent)], px[JOINT_NAMES.index(child)]
            cv2.line(
                img, tuple(np.round(a).astype(int)), tuple(np.round(b).astype(int)),
                (230, 200, 170), 5, cv2.LINE_AA,
            )  # fmt: skip
        out.append(img)
    return out


@pytest.mark.parametrize("early", [0, 2, -1])
def test_the_best_shift_is_the_frames_the_camera_started_early(sync_check, early):
    cam = _camera()
    n = 40
    joints = np.array([_figure(r) for r in range(n)])
    s = sync_check.scores(cam, _frames(cam, early, n), joints, shifts=4)
    assert int(np.nanargmax(s)) - 4 == early, s
    assert abs(sync_check.peak(s) - 4 - early) < 0.5
    # clearly: the best shift's fraction beats every other shift's
    others = np.delete(s, early + 4)
    assert s[early + 4] > np.nanmax(others) + 0.05, s


def test_peak_refines_between_frames(sync_check):
    assert sync_check.peak(np.array([0.1, 0.5, 0.5, 0.1])) == pytest.approx(1.5)
    assert sync_check.peak(np.array([0.9, 0.5, 0.1])) == 0.0
    assert sync_check.peak(np.array([0.2, 0.8, 0.4])) == pytest.approx(1.1)
