# SPDX-License-Identifier: BSD-3-Clause
"""Automatic initialisation: the first pose found from the foreground alone.

Automatic initialisation (the thesis's future work, §5.1): the first pose from the
foreground, without a hand-made or keypoint-detected initial pose.

1. **Where and how tall.**  Each view's foreground (the frame against its background,
   :func:`shape.foreground`) is carved into a 3D visual hull: voxels of ``VOXEL`` metres in
   a box around the point where the views' foreground centroids' rays meet (as the loss
   recovery finds the person), kept where they fall on foreground in every view that sees
   them (at least two).  The hull's largest connected part is the person: its lowest
   voxels are the floor, its height the stature, the mean of its voxels at pelvis height
   the body's position.
2. **Which way.**  Where later frames are given and the hull's waist moves more than
   ``TRAVEL`` metres by one of them (the nearest that does, and the later hull is as
   tall: a poor foreground breaks hulls), the person faces the way they move (walking
   forwards).  The offline ``track`` and the node give the frames ``TRAVEL_FRAMES`` and
   ``LONG_TRAVEL_FRAMES`` later (for a person who moves slowly, or a camera at a high
   frame rate: docs/experiments/auto-start.md, *Automatic initialisation*); the node
   holds its sets only until the first where the person has moved enough by then.
   Otherwise the standing template is scored at ``YAWS`` headings by its silhouettes'
   overlap with the foreground (the hull's own cross-section is no guide with three or
   four views, which carve it as much as the body does); front and back look alike, so
   the feet decide (they reach further forward of the shins than back:
   :func:`feet_forward`), else the heading and its opposite are both searched.
3. **The pose.**  From each candidate, a standing pose of a body of that stature, a wide
   annealed search on the first frame: the particle filter with the tracker's likelihood
   (edge, background and coverage), its particles spread widely (``SPREAD``) and its
   noise narrowed round by round over ``ROUNDS`` rounds, ``RESTARTS`` times with other
   seeds.  Of the searches, the one whose model silhouette overlaps the foreground best
   (intersection over union, mean over views) wins (a better overlap came with a better
   pose on a synthetic walk; docs/experiments/auto-start.md, *Twenty-four search rounds,
   and thighs hanging*), among those that stand (both feet near the floor,
   :func:`feet_grounded`, and both thighs hanging, :func:`thighs_hanging`) where any
   does.

It starts from an upright person, standing or walking, feet near the floor, thighs
within ``THIGH_TILT`` of the vertical, arms below the shoulders, alone in the
foreground, with a background image per camera.  It does not start from a person
lying, sitting, bent over, reaching up or with a knee raised, nor with a second person
or a large moving object in the foreground.  A person standing still and
symmetric is ambiguous front to back (the silhouettes agree); the search then keeps
whichever scored better.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from .background import person_masks
from .body import ANKLE_HEIGHT, JOINT_NAMES, BodyShape, build_model
from .camera import Camera
from .errors import InputError
from .shape import foreground

VOXEL = 0.03  # metres
HALF_BOX = (1.3, 1.3, 1.4)  # half extents of the hull's box around the centroid point, metres
TRAVEL = 0.15  # metres the hull must move to give the facing direction
STAY = 0.5  # metres: a person whose foreground moves less, at the median, stays in place
STAY_FRAMES = 25  # frames sampled over a sequence to tell whether the person stays in place
# seconds held sets must span to tell whether the person stays (the node's background_sets):
# a walker leaves STAY within about a second, and a held second of walking can look like
# staying
STAY_SPAN = 2.0
WAIST = (0.50, 0.58)  # fractions of the height: the hull's position (above the hanging hands)
FEET, SHINS = 0.04, (0.12, 0.22)  # fractions of the height: feet and shins
FOOT_REACH, FOOT_SHIFT = 0.3, 0.02  # metres
YAWS = 24  # headings the standing template is scored at when the person does not walk
SPREAD = 0.35  # radians, the first round's spread of the joint angles
ROUNDS = 24  # search rounds on the first frame (each an annealed filter step)
AUTO = "auto"  # the initial pose setting that asks for this module (--init, initial_pose)
TRAVEL_FRAMES = 10  # the direction of travel: the hull's move over this many frames
LONG_TRAVEL_FRAMES = 20  # ... or this many, where the person moved less than TRAVEL by then
RESTARTS = 6  # searches per candidate (seeds), the best overlap kept
FOOT_LIFT = 0.35  # metres: a start's higher ankle at most this far above the hull's floor
THIGH_TILT = 45.0  # degrees: a start's thighs at most this far from hanging straight down
STATURE_RANGE = (1.2, 2.2)  # plausible statures, metres
Z_SIGMA = 0.004  # metres per round: the search's noise on the pelvis height
# the search's rounds carry this share of a particle's last move into the next (momentum
# over one frame's rounds, not motion; the tracker's own velocity is by model)
SEARCH_VELOCITY = 0.5


@dataclass
class Hull:
    points: np.ndarray  # (P, 3) voxel centres of the person's hull
    floor: float  # z of its lowest voxels
    top: float  # z of its highest

    @property
    def height(self) -> float:
        return self.top - self.floor

    def band(self, lo: float, hi: float) -> np.ndarray:
        """Voxels between fractions ``lo`` and ``hi`` of the height."""
        z = self.points[:, 2]
        return self.points[
            (z >= self.floor + lo * self.height) & (z <= self.floor + hi * self.height)
        ]


@dataclass
class AutoInit:
    joints: np.ndarray  # (15, 3) the initial pose found
    state: np.ndarray  # the model state
    model: object  # the body model it is a state of
    stature: float
    yaw: float
    score: float  # intersection over union of model and foreground, mean over views
    facing: str  # how the front was told from the back: "travel", "feet" or "search"
    hull: Hull

    @property
    def ground_height(self) -> float:
        """The lower ankle's height for the ground contact prior of a tracker started here.

        The hull's floor plus the ankle's height over the sole: the stature is measured
        from that floor, so the body of that stature stands on it.  Not the found pose's
        own lower ankle: where the hull reaches below the soles (its cone under a foot,
        down to z = 0), the stature is too tall by as much, and a floor at the soles
        would hold that body up by as much again.
        """
        return self.hull.floor + ANKLE_HEIGHT * self.stature


def solid(mask: np.ndarray, close_px: int | None = None, dilate_px: int = 1) -> np.ndarray:
    """Close a foreground mask, fill its holes and widen it, ready for carving the hull.

    A foreground mask closed, its holes filled (clothes of the scene's colour inside
    the outline) and widened by ``dilate_px`` (calibration error): one view's hole
    would otherwise carve a hole through the hull.
    """
    m8 = mask.astype(np.uint8)
    if close_px is None:  # gaps of a neck's or a belt's size, in the image's scale
        close_px = max(3, int(round(0.02 * m8.shape[0])))
    k = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * close_px + 1, 2 * close_px + 1))
    m = cv2.morphologyEx(m8, cv2.MORPH_CLOSE, k)
    contours, _ = cv2.findContours(m, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    cv2.drawContours(m, contours, -1, 1, thickness=cv2.FILLED)
    if dilate_px > 0:
        m = cv2.dilate(m, cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * dilate_px + 1,) * 2))
    return m.astype(bool)


def _ray_meet(cameras, masks) -> np.ndarray | None:
    origins, dirs = [], []
    for cam, m in zip(cameras, masks):
        ys, xs = np.nonzero(m)
        if xs.size < 50:
            continue
        origins.append(cam.center)
        dirs.append(cam.backproject(np.array([[xs.mean(), ys.mean()]]))[0])
    if len(origins) < 2:
        return None
    a, b = np.zeros((3, 3)), np.zeros(3)
    for o, d in zip(origins, dirs):
        p = np.eye(3) - np.outer(d, d)
        a += p
        b += p @ o
    return np.linalg.lstsq(a, b, rcond=None)[0]


def visual_hull(
    cameras: list[Camera],
    masks: list[np.ndarray],
    centre: np.ndarray | None = None,
    voxel: float = VOXEL,
) -> Hull:
    """The person's hull from foreground masks (see the module docstring)."""
    from scipy import ndimage

    if centre is None:
        centre = _ray_meet(cameras, masks)
        if centre is None:
            raise InputError("auto initialisation: fewer than two views see any foreground")
    axes = [np.arange(c - h, c + h + 1e-9, voxel) for c, h in zip(centre, HALF_BOX)]
    gx, gy, gz = np.meshgrid(*axes, indexing="ij")
    pts = np.stack([gx.ravel(), gy.ravel(), gz.ravel()], axis=1)
    votes = np.zeros(len(pts), int)
    seen = np.zeros(len(pts), int)
    for cam, m in zip(cameras, masks):
        inside = np.zeros(len(pts), bool)
        front = cam.depth(pts) > 0
        px = np.full((len(pts), 2), -1.0)
        px[front] = cam.project(pts[front])
        u, v = np.round(px[:, 0]).astype(int), np.round(px[:, 1]).astype(int)
        inside = front & (u >= 0) & (u < m.shape[1]) & (v >= 0) & (v < m.shape[0])
        seen += inside
        votes[inside] += m[v[inside], u[inside]]
    # on foreground in every view that sees it, but one where three or more do (a view
    # whose foreground misses a band of the person, clothes of the wall's colour, would
    # cut the hull in two)
    occupied = (seen >= 2) & (votes >= seen - (seen >= 3))
    grid = occupied.reshape(gx.shape)
    labels, n = ndimage.label(grid)
    if n == 0:
        raise InputError(
            "auto initialisation: the views' foregrounds share no volume (no person found)"
        )
    # the person is the tallest part (a shadow on the floor is flat)
    index = np.arange(1, n + 1)
    tall = ndimage.maximum(gz, labels, index=index) - ndimage.minimum(gz, labels, index=index)
    person = labels == 1 + int(np.argmax(tall))
    p = pts[person.ravel()]
    # the floor: the world's z = 0, or the hull's lowest point where that is higher (a
    # treadmill, a stage); shadows reach below the feet
    return Hull(points=p, floor=max(0.0, float(p[:, 2].min())), top=float(p[:, 2].max()))


