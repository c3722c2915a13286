# SPDX-License-Identifier: BSD-3-Clause
"""Which video frame of each camera shows the keypoints' first row: the offset search.

Cameras that are not frame-locked start recording a frame or two apart, and keypoints
triangulated elsewhere may start a frame after the videos.  Given the keypoints (joints
in the calibration's world, one row per instant) and each camera's frames, the search
scores every shift k = -S..S: the fraction of the limbs' points of row r (the keypoints
drawn as :data:`BONES`, projected) that lie on the foreground of frame r + k.  The best
k of a camera is the video frame, counted from the row, that shows that row.

The foreground is each frame against a background made without the person: the
per-pixel median over frames of the pixels outside the projected keypoints of every
row the frame may show (rows f - S .. f + S), widened by :data:`MARGIN` of the image
height; pixels the person always covers are left out.  Only the points that move at
least :data:`MOTION` of the image height from the row before count: a still point fits
every shift alike.  Needs a person who moves and enough frames that the background
shows behind the person somewhere (on the shared capture: 100 frames; 60 were too few
for cam_01).

Everything is evaluated at the limb points' pixels only (:class:`Probe`): a frame is
needed only as :meth:`Probe.sample` of it, so a caller can score frames as it decodes
them.  :func:`find_starts` turns the per-camera scores into each camera's first video
frame and a sureness per camera.  Used by ``body-tracker import`` and
``scripts/sync_check.py``.
"""

from __future__ import annotations

from dataclasses import dataclass
import warnings

import cv2
import numpy as np

from .body import JOINT_NAMES
from .camera import Camera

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
SHIFTS = 5  # the search tries k = -SHIFTS..SHIFTS
SEARCH_ROWS = 300  # keypoint rows the search uses, at most (the first ones)
MIN_ROWS = 5  # rows with a moving limb point on a known background a camera needs
RESAMPLES = 400  # of the sureness's bootstrap
BLOCK_ROWS = 10  # consecutive rows resampled together (neighbouring rows are alike)
UNSURE = 0.7  # sureness below which a camera's shift is reported as unsure


def limb_points(joints: np.ndarray) -> np.ndarray:
    """(rows, P, 3): SAMPLES points along each of BONES, per row of (rows, 15, 3) joints."""
    idx = {n: i for i, n in enumerate(JOINT_NAMES)}
    t = np.linspace(0.0, 1.0, SAMPLES)[:, None]
    a = joints[:, [idx[b[0]] for b in BONES]]
    b = joints[:, [idx[b[1]] for b in BONES]]
    return (a[:, :, None] * (1 - t) + b[:, :, None] * t).reshape(len(joints), -1, 3)


