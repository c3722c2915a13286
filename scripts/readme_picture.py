# SPDX-License-Identifier: BSD-3-Clause
r"""Draw the README's picture: one frame's views with the tracked body, and the body in 3D.

    body-tracker track --mobo SEQ --subject 00001 --walk trial \\
        --cameras cam_01,cam_02,cam_03,cam_04 --calib SEQ/calibration.yaml \\
        --init SEQ/joints.csv --out result.csv --model full --backward off --runs 1 \\
        --overlays overlays
    python scripts/readme_picture.py --calib SEQ/calibration.yaml --overlays overlays \\
        --result result.csv --reference SEQ/joints.csv [--frame 45] [--out docs/capture.png]

The picture of README, *What it does* (docs/capture.png) is this script's output on the
shared capture with the defaults above (the forward pass, tracker seed 0).  Each view is
the tracker's own overlay of that frame (``--overlays``: the best pose and the top
particles), cut around the person.  The 3D view is the full body model fitted to the
written joints of that frame, its tapered cylinders shaded, seen from ``--azimuth``
over a floor grid, with the reference keypoints (green) and the pelvis's path over the
whole result (orange).  OpenCV and numpy only.
"""

from __future__ import annotations

import argparse
from pathlib import Path
import sys

import cv2
import numpy as np

from body_tracker.body import JOINT_NAMES
from body_tracker.calibration import load_calibration
from body_tracker.errors import InputError
from body_tracker.fitting import fit_body
from body_tracker.joints import read_joints
from body_tracker.plots import BONES, REFERENCE_COLOUR

_J = {n: i for i, n in enumerate(JOINT_NAMES)}
BODY = np.array([200.0, 90.0, 20.0])  # BGR: the overlay's blue
PATH_COLOUR = (0, 140, 255)  # BGR orange
BACKGROUND = (246, 246, 246)
TITLE = 28  # rows of the overlay's caption


def _label(img: np.ndarray, text: str, at=(8, 20), scale: float = 0.5) -> None:
    cv2.putText(img, text, at, cv2.FONT_HERSHEY_SIMPLEX, scale, (0, 0, 0), 3, cv2.LINE_AA)
    cv2.putText(img, text, at, cv2.FONT_HERSHEY_SIMPLEX, scale, (255, 255, 255), 1, cv2.LINE_AA)


def crop_views(overlay: np.ndarray, cameras, joints: np.ndarray, height: int, aspect: float):
    """Each camera's tile of the overlay, cut around the projected joints, ``height`` tall."""
    tiles = []
    x = 0
    for cam in cameras:
        tile = overlay[TITLE : cam.height, x : x + cam.width]  # below the overlay's caption
        x += cam.width
        known = joints[np.all(np.isfinite(joints), axis=1)]
        p = cam.project(known) - [0.0, TITLE]
        (x0, y0), (x1, y1) = p.min(axis=0), p.max(axis=0)
        rows, cols = tile.shape[:2]
        h = min(max(1.25 * (y1 - y0), 1.25 * (x1 - x0) / aspect), rows)
        w = min(aspect * h, cols)
        h = w / aspect
        cx = np.clip(0.5 * (x0 + x1), w / 2, cols - w / 2)
        cy = np.clip(0.5 * (y0 + y1), h / 2, rows - h / 2)
        a, b = int(round(cx - w / 2)), int(round(cy - h / 2))
        cut = tile[max(b, 0) : b + int(round(h)), max(a, 0) : a + int(round(w))]
        cut = cv2.resize(cut, (int(round(aspect * height)), height), interpolation=cv2.INTER_AREA)
        cut = np.ascontiguousarray(cut)
        _label(cut, cam.name)
        tiles.append(cut)
    return tiles


class View:
    """A pinhole looking at ``target`` from ``azimuth`` and ``elevation`` (radians), z up."""

    def __init__(self, target, azimuth: float, elevation: float, distance: float, size: int):
        self.target = np.asarray(target, float)
        d = np.array(
            [
                np.cos(elevation) * np.cos(azimuth),
                np.cos(elevation) * np.sin(azimuth),
                np.sin(elevation),
            ]
        )
        self.eye = self.target + distance * d
        self.forward = -d
        right = np.cross(self.forward, [0.0, 0.0, 1.0])
        self.right = right / np.linalg.norm(right)
        self.up = np.cross(self.right, self.forward)
        self.focal = 1.9 * size
        self.centre = np.array([size / 2, size * 0.52])

    def depth(self, p) -> np.ndarray:
        return (np.asarray(p, float) - self.eye) @ self.forward

    def project(self, p) -> np.ndarray:
        q = np.asarray(p, float) - self.eye
        z = q @ self.forward
        return np.stack(
            [
                self.centre[0] + self.focal * (q @ self.right) / z,
                self.centre[1] - self.focal * (q @ self.up) / z,
            ],
            axis=-1,
        )


def _pts(view: View, p) -> np.ndarray:
    return np.round(view.project(p) * 16).astype(np.int32)  # 4 fractional bits