def hull_yaw(hull: Hull) -> float:
    """Return the yaw of the body's forward axis from the hull's chest-height cross-section.

    Yaw (radians) of the body's forward axis, up to pi: normal to the widest
    horizontal direction of the chest-height cross-section.
    """
    band = hull.band(0.60, 0.72)
    if len(band) < 10:
        band = hull.points
    xy = band[:, :2] - band[:, :2].mean(axis=0)
    _, vecs = np.linalg.eigh(xy.T @ xy)
    across = vecs[:, 1]  # largest eigenvalue: shoulder to shoulder
    forward = np.array([across[1], -across[0]])
    return float(np.arctan2(forward[1], forward[0]))


def feet_forward(hull: Hull) -> np.ndarray | None:
    """Return the horizontal direction the feet point in, or None when they do not tell.

    Horizontal direction (2,) the feet point in, or None when they do not tell: the
    feet reach further forward of the ankles than back, so the centroid of the hull's
    lowest ``FEET`` of its height, within ``FOOT_REACH`` of the shins, lies in front of
    the shins' centroid (by ``FOOT_SHIFT`` at least).
    """
    shins = hull.band(*SHINS)
    feet = hull.band(0.0, FEET)
    if len(shins) < 10 or len(feet) < 10:
        return None
    c = shins[:, :2].mean(axis=0)
    feet = feet[np.linalg.norm(feet[:, :2] - c, axis=1) < FOOT_REACH]
    if len(feet) < 10:
        return None
    d = feet[:, :2].mean(axis=0) - c
    return d / np.linalg.norm(d) if np.linalg.norm(d) > FOOT_SHIFT else None


