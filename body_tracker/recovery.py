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

A limb can be lost while the body is not: an arm left hanging inside the torso's
silhouette while the person raises it costs little (the background measurement only
asks whether a limb lies on foreground, and the torso is foreground), and the raised
arm's foreground, explained by no limb, costs nothing, so diffusion never brings the
arm back.  The **limb search** (``limb_search``: ``arms``; ``limbs``, the legs too;
``auto``, by model: the full model's arms) looks for such a limb before each frame's
step.  Per chain (LIMB_CHAINS: an arm or leg, or its lower limb alone, turned and bent
about the upper one), SEARCH_CANDIDATES poses are drawn uniformly within the joint
limits, the rest of the body at the last estimate, and scored by the share of their
axis samples on the foreground that the rest of the body (widened) leaves unexplained,
averaged over the views.  Where the best scores SEARCH_GAIN above the estimate's own,
SEARCH_SHARE of the particles (resampled first) take one of the SEARCH_TOP best poses
for that chain, and the frame's likelihood decides whether they stay.  It cannot see a
limb the person holds against the body (the widened torso or thigh explains it), nor
one whose foreground the background misses.  Each chain moved is reported
(``searched`` in the estimate, the offline log and ``--diagnostics``).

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

from .background import person_masks
from .errors import InputError
from .measurements import CameraFrame, measure
from .projection import Sampling, project_limbs
from .resampling import resample
from .settings import check_config, default

STATUSES = ("tracking", "lost")
LIMB_SEARCHES = ("off", "arms", "limbs")  # the limb search's chains: none, the arms, all
LIMB_CHAINS = {  # chain -> (its limbs, the prefixes of its degrees of freedom)
    "right_arm": (("right_upper_arm", "right_forearm"), ("right_shoulder_", "right_elbow_")),
    "left_arm": (("left_upper_arm", "left_forearm"), ("left_shoulder_", "left_elbow_")),
    # the lower limb alone, turned about the upper one's axis and bent at its joint
    "right_forearm": (("right_forearm",), ("right_shoulder_rotation", "right_elbow_")),
    "left_forearm": (("left_forearm",), ("left_shoulder_rotation", "left_elbow_")),
    "right_leg": (("right_thigh", "right_calf"), ("right_hip_", "right_knee_")),
    "left_leg": (("left_thigh", "left_calf"), ("left_hip_", "left_knee_")),
    "right_calf": (("right_calf",), ("right_hip_rotation", "right_knee_")),
    "left_calf": (("left_calf",), ("left_hip_rotation", "left_knee_")),
}
ARMS = ("right_arm", "left_arm", "right_forearm", "left_forearm")
SEARCH_CANDIDATES = 300  # poses of a chain drawn per frame, uniform within the joint limits
SEARCH_SAMPLES = (0.2, 0.4, 0.6, 0.8, 1.0)  # points along each of the chain's axes
SEARCH_GAIN = 0.4  # share of the samples on unexplained foreground a drawn pose must add
SEARCH_TOP = 8  # the best drawn poses the moved particles take theirs from
SEARCH_SHARE = 0.2  # fraction of the particles moved, per chain found
SEARCH_NOISE = 0.1  # radians of noise around the drawn poses
FOREGROUND_LEVEL = 2  # pyramid level of the foreground blobs
MIN_BLOB = 30  # level-2 pixels: smaller blobs are noise
OUTLIER_RAY = 0.3  # metres: a view whose ray passes further from the others' point is left out


@dataclass
class RecoveryConfig:
    """Loss detection and recovery settings.

    Defaults and ranges in :mod:`body_tracker.settings`.
    """

    enabled: bool = default("recovery")
    limb_search: str = default("limb_search")  # LIMB_SEARCHES, or auto: by model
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


# -- a limb the estimate left: the limb search ---------------------------------------------
@dataclass
class FoundChain:
    """A chain (an arm or leg) whose drawn poses explain foreground its estimate leaves."""

    name: str
    dofs: np.ndarray  # (K,) indices of the chain's degrees of freedom
    states: np.ndarray  # (SEARCH_TOP, D): the estimate with the best drawn poses of the chain
    gain: float  # the best pose's share of samples on unexplained foreground, less the estimate's


def search_chains(kind: str) -> tuple[str, ...]:
    """The chains of a ``limb_search`` setting (LIMB_SEARCHES)."""
    if kind not in LIMB_SEARCHES:
        raise ValueError(f"limb_search: expected one of {', '.join(LIMB_SEARCHES)}, not {kind!r}")
    return {"off": (), "arms": ARMS, "limbs": tuple(LIMB_CHAINS)}[kind]


def unexplained_foreground(model, state, camera, foreground: np.ndarray, skip) -> np.ndarray:
    """(H, W) bool: the ``foreground`` (a level-FOREGROUND_LEVEL mask) the body leaves.

    The body (``state``; the limbs whose ``skip`` (L,) is True left out) is drawn widened
    (:func:`background.person_masks`' radii and margin), so that a model narrower than
    the person leaves no rim of unexplained foreground; small specks (a 2 px opening)
    are dropped.
    """
    body = person_masks(model, np.asarray(state)[None], camera, limbs=~np.asarray(skip))[0]
    h, w = foreground.shape
    body = cv2.resize(body.astype(np.uint8), (w, h), interpolation=cv2.INTER_AREA) > 0
    left = (foreground & ~body).astype(np.uint8)
    return cv2.morphologyEx(left, cv2.MORPH_OPEN, np.ones((2, 2), np.uint8)) > 0


def chain_scores(model, cameras, states, limbs, maps, level: int) -> np.ndarray:
    """(N,) mean over views of the share of the chain's axis samples on each view's map.

    ``limbs``: the chain's limb indices; ``maps``: per camera a level-``level`` bool map
    (unexplained foreground).  A view where the chain's first joint falls outside the image
    at ``states[0]`` (the estimate) is left out; NaN where none is left.
    """
    geom = model.limb_geometry(np.asarray(states, float))
    scale = float(2**level)
    per_view = []
    for cam, m in zip(cameras, maps):
        px = project_limbs(cam, geom).points_px(SEARCH_SAMPLES)[:, limbs]  # (N, 2, S, 2)
        q = np.rint((px + 0.5) / scale - 0.5)
        h, w = m.shape
        root = q[0, 0, 0]
        if not (np.all(np.isfinite(root)) and 0 <= root[0] < w and 0 <= root[1] < h):
            continue
        ok = np.all(np.isfinite(q), axis=-1)
        ok &= (q[..., 0] >= 0) & (q[..., 0] < w) & (q[..., 1] >= 0) & (q[..., 1] < h)
        qi = np.where(ok[..., None], q, 0).astype(np.int64)
        on = ok & m[qi[..., 1], qi[..., 0]]
        per_view.append(on.reshape(len(q), -1).mean(axis=1))
    if not per_view:
        return np.full(len(states), np.nan)
    return np.mean(per_view, axis=0)


def find_lost_chains(
    model, cameras, frames: list[CameraFrame], state, chains, rng: np.random.Generator
) -> list[FoundChain]:
    """The chains (arms, legs) whose estimate in ``state`` leaves foreground they could explain.

    For each chain of ``chains`` (LIMB_CHAINS names): SEARCH_CANDIDATES poses of the chain
    are drawn uniformly within the joint limits, the rest of the body kept at ``state``,
    and each is scored by the share of its axis samples on foreground that the rest of
    the body leaves unexplained (:func:`unexplained_foreground`), over the views.  A chain
    whose best drawn pose scores SEARCH_GAIN above the estimate's own is found: an arm
    the estimate left inside the torso while the person raised it, say.
    """
    state = np.asarray(state, float)
    found: list[FoundChain] = []
    foregrounds = None  # per camera, built when a chain is searched
    for name in chains:
        limb_names, prefixes = LIMB_CHAINS[name]
        if not all(n in model.limb_names for n in limb_names):
            continue
        dofs = np.array([i for i, n in enumerate(model.dof_names) if n.startswith(prefixes)])
        if not dofs.size:
            continue
        limbs = np.array([model.limb_names.index(n) for n in limb_names])
        skip = np.zeros(len(model.limb_names), bool)
        skip[limbs] = True
        if foregrounds is None:
            foregrounds = [fr.foreground_mask(FOREGROUND_LEVEL) for fr in frames]
        maps = [
            unexplained_foreground(model, state, cam, fg, skip)
            for cam, fg in zip(cameras, foregrounds)
        ]
        cand = np.repeat(state[None], SEARCH_CANDIDATES + 1, axis=0)
        cand[1:, dofs] = rng.uniform(
            model.low[dofs], model.high[dofs], (SEARCH_CANDIDATES, dofs.size)
        )
        score = chain_scores(model, cameras, cand, limbs, maps, FOREGROUND_LEVEL)
        if not np.isfinite(score[0]):
            continue
        order = 1 + np.argsort(-score[1:], kind="stable")[:SEARCH_TOP]
        gain = float(score[order[0]] - score[0])
        if gain >= SEARCH_GAIN:
            found.append(FoundChain(name=name, dofs=dofs, states=cand[order], gain=gain))
    return found


def move_to_chains(filter_, model, found: list[FoundChain], rng: np.random.Generator) -> None:
    """Move SEARCH_SHARE of the particles' chain to the poses found, per chain found.

    The particles are resampled first (by their weights, as the next step would), so the
    moved ones keep the body the filter believes in; the moved chains get SEARCH_NOISE
    and no velocity.  The next step's likelihood decides whether they stay.
    """
    if not found:
        return
    n = filter_.n
    idx = resample("systematic", filter_.weights, n, rng)
    filter_.states, filter_.previous = filter_.states[idx], filter_.previous[idx]
    filter_.log_weights = np.full(n, -np.log(n))
    k = max(1, int(round(SEARCH_SHARE * n)))
    for chain in found:
        moved = rng.choice(n, size=k, replace=False)
        pick = chain.states[rng.integers(len(chain.states), size=k)]
        s = filter_.states[moved].copy()
        s[:, chain.dofs] = pick[:, chain.dofs] + SEARCH_NOISE * rng.standard_normal(
            (k, chain.dofs.size)
        )
        s = model.clip(s)
        filter_.states[moved] = s
        filter_.previous[moved] = s