def body_view(
    model, state, reference, path, floor: float, size: int, azimuth: float
) -> np.ndarray:
    """The body model at ``state`` as shaded cylinders, the reference and the pelvis's path."""
    geo = model.limb_geometry(state[None])
    joints = model.joint_positions(state[None])[0]
    target = np.nanmean(joints, axis=0)
    target[2] = floor + 0.85
    img = np.full((size, size, 3), BACKGROUND, np.uint8)
    view = View(target, np.radians(azimuth), np.radians(14.0), 4.4, size)
    # the floor: a grid of 0.25 m around the body
    g = np.arange(-1.5, 1.51, 0.25)
    for v in g:
        for a, b in (
            ([target[0] + v, target[1] - 1.5], [target[0] + v, target[1] + 1.5]),
            ([target[0] - 1.5, target[1] + v], [target[0] + 1.5, target[1] + v]),
        ):
            p = _pts(view, np.array([[*a, floor], [*b, floor]]))
            cv2.line(img, tuple(p[0]), tuple(p[1]), (205, 205, 205), 1, cv2.LINE_AA, 4)
    if path is not None and len(path) > 1:
        track = np.array(path, float)
        track[:, 2] = floor
        cv2.polylines(img, [_pts(view, track)], False, PATH_COLOUR, 2, cv2.LINE_AA, 4)
    # the limbs: quads around each tapered elliptic cylinder, far ones first
    light = -view.forward + np.array([0.3, -0.4, 0.9])
    light /= np.linalg.norm(light)
    faces = []
    turns = np.linspace(0.0, 2 * np.pi, 25)
    for limb in range(geo.start.shape[1]):
        s, e = geo.start[0, limb], geo.end[0, limb]
        c1, c2 = geo.cross1[0, limb], geo.cross2[0, limb]
        r0, r1 = geo.radii0[limb], geo.radii1[limb]
        ring0 = [s + r0[0] * np.cos(t) * c1 + r0[1] * np.sin(t) * c2 for t in turns]
        ring1 = [e + r1[0] * np.cos(t) * c1 + r1[1] * np.sin(t) * c2 for t in turns]
        for i in range(len(turns) - 1):
            quad = np.array([ring0[i], ring0[i + 1], ring1[i + 1], ring1[i]])
            mid = 0.5 * (turns[i] + turns[i + 1])
            normal = np.cos(mid) * c1 / max(r0[0], 1e-6) + np.sin(mid) * c2 / max(r0[1], 1e-6)
            normal /= np.linalg.norm(normal)
            if normal @ (quad.mean(axis=0) - view.eye) >= 0:
                continue  # faces away
            faces.append((view.depth(quad.mean(axis=0)), quad, normal))
        for ring, end, sign in ((ring0, s, -1.0), (ring1, e, 1.0)):
            cap = np.array(ring[:-1])
            normal = sign * (e - s) / np.linalg.norm(e - s)
            if normal @ (end - view.eye) < 0:
                faces.append((view.depth(end), cap, normal))
    for _, poly, normal in sorted(faces, key=lambda f: -f[0]):
        shade = 0.35 + 0.65 * max(0.0, float(normal @ light))
        colour = tuple(int(c) for c in np.clip(BODY * shade + 40 * shade, 0, 255))
        cv2.fillPoly(img, [_pts(view, poly)], colour, cv2.LINE_AA, 4)
    if reference is not None:
        for a, b in BONES:
            pa, pb = reference[_J[a]], reference[_J[b]]
            if np.all(np.isfinite(pa)) and np.all(np.isfinite(pb)):
                p = _pts(view, np.array([pa, pb]))
                cv2.line(img, tuple(p[0]), tuple(p[1]), REFERENCE_COLOUR, 2, cv2.LINE_AA, 4)
        for j in reference[np.all(np.isfinite(reference), axis=1)]:
            p = _pts(view, j[None])[0]
            cv2.circle(img, tuple(p), 3 * 16, REFERENCE_COLOUR, -1, cv2.LINE_AA, 4)
    _label(img, "3D: the tracked body, the peer's keypoints (green)", (8, 20), 0.45)
    return img


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--calib", required=True, help="the sequence's calibration parameter file")
    p.add_argument("--overlays", required=True, help="track --overlays DIR")
    p.add_argument("--result", required=True, help="track --out CSV")
    p.add_argument("--reference", help="joints CSV to draw in green (e.g. the keypoints)")
    p.add_argument("--frame", type=int, default=45)
    p.add_argument(
        "--azimuth", type=float, default=20.0, help="degrees: the 3D view's side (0: from +x)"
    )
    p.add_argument("--height", type=int, default=380, help="rows of the picture")
    p.add_argument("--out", default="docs/capture.png")
    args = p.parse_args(argv)
    try:
        cal = load_calibration(args.calib)
        cameras = list(cal.cameras.values())
        result = read_joints(args.result)
        joints = result.row(args.frame)
        reference = read_joints(args.reference).row(args.frame) if args.reference else None
        overlay = cv2.imread(str(Path(args.overlays) / f"overlay_{args.frame:05d}.png"))
        if overlay is None:
            raise InputError(f"{args.overlays}: no overlay_{args.frame:05d}.png")
        model, state = fit_body("full", joints, limits="anatomical", spine=True)
    except (InputError, KeyError) as e:
        print(f"readme_picture: {e}", file=sys.stderr)
        return 2
    tiles = crop_views(overlay, cameras, joints, args.height, 0.58)
    lower = np.nanmin(joints[[_J["right_ankle"], _J["left_ankle"]], 2])
    floor = lower - 0.039 * model.shape.stature  # the ankle's height over the sole
    path = result.positions[:, _J["pelvis"]]
    tiles.append(body_view(model, state, reference, path, floor, args.height, args.azimuth))
    picture = np.hstack(tiles)
    _label(picture, f"frame {args.frame}", (8, args.height - 10), 0.5)
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(args.out, picture, [cv2.IMWRITE_PNG_COMPRESSION, 9])
    print(f"{args.out}: {picture.shape[1]}x{picture.shape[0]}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