def silhouette_iou(model, state, cameras, masks) -> float:
    """Mean over views of intersection / union of the model's silhouette and the foreground."""
    out = []
    for cam, m in zip(cameras, masks):
        sil = person_masks(model, np.asarray(state)[None], cam, 1.0, 0.0, extremities=True)[0]
        union = np.logical_or(sil, m).sum()
        out.append(np.logical_and(sil, m).sum() / union if union else 0.0)
    return float(np.mean(out))


def feet_grounded(model, state, hull: Hull) -> bool:
    """Whether both ankles of ``state`` are within ``FOOT_LIFT`` of the hull's floor.

    The start assumes feet near the floor (a person standing or walking: a swinging foot
    is lifted well under ``FOOT_LIFT``).  A search that lifts a leg far off the floor
    has put it where the foreground is not the person's leg: a ghost in the background,
    or the other leg's place.  Models without ankles pass.
    """
    ankles = [JOINT_NAMES.index(n) for n in ("right_ankle", "left_ankle") if n in model.keypoints]
    if not ankles:
        return True
    z = model.joint_positions(np.asarray(state)[None])[0][ankles, 2]
    return bool(np.all(z - hull.floor <= FOOT_LIFT))


def thighs_hanging(model, state) -> bool:
    """Whether both thighs of ``state`` are within ``THIGH_TILT`` degrees of straight down.

    The start assumes a person standing or walking, whose thighs swing well within
    ``THIGH_TILT`` of the vertical.  A search that raises a thigh further (the knee
    folded up in front, as if sitting) has fitted the leg to what is not the person's leg:
    a ghost of the hips or shorts left in the background.  Models without thighs pass.
    """
    pairs = [
        (JOINT_NAMES.index(f"{s}_hip"), JOINT_NAMES.index(f"{s}_knee"))
        for s in ("right", "left")
        if f"{s}_hip" in model.keypoints and f"{s}_knee" in model.keypoints
    ]
    if not pairs:
        return True
    j = model.joint_positions(np.asarray(state)[None])[0]
    thighs = np.array([j[knee] - j[hip] for hip, knee in pairs])
    down = -thighs[:, 2] / np.maximum(np.linalg.norm(thighs, axis=1), 1e-9)
    return bool(np.all(down >= np.cos(np.radians(THIGH_TILT))))


