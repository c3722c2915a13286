# SPDX-License-Identifier: BSD-3-Clause
r"""Check that an imported sequence's cameras and keypoints are in step.

    python scripts/sync_check.py --mobo OUT --subject 00001 --walk trial \\
        --calib OUT/calibration.yaml --joints OUT/joints.csv [--shifts 5]

A diagnostic for people, not a test: for every camera and shift k = -S..S it prints the
fraction of the limbs' points (the keypoints of joints.csv row r, drawn as bones and
projected) that lie on the foreground of frame r + k.  In step, k = 0 scores best in
every view; a camera whose best k is +2 started recording two frames early (import it
again with ``--sync CAM:2``, the others' starts raised by as much where they peak at +1).

The foreground is each frame against a background made without the person: the
per-pixel median over frames of the pixels outside the projected keypoints of every
row the frame may show (rows f - S .. f + S), widened by a tenth of the image height;
pixels the person always covers are left out.  Only the points that move at least
0.4 % of the image height from the row before count: a still point fits every shift
alike.  Needs a person who moves and enough frames that the background shows behind
the person somewhere (on the shared capture: 100 frames; 60 were too few for cam_01).
"""

from __future__ import annotations

import argparse
import sys
import warnings

import cv2
import numpy as np

from body_tracker.body import JOINT_NAMES
from body_tracker.calibration import load_calibration
from body_tracker.errors import InputError
from body_tracker.joints import read_joints
from body_tracker.mobo import MoboSequence

BONES = (  # the moving limbs (the torso moves little and scores every shift alike)
    ("right_hip", "right_knee"),
    ("right_knee", "right_ankle"),
    ("left_hip", "left_knee"),
    ("left_knee", "left_ankle"),
    ("right_shoulder", "right_elbow"),
    ("right_elbow", "right_wrist"),
    ("left_shoulder", "left_elbow"),
    ("left_elbow", "left_wrist"),
)
SAMPLES = 12  # points along each bone
THRESHOLD = 60  # of 255: a pixel clearly differs from the background
MARGIN = 0.1  # the person's mask widened by this fraction of the image height
MOTION = 0.004  # of the image height a point must move from the row before
BACKGROUND_FRAMES = 50  # frames the median is taken over, at most


def limb_points(joints: np.ndarray) -> np.ndarray:
    """(rows, P, 3): SAMPLES points along each of BONES, per row of (rows, 15, 3) joints."""
    idx = {n: i for i, n in enumerate(JOINT_NAMES)}
    t = np.linspace(0.0, 1.0, SAMPLES)[:, None]
    a = joints[:, [idx[b[0]] for b in BONES]]
    b = joints[:, [idx[b[1]] for b in BONES]]
    return (a[:, :, None] * (1 - t) + b[:, :, None] * t).reshape(len(joints), -1, 3)


def scores(cam, frames: list, joints: np.ndarray, shifts: int) -> np.ndarray:
    """(2 * shifts + 1,) foreground fraction of row r's moving limb points on frame r + k."""
    h, w = cam.height, cam.width
    n = min(len(frames), len(joints))
    ok = np.all(np.isfinite(joints[:n]), axis=(1, 2))
    hull = [cam.project(joints[r]) if ok[r] else None for r in range(n)]
    kernel = np.ones((2 * int(MARGIN * h) + 1,) * 2, np.uint8)
    person = []
    for f in range(n):
        pts = [hull[r] for r in range(max(0, f - shifts), min(n, f + shifts + 1)) if ok[r]]
        m = np.zeros((h, w), np.uint8)
        if pts:
            q = np.round(np.concatenate(pts)).astype(np.int32)
            cv2.fillConvexPoly(m, cv2.convexHull(q), 1)
        person.append(cv2.dilate(m, kernel) > 0)
    pick = np.unique(np.linspace(0, n - 1, min(n, BACKGROUND_FRAMES)).round().astype(int))
    stack = np.stack([frames[f] for f in pick]).astype(np.float32)
    stack[np.stack([person[f] for f in pick])] = np.nan
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN: always covered
        background = np.nanmedian(stack, axis=0)
    known = np.all(np.isfinite(background), axis=2)
    proj = np.array([cam.project(p) for p in limb_points(joints[:n])])  # (n, P, 2)
    step = np.full(proj.shape[:2], np.nan)
    step[1:] = np.linalg.norm(np.diff(proj, axis=0), axis=2)
    out = np.full(2 * shifts + 1, np.nan)
    for i, k in enumerate(range(-shifts, shifts + 1)):
        on = []
        for r in range(max(0, -k), min(n, n - k)):
            if not ok[r]:
                continue
            px = np.round(proj[r][step[r] > MOTION * h]).astype(int)
            px = px[(px[:, 0] >= 0) & (px[:, 0] < w) & (px[:, 1] >= 0) & (px[:, 1] < h)]
            px = px[known[px[:, 1], px[:, 0]]]
            if len(px):
                img = frames[r + k][px[:, 1], px[:, 0]].astype(np.float32)
                diff = np.abs(img - background[px[:, 1], px[:, 0]]).max(axis=1)
                on.append(np.mean(diff > THRESHOLD))
        out[i] = np.mean(on) if on else np.nan
    return out


def peak(s: np.ndarray) -> float:
    """Index of the best score, refined by a parabola through it and its neighbours."""
    i = int(np.nanargmax(s))
    if 0 < i < len(s) - 1 and np.all(np.isfinite(s[i - 1 : i + 2])):
        d = s[i - 1] - 2 * s[i] + s[i + 1]
        if d < 0:
            return i + 0.5 * (s[i - 1] - s[i + 1]) / d
    return float(i)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--mobo", required=True)
    p.add_argument("--subject", required=True)
    p.add_argument("--walk", required=True)
    p.add_argument("--calib", required=True)
    p.add_argument("--joints", required=True, help="joints.csv, row r = sequence frame r")
    p.add_argument("--cameras", default=None, help="comma-separated (default: the calibration's)")
    p.add_argument("--shifts", type=int, default=5, help="largest shift tried, frames")
    a = p.parse_args(argv)
    try:
        cal = load_calibration(a.calib)
        names = a.cameras.split(",") if a.cameras else list(cal.cameras)
        cams = cal.select(names)
        seq = MoboSequence(a.mobo, a.subject, a.walk, names)
        track = read_joints(a.joints)
        joints = np.full((len(seq), len(JOINT_NAMES), 3), np.nan)
        for f, row in zip(track.frames, track.positions):
            if 0 <= f < len(seq):
                joints[f] = row
        images = [seq.frame(f) for f in range(len(seq))]
    except InputError as e:
        print(f"sync_check: error: {e}", file=sys.stderr)
        return 2
    ks = list(range(-a.shifts, a.shifts + 1))
    print("camera   " + " ".join(f"{k:+5d}" for k in ks) + "   best  peak")
    for ci, cam in enumerate(cams):
        s = scores(cam, [im[ci] for im in images], joints, a.shifts)
        if not np.any(np.isfinite(s)):
            print(f"{cam.name:8s} no moving limb point on a known background: too few frames?")
            continue
        vals = " ".join(f"{v:5.2f}" if np.isfinite(v) else "    -" for v in s)
        print(f"{cam.name:8s} {vals}   {ks[int(np.nanargmax(s))]:+4d}  {peak(s) - a.shifts:+5.1f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