class Probe:
    """Where one camera's frames are looked at to score the shifts of ``joints``' rows.

    ``pixels`` (U, 2) are the integer pixels (x, y) of every moving limb point inside
    the image; ``index`` (rows, P) is each row's points' position in ``pixels`` (-1: a
    point that does not count); ``covered`` (len(pick), U) says where the person may
    be in each of the background's frames ``pick``.  Frames 0..rows-1 are scored.
    """

    def __init__(self, cam: Camera, joints: np.ndarray, shifts: int = SHIFTS):
        h, w = cam.height, cam.width
        self.cam, self.shifts, self.rows = cam, shifts, len(joints)
        n = self.rows
        ok = np.all(np.isfinite(joints), axis=(1, 2))
        proj = cam.project(limb_points(joints))  # (n, P, 2)
        step = np.full(proj.shape[:2], np.nan)
        step[1:] = np.linalg.norm(np.diff(proj, axis=0), axis=2)
        with np.errstate(invalid="ignore"):
            moving = ok[:, None] & (step > MOTION * h)
        px = np.round(np.where(moving[..., None], proj, -1.0)).astype(np.int64)
        inside = moving & (px[..., 0] >= 0) & (px[..., 0] < w) & (px[..., 1] >= 0)
        inside &= px[..., 1] < h
        lin = px[..., 1] * w + px[..., 0]
        self.linear = np.unique(lin[inside])  # pixel ids y * w + x, sorted
        self.pixels = np.stack([self.linear % w, self.linear // w], axis=1)
        self.index = np.where(inside, np.searchsorted(self.linear, lin), -1)
        self.pick = np.unique(np.linspace(0, n - 1, min(n, BACKGROUND_FRAMES)).round().astype(int))
        self.covered = self._covered(joints, ok)

    def _covered(self, joints: np.ndarray, ok: np.ndarray) -> np.ndarray:
        """(len(pick), U): the pixels within the widened hull of the rows frame f may show."""
        cam, s, n = self.cam, self.shifts, self.rows
        h, w = cam.height, cam.width
        m = int(MARGIN * h)  # the dilation's half width: a (2m + 1)-pixel square
        x, y = self.pixels[:, 0], self.pixels[:, 1]
        x0, x1 = np.maximum(x - m, 0), np.minimum(x + m, w - 1) + 1
        y0, y1 = np.maximum(y - m, 0), np.minimum(y + m, h - 1) + 1
        hull = cam.project(joints)  # (n, 15, 2)
        out = np.zeros((len(self.pick), len(self.pixels)), bool)
        for j, f in enumerate(self.pick):
            rows = [r for r in range(max(0, f - s), min(n, f + s + 1)) if ok[r]]
            pts = hull[rows].reshape(-1, 2)
            pts = pts[np.all(np.isfinite(pts), axis=1)]
            if not len(pts) or not len(self.pixels):
                continue
            mask = np.zeros((h, w), np.uint8)
            q = np.round(pts).astype(np.int32)
            cv2.fillConvexPoly(mask, cv2.convexHull(q), 1)
            area = cv2.integral(mask)  # (h + 1, w + 1): the dilation at the probe's pixels
            out[j] = area[y1, x1] - area[y0, x1] - area[y1, x0] + area[y0, x0] > 0
        return out

    def sample(self, image: np.ndarray) -> np.ndarray:
        """(U, 3) the image's values at :attr:`pixels` (the image at the camera's size)."""
        return image[self.pixels[:, 1], self.pixels[:, 0]]

    def row_scores(self, samples: np.ndarray) -> np.ndarray:
        """(2 * shifts + 1, rows) fraction of row r's counted points on frame r + k's foreground.

        ``samples`` (frames, U, 3): :meth:`sample` of frames 0, 1, ...; NaN where row r
        has no counted point or frame r + k is not among frames 0..rows-1.
        """
        s, n = self.shifts, self.rows
        out = np.full((2 * s + 1, n), np.nan)
        if len(samples) < n:
            raise ValueError(f"{len(samples)} frames sampled, the probe scores {n}")
        if not len(self.pixels):
            return out
        values = samples[:n].astype(np.float32)
        stack = values[self.pick]
        stack[self.covered] = np.nan
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN: always covered
            background = np.nanmedian(stack, axis=0)  # (U, 3)
        known = np.all(np.isfinite(background), axis=1)
        with np.errstate(invalid="ignore"):
            on = np.abs(values - background).max(axis=2) > THRESHOLD  # (n, U)
        counted = self.index >= 0
        counted[counted] = known[self.index[counted]]
        count = counted.sum(axis=1)
        index = np.maximum(self.index, 0)
        for i, k in enumerate(range(-s, s + 1)):
            r = np.arange(max(0, -k), min(n, n - k))
            hits = (on[(r + k)[:, None], index[r]] & counted[r]).sum(axis=1)
            with np.errstate(invalid="ignore", divide="ignore"):
                out[i, r] = np.where(count[r] > 0, hits / count[r], np.nan)
        return out


def curve(rows: np.ndarray) -> np.ndarray:
    """(2 * shifts + 1,) the mean over rows of :meth:`Probe.row_scores` (NaN: no row)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN: no row counted
        return np.nanmean(rows, axis=1)


def scores(cam: Camera, frames: list, joints: np.ndarray, shifts: int = SHIFTS) -> np.ndarray:
    """(2 * shifts + 1,) foreground fraction of row r's moving limb points on frame r + k."""
    n = min(len(frames), len(joints))
    probe = Probe(cam, joints[:n], shifts)
    return curve(probe.row_scores(np.stack([probe.sample(f) for f in frames[:n]])))


def peak(s: np.ndarray) -> float:
    """Index of the best score, refined by a parabola through it and its neighbours."""
    i = int(np.nanargmax(s))
    if 0 < i < len(s) - 1 and np.all(np.isfinite(s[i - 1 : i + 2])):
        d = s[i - 1] - 2 * s[i] + s[i + 1]
        if d < 0:
            return i + 0.5 * (s[i - 1] - s[i + 1]) / d
    return float(i)


@dataclass
class Starts:
    """The search's result (:func:`find_starts`).

    ``starts``: camera -> its video frame that is sequence frame 0 (all >= 0);
    ``first_row``: the keypoints' row that is sequence frame 0 (> 0 only where some
    camera started recording after the keypoints' first row); ``shifts``: camera -> its
    best k (video frame r + k shows row r), None where it was not found; ``sureness``:
    camera -> in [0, 1] (:func:`sureness`); ``curves``: camera -> its mean score per
    k = -tried..tried.
    """

    starts: dict
    first_row: int
    shifts: dict
    sureness: dict
    curves: dict
    tried: int = SHIFTS

    @property
    def unsure(self) -> list:
        """The cameras not found, below :data:`UNSURE` or at the edge of the shifts tried."""
        return [
            c
            for c, k in self.shifts.items()
            if k is None or self.sureness[c] < UNSURE or abs(k) == self.tried
        ]


def sureness(rows: np.ndarray, best: int, seed: int = 0) -> float:
    """The share of resamplings of the rows whose mean scores peak at ``best`` too.

    A moving-block bootstrap: :data:`RESAMPLES` times, as many blocks of
    :data:`BLOCK_ROWS` consecutive rows as cover the rows, drawn with replacement, and the
    shift with the best mean score over them.  1: every resampling of the rows peaks
    at the same shift; about 0.5: two shifts are a toss-up (a camera half a frame
    off); near 1 / (2 S + 1): the scores do not tell the shifts apart.
    """
    counted = np.isfinite(rows)
    if not counted.any():
        return 0.0
    vals = np.where(counted, rows, 0.0)
    n = rows.shape[1]
    block = min(BLOCK_ROWS, n)
    rng = np.random.default_rng(seed)
    first = rng.integers(0, n - block + 1, (RESAMPLES, -(-n // block)))
    picked = (first[:, :, None] + np.arange(block)).reshape(RESAMPLES, -1)
    weights = np.zeros((RESAMPLES, n))
    np.add.at(weights, (np.arange(RESAMPLES)[:, None], picked), 1.0)
    total, count = weights @ vals.T, weights @ counted.T  # (RESAMPLES, shifts)
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = np.where(count > 0, total / count, -np.inf)
    others = mean.copy()
    others[:, best] = -np.inf
    return float(np.mean(mean[:, best] > others.max(axis=1)))  # a tie does not agree


def find_starts(rows: dict, shifts: int = SHIFTS) -> Starts:
    """Each camera's first video frame from its :meth:`Probe.row_scores` (camera -> rows).

    A camera's shift is its best k.  One whose best score is shared by another k, or
    with fewer than :data:`MIN_ROWS` rows counted at it, is not found and takes the
    found cameras' median shift (in step with the others; 0 where none is found).

    Where every shift is >= 0 the starts are the shifts themselves: the keypoints'
    first row is a later instant than the videos' first frames by as much (on the
    shared capture +1 for every camera, +2 for the one that started a frame early).  A
    negative shift (a camera that started recording after the keypoints' first row)
    raises every start by as much as makes the smallest 0, and the keypoints then start
    at row ``first_row`` instead.
    """
    found: dict[str, int | None] = {}
    sure: dict[str, float] = {}
    curves: dict[str, np.ndarray] = {}
    for name, r in rows.items():
        c = curves[name] = curve(r)
        best = int(np.nanargmax(c)) if np.any(np.isfinite(c)) else None
        if best is None or np.sum(c == c[best]) > 1 or np.isfinite(r[best]).sum() < MIN_ROWS:
            found[name], sure[name] = None, 0.0
            continue
        found[name], sure[name] = best - shifts, sureness(r, best)
    known = [k for k in found.values() if k is not None]
    fill = int(np.round(np.median(known))) if known else 0
    k = {c: fill if v is None else v for c, v in found.items()}
    first_row = max(0, -min(k.values(), default=0))
    return Starts(
        starts={c: v + first_row for c, v in k.items()},
        first_row=first_row,
        shifts=found,
        sureness=sure,
        curves=curves,
        tried=shifts,
    )