def _standing_state(model, hull: Hull, yaw: float) -> np.ndarray:
    s = model.neutral_state()  # z: the pelvis of a person standing on z = 0
    centre = hull.band(*WAIST)
    xy = centre[:, :2].mean(axis=0) if len(centre) else hull.points[:, :2].mean(axis=0)
    s[model.dof_index("x")], s[model.dof_index("y")] = xy
    s[model.dof_index("z")] += hull.floor
    s[model.dof_index("yaw")] = yaw
    for side in ("right", "left"):  # arms a little away from the body, as a person stands
        name = f"{side}_shoulder_abduction"
        if name in model.dof_names:
            s[model.dof_index(name)] = 0.15
    return model.clip(s)


def _search(
    model_name: str, joints: np.ndarray, cameras, images, backgrounds, config, rounds: int
):
    """A wide annealed search on one frame from ``joints``: (model, state)."""
    from dataclasses import replace

    from .recovery import RecoveryConfig
    from .tracker import Tracker

    # the pelvis height is the hull's (floor plus the template's legs): searched freely, a
    # crouch with bent knees fits the silhouettes about as well (and sits too low); the
    # prior's adaptive noise and stance foot are off: the rounds search one frame, there
    # is no motion to follow
    prior = replace(
        config.prior,
        sigmas={**config.prior.sigmas, "z": Z_SIGMA},
        adapt_gain=0.0,
        stance_share=0.0,
        velocity=SEARCH_VELOCITY,
    )
    cfg = replace(
        config,
        model=model_name,
        measurements=("edge", "background", "coverage"),
        prior=prior,
        recovery=RecoveryConfig(enabled=False),
        shape="stature",
        temper=1.0,
        target_ess=0.0,
        islands=1,  # one pose: the mean of islands on different poses is none of them
        # the rigid torso: searched freely on one frame's silhouettes, a spine's bend
        # trades with the pelvis's pitch and the hips', and holding it straight still
        # starts worse (docs/experiments/spine.md, *A spine for the full model*); the
        # tracker fits its own body, spine and all, to the joints found and bends it from
        # the first frame on
        spine=False,
    )
    tr = Tracker(cfg, cameras, joints, backgrounds, init_source="the foreground hull")
    frames = tr.frames(images)
    model, f = tr.model, tr.filter
    spread = np.where(model.is_angle, SPREAD, 0.05)
    spread[model.dof_index("z")] = 0.01
    for name in ("yaw",):
        spread[model.dof_index(name)] = 0.3
    for name in ("pitch", "roll"):
        spread[model.dof_index(name)] = 0.1
    f.initialise(tr.initial_state, spread=spread)
    for r in range(rounds):
        f.prior.scale = max(4.0 * 0.7**r, 1.0)
        est = f.step(lambda states, layer: tr.log_likelihood(states, frames, layer))
    f.prior.scale = 1.0
    return tr.model, est.mean


