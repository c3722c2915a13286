# SPDX-License-Identifier: BSD-3-Clause
"""Loss detection and recovery (beyond the thesis).

A particle filter that has lost the person does not find its way back by itself: its
particles only diffuse, and the dynamic likelihoods (§3.1), refitted to whatever the
particles measure, soon call the wrong place normal.  So the tracker watches a signal
that does not adapt, the **foreground support** of its estimate: per camera, the
fraction of the estimated body's interior samples that lie on the foreground (the
background measurement of §2.2.3 of that one state, on the frame's own map, averaged
over its visible limbs).  A tracked person scores near 1 in every view; a body beside
the person near 0.

- **Loss**: in more than half of the views the support is below ``loss_support`` times
  that view's *reference*, the median of its support over the last ``history`` frames
  tracked (from the first frame on, where the pose is known).  A relative test: where
  the person's clothes match the scene the support stays low all along, from the
  first frame on, which is no loss; a drop to a fraction of it is.
- **Recovery**: the foreground's 3D position is triangulated from all views (per view
  the centroid of the largest foreground blob; the rays' least-squares meeting point,
  dropping one view whose ray passes far from the others', e.g. an occluder's blob);
  a fraction ``spread_fraction`` of the particles is re-spread around it (root x, y
  there, the estimate's height and pose, wide noise; the rest keep their states, so a
  false alarm costs little), the same frame is searched again, and the prior's noise
  is widened by ``noise`` for the next ``frames`` frames.  While still lost, the
  particles are re-spread again every ``frames`` frames.
- **Recovered**: the support is back above ``loss_support`` times the reference in at
  least half of the views.

Each loss and recovery is reported in the frame's estimate (``status``, ``event``,
``support``), and from there in the offline log and the node's diagnostics.

Assumed: background images of the empty scene (without them there is no foreground and
detection is off), one person in the foreground, and a floor the person walks on.  A
drift slower than ``history`` frames lowers the reference with it and is not seen.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass
import warnings

import cv2
import numpy as np

from .errors import InputError
from .measurements import CameraFrame, measure
from .projection import Sampling, project_limbs
from .settings import check_config, default

STATUSES = ("tracking", "lost")
FOREGROUND_LEVEL = 2  # pyramid level of the foreground blobs
MIN_BLOB = 30  # level-2 pixels: smaller blobs are noise
OUTLIER_RAY = 0.3  # metres: a view whose ray passes further from the others' point is left out


@dataclass
class RecoveryConfig:
    """Loss detection and recovery settings.

    Defaults and ranges in :mod:`body_tracker.settings`.
    """

    enabled: bool = default("recovery")
    loss_support: float = default(
        "loss_support"
    )  # a view has lost the body below this fraction of its reference
    history: int = default("recovery_history")  # frames tracked behind the reference support
    frames: int = default(
        "recovery_frames"
    )  # frames of widened noise after a re-spread; period while lost
    noise: float = default("recovery_noise")  # prior noise factor during those frames
    spread_fraction: float = default(
        "spread_fraction"
    )  # particles re-spread around the foreground
    spread_position: float = default("spread_position")  # metres, root x and y
    spread_angle: float = default("spread_angle")  # radians, joints and yaw

    def validate(self) -> None:
        try:
            check_config(self, "recovery")
        except InputError as e:
            raise ValueError(str(e)) from None


def foreground_support(
    model, cameras, frames: list[CameraFrame], state: np.ndarray, sampling: Sampling | None = None
) -> np.ndarray:
    """The foreground support of a state, per camera.

    (C,) per camera: the fraction of ``state``'s interior samples on the foreground
    (the mean of its visible limbs' background measurements; NaN where none is visible).
    """
    geom = model.limb_geometry(np.asarray(state, float)[None])
    out = np.full(len(cameras), np.nan)
    for c, (cam, frame) in enumerate(zip(cameras, frames)):
        values, visible = measure(frame, project_limbs(cam, geom), ["background"], sampling)[
            "background"
        ]
        if visible.any():
            out[c] = float(values[visible].mean())
    return out


def blob_centroid(frame: CameraFrame) -> np.ndarray | None:
    """Level-0 pixel (2,) of the centroid of the largest foreground blob, or None."""
    fg = frame.foreground_mask(FOREGROUND_LEVEL).astype(np.uint8)
    mask = cv2.morphologyEx(fg, cv2.MORPH_OPEN, np.ones((2, 2), np.uint8))
    n, _, stats, centroids = cv2.connectedComponentsWithStats(mask, connectivity=8)
    if n < 2:
        return None
    k = 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
    if stats[k, cv2.CC_STAT_AREA] < MIN_BLOB:
        return None
    scale = float(2 ** min(FOREGROUND_LEVEL, len(frame.pyramid) - 1))
    return (centroids[k] + 0.5) * scale - 0.5


def _meet(origins: np.ndarray, dirs: np.ndarray) -> np.ndarray:
    """The point nearest, in least squares, to the rays origin + t dir."""
    a = np.zeros((3, 3))
    b = np.zeros(3)
    for o, d in zip(origins, dirs):
        p = np.eye(3) - np.outer(d, d)
        a += p
        b += p @ o
    return np.linalg.lstsq(a, b, rcond=None)[0]


def _distance(point, o, d):
    r = point - o
    return float(np.linalg.norm(r - (r @ d) * d))


def triangulate_foreground(cameras, frames: list[CameraFrame]) -> np.ndarray | None:
    """World point (3,) where the views' foreground centroids' rays meet, or None.

    None when fewer than two views see a blob.

    With three or more rays, the one that passes furthest from the others' meeting point is
    dropped if it misses it by more than OUTLIER_RAY (an occluder or a second person in one
    view).
    """
    found_origins: list[np.ndarray] = []
    found_dirs: list[np.ndarray] = []
    for cam, frame in zip(cameras, frames):
        px = blob_centroid(frame)
        if px is not None:
            found_origins.append(cam.center)
            found_dirs.append(cam.backproject(px[None])[0])
    if len(found_origins) < 2:
        return None
    origins, dirs = np.array(found_origins), np.array(found_dirs)
    point = _meet(origins, dirs)
    if len(origins) >= 3:
        miss = []
        for k in range(len(origins)):
            keep = np.arange(len(origins)) != k
            p = _meet(origins[keep], dirs[keep])
            miss.append(_distance(p, origins[k], dirs[k]))
        worst = int(np.argmax(miss))
        if miss[worst] > OUTLIER_RAY:
            keep = np.arange(len(origins)) != worst
            point = _meet(origins[keep], dirs[keep])
    return point


class LossMonitor:
    """Per-frame loss state of one tracker.

    Per-frame loss state of one tracker: decides, from the support, whether the
    person is lost, and when to re-spread.
    """

    def __init__(self, config: RecoveryConfig):
        config.validate()
        self.config = config
        self.status = "tracking"
        self.lost_at: int | None = None
        self.since_spread = 0
        self.boost_left = 0  # frames of widened prior noise still to come
        self.losses = 0
        self.recoveries = 0
        self.history: deque = deque(maxlen=config.history)

    def remember(self, support: np.ndarray) -> None:
        """Add a tracked frame's support (the first frame's: the known pose's) to the reference."""
        self.history.append(np.asarray(support, float))

    @property
    def reference(self) -> np.ndarray | None:
        if not self.history:
            return None
        with warnings.catch_warnings():  # a view without any visible limb so far: NaN, no warning
            warnings.simplefilter("ignore", RuntimeWarning)
            return np.nanmedian(np.array(self.history), axis=0)

    def lost_views(self, support: np.ndarray) -> np.ndarray:
        """The views that have lost the body.

        (C,) bool: the views whose support is below loss_support times their reference
        (a view that sees no limb counts as lost; one without a reference never does).
        """
        ref = self.reference
        s = np.nan_to_num(np.asarray(support, float), nan=0.0)
        if ref is None:
            return np.zeros(s.shape, bool)
        return np.isfinite(ref) & (ref > 0) & (s < self.config.loss_support * np.nan_to_num(ref))

    def update(self, frame_index: int, support: np.ndarray) -> str:
        """The event of this frame ("lost", "recovered" or ""), updating the status."""
        views = self.lost_views(support)
        ref = self.reference
        n = int(np.sum(np.isfinite(ref) & (ref > 0))) if ref is not None else 0
        lost = n > 0 and int(views.sum()) * 2 > n
        found = n > 0 and int(views.sum()) * 2 <= n
        if self.status == "tracking" and not lost:
            self.remember(support)
        if self.status == "tracking" and lost:
            self.status, self.lost_at, self.since_spread = "lost", frame_index, 0
            self.losses += 1
            return "lost"
        if self.status == "lost" and found:
            self.status = "tracking"
            self.recoveries += 1
            return "recovered"
        return ""

    def due(self) -> bool:
        """Whether a lost tracker should re-spread (now, then every ``frames`` frames)."""
        return self.status == "lost" and self.since_spread % self.config.frames == 0


def respread(
    filter_,
    model,
    state: np.ndarray,
    target: np.ndarray,
    config: RecoveryConfig,
    rng: np.random.Generator,
) -> np.ndarray:
    """Re-spread part of the particles around the foreground.

    Move a random ``spread_fraction`` of ``filter_``'s particles around ``target`` (root x,
    y), keeping ``state``'s height, rotation and joints with wide noise; their velocity
    is zero.  Returns the indices moved.
    """
    n = filter_.n
    k = max(1, int(round(config.spread_fraction * n)))
    idx = rng.choice(n, size=k, replace=False)
    s = np.repeat(np.asarray(state, float)[None], k, axis=0)
    ix, iy = model.dof_index("x"), model.dof_index("y")
    s[:, ix], s[:, iy] = target[0], target[1]
    noise = np.where(model.is_angle, config.spread_angle, 0.0)
    noise[[ix, iy]] = config.spread_position
    for name in ("pitch", "roll"):
        if name in model.dof_names:
            noise[model.dof_index(name)] = 0.3 * config.spread_angle
    if "z" in model.dof_names:
        noise[model.dof_index("z")] = 0.03
    s = model.clip(s + rng.standard_normal(s.shape) * noise)
    filter_.states[idx] = s
    filter_.previous[idx] = s
    filter_.log_weights = np.full(n, -np.log(n))
    return idx