def _travel(hull: Hull, cameras, images, backgrounds, threshold: float) -> np.ndarray:
    """The hull's waist move (2,) in metres from ``hull`` to the hull of ``images``.

    Zero where the later hull cannot be carved or is not as tall (a hull broken by a
    poor foreground moves without the person).
    """
    masks = [
        solid(foreground(np.asarray(i), np.asarray(b), threshold))
        for i, b in zip(images, backgrounds)
    ]
    try:
        then = visual_hull(cameras, masks, centre=None)
    except InputError:
        return np.zeros(2)
    if abs(then.height - hull.height) > 0.1 * hull.height:
        return np.zeros(2)
    return then.band(*WAIST)[:, :2].mean(axis=0) - hull.band(*WAIST)[:, :2].mean(axis=0)


def has_travelled(cameras, images, later_images, backgrounds, threshold: float) -> bool:
    """Whether the person's hull moved more than ``TRAVEL`` from ``images`` to ``later_images``.

    False where the first hull cannot be carved (no person found yet) or the later one is
    not as tall.  The node asks this of its first and 11th sets to know whether it must
    hold sets until the ``LONG_TRAVEL_FRAMES``-th for the direction of travel.
    """
    masks = [
        solid(foreground(np.asarray(i), np.asarray(b), threshold))
        for i, b in zip(images, backgrounds)
    ]
    try:
        hull = visual_hull(cameras, masks)
    except InputError:
        return False
    moved = _travel(hull, cameras, later_images, backgrounds, threshold)
    return bool(np.linalg.norm(moved) > TRAVEL)


def foreground_moves(cameras, images, later_sets, backgrounds, threshold: float) -> np.ndarray:
    """(K,) metres: how far the foreground's centre moved from ``images`` to each later set.

    The centre is where the rays through the views' foreground centroids meet (each
    view's foreground closed and filled, :func:`solid`); the move is horizontal.  NaN
    where fewer than two views of a set see any foreground.
    """

    def centre(imgs):
        masks = [
            solid(foreground(np.asarray(i), np.asarray(b), threshold))
            for i, b in zip(imgs, backgrounds)
        ]
        return _ray_meet(cameras, masks)

    first = centre(images)
    moves = np.full(len(later_sets), np.nan)
    if first is None:
        return moves
    for k, imgs in enumerate(later_sets):
        c = centre(imgs)
        if c is not None:
            moves[k] = float(np.linalg.norm((c - first)[:2]))
    return moves


def stays_in_place(moves: np.ndarray) -> bool:
    """Whether the person stays in place, given :func:`foreground_moves` over a sequence.

    True when, in more than half of the sets that see the person, the foreground's centre
    is within ``STAY`` of where it was (a treadmill, a balance test: the temporal median
    then shows the person, GHOSTS in tracker.py).  A walker leaves that circle within
    half a second.
    """
    seen = moves[np.isfinite(moves)]
    return bool(seen.size > 0 and np.median(seen) < STAY)


def person_stays(cameras, images, later_sets, backgrounds, threshold: float) -> tuple[bool, str]:
    """Whether the person stays in place from ``images`` over ``later_sets``, and the move.

    :func:`stays_in_place` over :func:`foreground_moves`; the second value is the median
    move in words ("0.32 m", or "not seen" where no later set sees the person).
    """
    moves = foreground_moves(cameras, images, later_sets, backgrounds, threshold)
    seen = moves[np.isfinite(moves)]
    return stays_in_place(moves), (f"{np.median(seen):.2f} m" if seen.size else "not seen")


def held_ghost(
    ghost: str, cameras, sets, span: float, backgrounds, threshold: float
) -> tuple[str, str]:
    """The ``ghost`` setting for backgrounds estimated from held ``sets``, and why.

    ``auto`` becomes ``person`` where the person stays in place over the sets
    (:func:`person_stays` from the first to ``STAY_FRAMES`` sampled others), else
    ``background``; sets spanning under ``STAY_SPAN`` seconds (``span``) cannot tell a
    walker from a person who stays, and take ``background``.  A setting other than
    ``auto`` is kept.  (The tracker node's ``background_sets``.)
    """
    from .background import sample_frames

    if ghost != "auto":
        return ghost, "as set"
    if span < STAY_SPAN:
        return "background", (
            f"the held sets span {span:.2f} s, under {STAY_SPAN:g} s: too short to tell "
            "whether the person stays in place"
        )
    later = [sets[k] for k in sample_frames(len(sets), STAY_FRAMES) if k]
    stays, moved = person_stays(cameras, sets[0], later, backgrounds, threshold)
    return ("person" if stays else "background"), (
        f"the person's foreground moved {moved} from the first held set at the median of "
        f"{len(later)} sampled sets, {STAY} m or more is travel"
    )


def auto_initialise(
    cameras: list[Camera],
    images: list,
    backgrounds: list,
    *,
    model: str = "full",
    later: list | None = None,
    config=None,
    threshold: float | None = None,
    rounds: int = ROUNDS,
    restarts: int = RESTARTS,
) -> AutoInit:
    """Find the initial pose, stature and heading of the person from the foreground.

    The initial pose from the foreground of ``images`` (one per camera); ``later``: later
    sets of images, nearest first, for the direction of travel (the first set by which
    the hull moved more than ``TRAVEL`` gives it).  ``config``: the tracker's
    :class:`~body_tracker.tracker.TrackerConfig` (particles, layers, seed, limits).
    """
    from dataclasses import replace

    from .tracker import TrackerConfig

    config = config or TrackerConfig(model=model)
    thr = config.background_threshold if threshold is None else threshold
    masks = [foreground(np.asarray(i), np.asarray(b), thr) for i, b in zip(images, backgrounds)]
    hull = visual_hull(cameras, [solid(m) for m in masks])
    stature = float(np.clip(hull.height, *STATURE_RANGE))
    yaw0 = hull_yaw(hull)
    template = build_model(model, BodyShape.from_stature(stature), limits=config.joint_limits)
    facing, candidates = "search", None
    for images_then in later or []:
        moved = _travel(hull, cameras, images_then, backgrounds, thr)
        if np.linalg.norm(moved) > TRAVEL:
            candidates = [float(np.arctan2(moved[1], moved[0]))]
            facing = "travel"
            break
    if candidates is None:
        # the standing template's overlap at YAWS headings picks the axis; front and back
        # look alike, so both are searched
        yaws = yaw0 + np.arange(YAWS) * 2 * np.pi / YAWS
        scores = [
            silhouette_iou(template, _standing_state(template, hull, y), cameras, masks)
            for y in yaws
        ]
        best_yaw = float(yaws[int(np.argmax(scores))])
        candidates = [best_yaw, best_yaw + np.pi]
        toes = feet_forward(hull)
        if toes is not None:
            forward = np.array([np.cos(best_yaw), np.sin(best_yaw)])
            candidates = [best_yaw if toes @ forward > 0 else best_yaw + np.pi]
            facing = "feet"
    best = None
    for yaw in candidates:
        yaw = float(np.arctan2(np.sin(yaw), np.cos(yaw)))
        guess = template.joint_positions(_standing_state(template, hull, yaw)[None])[0]
        for r in range(restarts):
            cfg = replace(config, seed=config.seed + r)
            m, state = _search(model, guess, cameras, images, backgrounds, cfg, rounds)
            score = silhouette_iou(m, state, cameras, masks)
            standing = feet_grounded(m, state, hull) and thighs_hanging(m, state)
            if best is None or (standing, score) > best[:2]:
                best = (standing, score, m, state, yaw)
    if best is None:
        raise ValueError(
            f"no initial pose was searched (restarts={restarts}; at least 1 is needed)"
        )
    _, score, m, state, yaw = best
    return AutoInit(
        joints=m.joint_positions(state[None])[0],
        state=state,
        model=m,
        stature=stature,
        yaw=yaw,
        score=score,
        facing=facing,
        hull=hull,
    )
