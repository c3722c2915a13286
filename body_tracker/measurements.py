# SPDX-License-Identifier: BSD-3-Clause
"""The per-limb image measurements (thesis §2.2), each in [0, 1], larger = better.

Each measurement reads per-frame maps of one camera's image (a :class:`CameraFrame`)
at the samples that :mod:`body_tracker.projection` lays out, and gives, per particle
and limb, the mean over the limb's visible samples and whether any sample was
visible.  A limb with no visible sample has no measurement; the likelihood gives it
the median of recent ones (§2.1.3, §3.1.4).

The maps are built once per frame and camera, only over the image region the
particles can reach, and hold what does not depend on the particle; a sample then
reads its nearest level-0 pixel.  The thesis averages each measurement over the four
pyramid levels; here each level's map is brought to level-0 resolution by bilinear
interpolation (exactly what sampling level l at p / 2**l reads) and the levels are
averaged in the map:

- ``edge``: mean over the four levels of max over colour channels of the gradient
  steered across the silhouette line, |n . grad I| (divided by its bound kappa), on
  the silhouette samples.  The steering direction is quantised to
  ``ORIENTATIONS`` = 16 directions over 180 degrees (at most 5.6 degrees off: the
  response of a straight edge is then within 0.5 % of the exact one).
- ``ridge``: |steered second derivative| across the limb (max over channels, divided
  by its bound) over the interior, at the one pyramid level matched to the limb's
  width (Sidenbladh's scale rule), steered along the limb's normal with the same 16
  directions.
- ``background``: fraction of interior samples that differ from the background image
  by more than a threshold (max over channels of |I - B|, the difference interpolated
  at each level, then thresholded), averaged over the four levels; pixels a frame
  holds as the person's (``held``: where an estimated background still shows the
  person, see :mod:`body_tracker.tracker`) count as foreground at every level.
- ``template``: 1 - mean |I_t - I_t0| over colour channels and levels on the interior,
  where I_t0 is the same limb point, in the limb's (a, b) coordinates, in the first
  frame.

Beyond the thesis:

- ``coverage``: the fraction of the frame's foreground (pixels that differ from the
  background, found once per frame on a coarse pyramid level) that falls inside some
  limb of the particle.  ``background`` asks whether each limb lies on foreground; it
  cannot tell two legs stacked on one image leg, or a body that has slid up inside
  its own silhouette, from the truth.  ``coverage`` asks the converse question, whether
  the body explains the foreground, which makes the silhouette term two-sided (as in
  Deutscher, Blake and Reid, CVPR 2000).  It is one value per particle and camera,
  weighted like all limbs together.

What each assumes: edges, that the person's silhouette and limb outlines contrast with
what lies behind them; ridges, that a limb is lighter or darker than both its sides;
background and coverage, a background image of the empty scene taken under the same
light; template, that a limb looks as it did in the first frame.

Exposure (beyond the thesis; ``exposure="gain"``).  Real cameras change their gain
(auto exposure, clouds, a lamp) and their white balance while they run; the thesis's
background test then finds foreground everywhere and its template and edge values
shift.  With ``exposure="gain"`` every frame is brought back to the exposure of a
*reference* image of the same camera (its background image, or the first frame when
there is none) before the maps are built:

- colours (background, coverage, template) are divided by per-channel gains
  g_c = median of I_c / R_c over the pixels that are neither dark nor saturated in
  either image, re-estimated once over the pixels that then match the reference
  (the person, an occluder and other changed pixels are left out);
- gradients and second derivatives (edge, ridge) are divided by per-channel contrast
  ratios, the 90th percentile of the frame's gradient magnitude over that of the
  reference, on the whole image.

Assumed: the light changes the whole image by one gain per channel (exposure and white
balance; not a shadow or a lamp lighting one side), the changed pixels (person,
occluders) are less than half of the usable ones, and the static scene's texture, not
the person, makes most of the image's gradients.  A global gain then leaves every map,
and so every measurement, unchanged.  ``exposure="thesis"`` uses the frame as it is.

Notes on the thesis text:

- §2.2.3's prose says the count grows when image and background lie *within* the
  threshold of each other; its pseudocode (and its purpose, finding foreground)
  counts samples that differ by *more* than it.  We follow the pseudocode.
- The ridge pseudocode writes sigma = log4(3 * Max(0, -24 + 4.45 w)) without the +1
  of the formula above it; we use the formula, log4(3 s + 1), which is 0 for s = 0.
- Template matching's kappa "twice the maximal intensity" would confine the values
  to [0.5, 1]; the dynamic likelihood (mean = max, sigma from a quantile) is
  invariant to any such scale, so we use the maximal intensity and keep [0, 1].
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from functools import partial
import threading

import cv2
import numpy as np

from . import kernels
from .background import FOREGROUND_THRESHOLD, ColourGhost, differs
from .projection import (
    LimbProjection,
    Sampling,
    area_layout,
    edge_layout,
    fixed_layout,
    place,
    region,
)
from .pyramid import (
    EDGE_KAPPA,
    LEVELS,
    RIDGE_KAPPA,
    Pyramid,
    gradient,
    hessian,
    level_window,
    upsample,
)
from .timing import PhaseTimes, untimed

MEASUREMENTS = ("edge", "ridge", "background", "template", "coverage")
THESIS_MEASUREMENTS = MEASUREMENTS[:4]
ORIENTATIONS = 16
EXPOSURES = ("gain", "thesis")
EXPOSURE_LEVEL = 2  # pyramid level the gains and contrasts are estimated on
_DARK, _BRIGHT = 0.06, 0.97  # reference intensities usable for a gain (noise, saturation)
_MIN_PIXELS = 200


@dataclass(frozen=True)
class Measurement:
    """How one measurement is taken: on which samples, with what it needs."""

    name: str
    samples: str  # "edge" (silhouette lines), "area" (interior) or "foreground" (points)
    needs_background: bool = False
    per_limb: bool = True  # False: one value per particle and camera (weighted as all limbs)


TABLE = {
    m.name: m
    for m in (
        Measurement("edge", "edge"),
        Measurement("ridge", "area"),
        Measurement("background", "area", needs_background=True),
        Measurement("template", "area"),
        Measurement("coverage", "foreground", needs_background=True, per_limb=False),
    )
}
NEEDS_BACKGROUND = tuple(m.name for m in TABLE.values() if m.needs_background)


def _steering(second: bool) -> np.ndarray:
    """Weights that steer derivatives to every orientation.

    (terms, ORIENTATIONS) weights steering derivatives to each orientation's normal
    n = (cos a, sin a): first (Ix, Iy) -> n . grad I, second (Ixx, Iyy, Ixy) -> n^T H n.
    """
    a = np.arange(ORIENTATIONS) * np.pi / ORIENTATIONS
    c, s = np.cos(a), np.sin(a)
    return np.stack((c * c, s * s, 2.0 * c * s) if second else (c, s)).astype(np.float32)


def ridge_levels(width_px: np.ndarray, levels: int) -> np.ndarray:
    """Pyramid level of every limb's ridge measurement.

    Pyramid level per limb from its image width w (§2.2.2, after Sidenbladh):
    s = max(0, -24 + 4.45 w), level = log4(3 s + 1), rounded and clipped.
    """
    s = np.maximum(0.0, -24.0 + 4.45 * np.asarray(width_px, dtype=float))
    lv = np.log(3.0 * s + 1.0) / np.log(4.0)
    return np.clip(np.round(lv), 0, levels - 1).astype(int)


@dataclass(frozen=True)
class Exposure:
    """How a frame's exposure relates to its camera's reference image, per channel."""

    gain: np.ndarray  # (C,) frame / reference intensity
    contrast: np.ndarray  # (C,) frame / reference gradient scale

    @classmethod
    def identity(cls, channels: int) -> "Exposure":
        return cls(np.ones(channels, np.float32), np.ones(channels, np.float32))


def _gradient_scale(img: np.ndarray) -> np.ndarray:
    g = gradient(img)
    c = img.shape[2]
    mag = np.abs(g[..., :c]) + np.abs(g[..., c:])
    # per channel over a contiguous copy: numpy selects along a strided axis slowly
    return np.array([np.percentile(plane, 90) for plane in np.moveaxis(mag, -1, 0).reshape(c, -1)])


def estimate_gain(
    frame: Pyramid,
    reference: Pyramid,
    threshold: float = FOREGROUND_THRESHOLD,
    level: int = EXPOSURE_LEVEL,
) -> np.ndarray:
    """Per-channel gain (C,) of a frame against its reference (see the module docstring).

    A channel without enough usable pixels keeps gain 1.
    """
    lv = min(level, len(frame) - 1, len(reference) - 1)
    img, ref = frame.levels[lv], reference.levels[lv]
    n_ch = img.shape[2]
    # channel-major planes: the masks and medians below read each channel contiguously
    img_c = np.ascontiguousarray(np.moveaxis(img, -1, 0))
    ref_c = reference.memo(
        ("channel_planes", lv), lambda: np.ascontiguousarray(np.moveaxis(ref, -1, 0))
    )
    usable = (ref_c > _DARK) & (ref_c < _BRIGHT) & (img_c < _BRIGHT)
    ratio = img_c / np.maximum(ref_c, _DARK)
    gain = np.ones(n_ch, np.float32)

    def medians(mask):
        for c in range(n_ch):
            picked = ratio[c][mask[c]]
            if picked.size >= _MIN_PIXELS:
                gain[c] = np.median(picked)

    medians(usable)
    # once more over the pixels that match the reference at that gain: the person,
    # occluders and other changed pixels no longer pull the median
    same = np.abs(img_c / gain[:, None, None] - ref_c).max(axis=0) <= threshold
    medians(usable & same[None])
    return gain


def estimate_contrast(
    frame: Pyramid, reference: Pyramid, level: int = EXPOSURE_LEVEL
) -> np.ndarray:
    """Per-channel contrast (C,) of a frame against its reference: gradient scales' ratio."""
    lv = min(level, len(frame) - 1, len(reference) - 1)
    img, ref = frame.levels[lv], reference.levels[lv]
    s_img = _gradient_scale(img)
    s_ref = reference.memo(
        ("gradient_scale", lv), lambda: _gradient_scale(ref)
    )  # the reference stays
    contrast = np.where(s_ref > 1e-6, s_img / np.maximum(s_ref, 1e-6), 1.0)
    return np.where(contrast > 1e-3, contrast, 1.0).astype(np.float32)


def estimate_exposure(
    frame: Pyramid,
    reference: Pyramid,
    threshold: float = FOREGROUND_THRESHOLD,
    level: int = EXPOSURE_LEVEL,
) -> Exposure:
    """Gain and contrast of a frame against its reference (estimate_gain, estimate_contrast)."""
    return Exposure(
        estimate_gain(frame, reference, threshold, level),
        estimate_contrast(frame, reference, level),
    )


class CameraFrame:
    """One camera's image of one frame, as the measurements read it.

    One camera's image of one frame as the measurements read it: its pyramid, the
    background's, and maps over a region of level-0 pixels, built on first use and
    rebuilt over a larger region when particles reach beyond it.

    ``exposure`` "gain" brings the frame to the exposure of ``reference`` (default: the
    background; none: the frame itself) before any map is built; "thesis" uses it as it is.
    """

    def __init__(
        self,
        pyramid: Pyramid,
        background: Pyramid | None = None,
        threshold: float = FOREGROUND_THRESHOLD,
        exposure: str = "thesis",
        reference: Pyramid | None = None,
        held: np.ndarray | None = None,
        ghost: ColourGhost | None = None,
    ):
        if exposure not in EXPOSURES:
            raise ValueError(
                f"unknown exposure {exposure!r}; expected one of {', '.join(EXPOSURES)}"
            )
        self.pyramid = pyramid
        self.background = background
        self.threshold = float(threshold)
        self.exposure_mode = exposure
        self.reference = reference if reference is not None else background
        # (H, W) bool or None: pixels that count as foreground whatever the background says
        # (where an estimated background holds the person who stood there: tracker.GHOSTS)
        self.held = held
        # where an estimated background shows the person: foreground by colour there
        # (background.colour_ghost; tracker.GHOSTS)
        self.ghost = ghost
        self._exposure: dict[str, np.ndarray] = {}  # "gain", "contrast": estimated on first use
        self._exposure_lock = threading.Lock()  # map tasks of one frame run in several threads
        self._box: tuple[int, int, int, int] | None = None  # (x0, y0, x1, y1) inclusive
        self._maps: dict = {}
        self._points: np.ndarray | None = None

    @property
    def exposure(self) -> Exposure:
        """The frame's gain and contrast against the reference (identity for "thesis")."""
        return Exposure(self._estimate("gain"), self._estimate("contrast"))

    def _estimate(self, what: str) -> np.ndarray:
        """The frame's gain or contrast (C,), each estimated once, when first asked for."""
        with self._exposure_lock:
            if what not in self._exposure:
                if self.exposure_mode == "thesis" or self.reference is None:
                    v = np.ones(self.pyramid.channels, np.float32)
                elif what == "gain":
                    v = estimate_gain(self.pyramid, self.reference, self.threshold)
                else:
                    v = estimate_contrast(self.pyramid, self.reference)
                self._exposure[what] = v
            return self._exposure[what]

    def _inverse(self, what: str):
        """Per-channel factors (C,) that undo the frame's gain or contrast, or None."""
        if self.exposure_mode == "thesis":
            return None
        v = self._estimate(what)
        return None if np.all(v == 1.0) else (1.0 / v).astype(np.float32)

    @property
    def shape(self) -> tuple[int, int]:
        return self.pyramid.shape

    PAD = 16  # level-0 pixels added around a region: a later annealing layer rarely reaches beyond

    def cover(self, box: tuple) -> None:
        """Make the maps hold ``box``.

        Make the maps hold ``box``; keep them if they already do, else rebuild them over
        the union with the old region, widened by PAD.
        """
        if self._box is not None:
            x0, y0, x1, y1 = self._box
            if box[0] >= x0 and box[1] >= y0 and box[2] <= x1 and box[3] <= y1:
                return
            box = (min(box[0], x0), min(box[1], y0), max(box[2], x1), max(box[3], y1))
        h, w = self.pyramid.shape
        self._box = (
            max(int(box[0]) - self.PAD, 0),
            max(int(box[1]) - self.PAD, 0),
            min(int(box[2]) + self.PAD, w - 1),
            min(int(box[3]) + self.PAD, h - 1),
        )
        self._maps.clear()

    @property
    def box(self) -> tuple[int, int, int, int]:
        """The region the maps hold: level-0 pixels (x0, y0, x1, y1), inclusive."""
        if self._box is None:
            raise RuntimeError("no region yet: cover() a box first")
        return self._box

    @property
    def region_size(self) -> tuple[int, int]:
        x0, y0, x1, y1 = self.box
        return x1 - x0 + 1, y1 - y0 + 1

    def map(self, name: str, level: int = 0) -> np.ndarray:
        key = (name, level)
        if key not in self._maps:
            self._maps[key] = np.ascontiguousarray(_BUILDERS[name](self, level), np.float32)
        return self._maps[key]

    def _levels(self, pyramid: Pyramid, op=None, levels=None, scale=None):
        """Windows of every pyramid level over the current box.

        Per level: (window origin, op(window of the level, times ``scale`` per channel))
        for the current box.
        """
        for lv in range(len(pyramid)) if levels is None else levels:
            img = pyramid.levels[lv]
            x0, y0, x1, y1 = level_window(img.shape, lv, self.box)
            part = img[y0:y1, x0:x1]
            if scale is not None:
                part = part * scale
            yield lv, (x0, y0), (part if op is None else op(part))

    def _edge(self, _level):
        steer = _steering(second=False)
        scale = np.float32(1.0 / (EDGE_KAPPA * len(self.pyramid)))
        inverse = self._inverse("contrast")
        channels = np.ones(self.pyramid.channels, np.float32) if inverse is None else inverse
        # coarse to fine: each level's steered map plus the coarser ones brought to its grid;
        # a level's map covers its whole window (the finer level's bilinear reads need its
        # border pixels), level 0's the box only
        total: np.ndarray | None = None
        origin: tuple[int, int] = (0, 0)
        for lv, org, part in reversed(list(self._levels(self.pyramid))):
            if lv == 0:
                bx0, by0, bx1, by1 = self.box
                target = (bx0, by0, bx1 - bx0 + 1, by1 - by0 + 1)
            else:
                target = (org[0], org[1], part.shape[1], part.shape[0])
            here = kernels.steered_edges(
                part,
                channels,
                steer,
                scale,
                target[0] - org[0],
                target[1] - org[1],
                target[2],
                target[3],
            )
            if total is not None:
                kernels.add_upsampled(here, target[0], target[1], total, origin[0], origin[1])
            total, origin = here, (target[0], target[1])
        return total

    def _ridge(self, level):
        steer = _steering(second=True)
        for lv, origin, hs in self._levels(
            self.pyramid, hessian, levels=[level], scale=self._inverse("contrast")
        ):
            return upsample(
                kernels.steer_max(hs, steer, np.float32(1.0 / RIDGE_KAPPA)), origin, lv, self.box
            )

    def _foreground(self, _level):
        if self.background is None:
            raise ValueError("the background measurement needs a background image")
        total = np.zeros(self.region_size[::-1], np.float32)
        frame_levels = self._levels(self.pyramid, scale=self._inverse("gain"))
        bx0, by0, _, _ = self.box
        for (lv, origin, img), (_, _, bg) in zip(frame_levels, self._levels(self.background)):
            kernels.add_foreground(
                total,
                bx0,
                by0,
                np.ascontiguousarray(img - bg),
                origin[0],
                origin[1],
                lv,
                np.float32(self.threshold),
            )
        total /= np.float32(len(self.pyramid))
        bx0, by0, bx1, by1 = self.box
        if self.ghost is not None:
            there = self.ghost.mask[by0 : by1 + 1, bx0 : bx1 + 1]
            if there.any():
                colours = self.pyramid.levels[0][by0 : by1 + 1, bx0 : bx1 + 1][there]
                total[there] = self.ghost.person(colours)
        if self.held is not None:
            total[self.held[by0 : by1 + 1, bx0 : bx1 + 1]] = 1.0
        return total

    def _colours(self, _level):
        return np.concatenate(
            [
                upsample(img, origin, lv, self.box)
                for lv, origin, img in self._levels(self.pyramid, scale=self._inverse("gain"))
            ],
            axis=2,
        )

    def foreground_points(self, level: int = 2, max_points: int = 400) -> np.ndarray:
        """Level-0 pixel positions (P, 2) of up to ``max_points`` foreground pixels.

        Foreground is where the frame differs from the background by more than the
        threshold (max over channels) at pyramid ``level``, over the whole image; an
        even subsample keeps the count bounded whatever the person's size in the image.
        """
        if self._points is None:
            ys, xs = np.nonzero(self.foreground_mask(level))
            if xs.size > max_points:
                pick = np.linspace(0, xs.size - 1, max_points).round().astype(int)
                xs, ys = xs[pick], ys[pick]
            scale = float(2 ** min(level, len(self.pyramid) - 1))
            # the centre of a level-k pixel in level-0 pixel coordinates
            self._points = np.stack(
                [(xs + 0.5) * scale - 0.5, (ys + 0.5) * scale - 0.5], axis=1
            ).astype(np.float32)
        return self._points

    def foreground_mask(self, level: int = 2) -> np.ndarray:
        """Foreground of the whole frame at one pyramid level.

        (H_level, W_level) bool: where the whole frame at pyramid ``level`` differs from
        the background by more than the threshold (max over channels); where the
        background shows the person (``ghost``), where the frame's colour is the
        person's; held pixels always.
        """
        pyr, bg = self.pyramid, self.background
        if bg is None:
            raise ValueError("the foreground needs a background image")
        level = min(level, len(pyr) - 1)
        img = pyr.levels[level]
        inv = self._inverse("gain")
        if inv is not None:
            img = img * inv
        mask = differs(img, bg.levels[level], self.threshold, full_scale=1.0)
        h, w = mask.shape
        if self.ghost is not None and self.ghost.mask.any():
            # where the background shows the person, the frame's colour tells (as in the map)
            there = self.ghost.mask
            seen = np.zeros(there.shape, np.uint8)
            seen[there] = self.ghost.person(self.pyramid.levels[0][there]) > 0.5
            ghost = cv2.resize(there.astype(np.uint8), (w, h), interpolation=cv2.INTER_AREA)
            person = cv2.resize(seen, (w, h), interpolation=cv2.INTER_AREA)
            mask = np.where(ghost > 0, person > 0, mask)
        if self.held is not None:
            mask |= cv2.resize(
                self.held.astype(np.uint8), (w, h), interpolation=cv2.INTER_AREA
            ).astype(bool)
        return mask


_BUILDERS = {
    "edge": CameraFrame._edge,
    "ridge": CameraFrame._ridge,
    "foreground": CameraFrame._foreground,
    "colours": CameraFrame._colours,
}


@dataclass
class Template:
    """First-frame appearance of every limb in one camera, on a fixed (a, b) grid."""

    values: np.ndarray  # (L, A, B, levels x C) float32
    valid: np.ndarray  # (L, A, B) visible at t0

    @classmethod
    def capture(cls, frame: CameraFrame, proj: LimbProjection, along: int = 24, across: int = 8):
        """Sample the limbs of a single-particle projection (the initial pose)."""
        n_limbs = proj.n_limbs
        frame.cover(region(proj))
        samples = place(proj, fixed_layout(n_limbs, along, across))
        colours = frame.map("colours")
        x0, y0, x1, y1 = frame.box
        ix = np.clip(np.floor(samples.x[0] + 0.5).astype(int) - x0, 0, x1 - x0)
        iy = np.clip(np.floor(samples.y[0] + 0.5).astype(int) - y0, 0, y1 - y0)
        values = colours[iy, ix].reshape(n_limbs, along, across, -1)
        return cls(values, samples.valid[0].reshape(n_limbs, along, across))

    def lookup(self, layout):
        """Template values (S, levels x C) and validity (S,) at a layout's (limb, t, s)."""
        _, na, nb = self.valid.shape
        ga = np.clip(layout.t * na - 0.5, 0, na - 1)
        gb = np.clip((layout.s + 1.0) * 0.5 * nb - 0.5, 0, nb - 1)
        a0 = np.minimum(np.floor(ga).astype(int), na - 2)
        b0 = np.minimum(np.floor(gb).astype(int), nb - 2)
        fa, fb = (ga - a0)[:, None], (gb - b0)[:, None]
        v = self.values
        li = layout.limb
        out = (
            (1 - fa) * (1 - fb) * v[li, a0, b0]
            + fa * (1 - fb) * v[li, a0 + 1, b0]
            + (1 - fa) * fb * v[li, a0, b0 + 1]
            + fa * fb * v[li, a0 + 1, b0 + 1]
        )
        near_a, near_b = np.round(ga).astype(int), np.round(gb).astype(int)
        return out.astype(np.float32), self.valid[li, near_a, near_b]


_EMPTY = np.zeros(0, np.float32)
_BOUNDS = kernels.orientation_bounds(ORIENTATIONS)


def _mean(sums: np.ndarray, counts: np.ndarray):
    visible = counts > 0
    return np.clip(np.where(visible, sums / np.maximum(counts, 1), 0.0), 0.0, 1.0), visible


def map_tasks(frame: CameraFrame, proj: LimbProjection, names) -> list[Callable[[], object]]:
    """What measuring ``proj`` with ``names`` reads, as tasks that build it.

    The maps (and foreground points) that measuring ``proj`` with ``names`` reads, over a
    region holding all of its samples, one task each; the region is set here, before any
    task runs.  The tasks of one frame may run in different threads at once (numpy, OpenCV
    and the map kernels release the GIL; the frame's gain and contrast are estimated once,
    under a lock): the tracker runs all cameras' tasks together, which spreads a frame's
    fixed cost over the cores more evenly than one task per camera.
    """
    samples = {TABLE[m].samples for m in names}
    if samples & {"edge", "area"}:
        frame.cover(region(proj))
    tasks: list[Callable[[], object]] = []
    if "edge" in samples:
        tasks.append(partial(frame.map, "edge"))
    if "background" in names:
        tasks.append(partial(frame.map, "foreground"))
    if "ridge" in names:
        for lv in sorted(set(ridge_levels(proj.extents()[1], LEVELS).tolist())):
            tasks.append(partial(frame.map, "ridge", lv))
    if "template" in names:
        tasks.append(partial(frame.map, "colours"))
    if "coverage" in names:
        tasks.append(frame.foreground_points)
    return tasks


def prepare(frame: CameraFrame, proj: LimbProjection, names) -> None:
    """Build what measuring ``proj`` with ``names`` reads (map_tasks), here and now."""
    for task in map_tasks(frame, proj, names):
        task()


def measure(
    frame: CameraFrame,
    proj: LimbProjection,
    names,
    sampling: Sampling | None = None,
    occlusion: bool = True,
    template: Template | None = None,
    margin: float = 1.0,
    times: PhaseTimes | None = None,
) -> dict:
    """The measurements ``names`` of every particle of ``proj`` in one camera.

    The measurements ``names`` of every particle of ``proj`` in one camera:
    name -> (values (N, L) or (N, 1), visible of the same shape).  ``times``: where the
    maps and each sample loop's seconds are counted (timing.py).
    """
    phase = times.phase if times is not None else untimed
    sampling = sampling or Sampling()
    names = tuple(names)
    unknown = [m for m in names if m not in TABLE]
    if unknown:
        raise ValueError(f"unknown measurement {', '.join(unknown)}")
    cam = proj.camera
    params = np.ascontiguousarray(proj.params)
    geometry = (
        bool(occlusion),
        float(cam.width),
        float(cam.height),
        float(margin),
    ) + proj.occluders
    out = {}
    wanted = {TABLE[m].samples for m in names}
    with phase("maps"):  # built already where the tracker built them side by side
        prepare(frame, proj, names)
    if wanted & {"edge", "area"}:
        x0, y0, _, _ = frame.box

        def placed(lay) -> tuple:  # what both sample loops take first: where samples lie
            return (params, *lay.runs_args, lay.t, lay.s, *geometry, x0, y0, *frame.region_size)
    if "edge" in wanted:
        lay = edge_layout(proj, sampling)
        with phase("edge samples"):
            sums, counts = kernels.edge_sums(*placed(lay), frame.map("edge").ravel(), _BOUNDS)
        out["edge"] = _mean(sums, counts)
    if "area" in wanted:
        lay = area_layout(proj, sampling)
        fg = frame.map("foreground").ravel() if "background" in names else _EMPTY
        ridge_maps: np.ndarray | None = _EMPTY
        levels = np.zeros(proj.n_limbs, np.int64)
        if "ridge" in names:
            per_limb = ridge_levels(proj.extents()[1], LEVELS)
            used = sorted(set(per_limb.tolist()))
            ridge_maps = np.concatenate([frame.map("ridge", lv).ravel() for lv in used])
            levels = np.array([used.index(lv) for lv in per_limb], np.int64)
        colours: np.ndarray | None = _EMPTY
        channels, ref, ref_ok = 1, _EMPTY, np.zeros(lay.size, bool)
        if "template" in names:
            if template is None:
                raise ValueError("the template measurement needs the first frame's template")
            c = frame.map("colours")
            colours, channels = c.ravel(), c.shape[2]
            ref, ref_ok = template.lookup(lay)
            ref = np.ascontiguousarray(ref).ravel()
        if "ridge" not in names and "template" not in names:
            # the common case, background alone: a loop compiled without the other two (one
            # more compiled loop, not one per combination)
            ridge_maps = colours = None
        with phase("area samples"):
            counts, fg_s, ridge_s, tpl_s, tpl_n = kernels.area_sums(
                *placed(lay),
                fg,
                ridge_maps,
                levels,
                _BOUNDS,
                colours,
                channels,
                ref,
                ref_ok,
            )
        for name, sums, n in (
            ("background", fg_s, counts),
            ("ridge", ridge_s, counts),
            ("template", tpl_s, tpl_n),
        ):
            if name in names:
                out[name] = _mean(sums, n)
    if "coverage" in names:
        with phase("maps"):
            pts = frame.foreground_points()
        n = params.shape[0]
        if len(pts) == 0:
            out["coverage"] = (np.zeros((n, 1)), np.zeros((n, 1), bool))
        else:
            with phase("coverage"):
                frac = kernels.coverage(
                    params, np.ascontiguousarray(pts[:, 0]), np.ascontiguousarray(pts[:, 1]), 1.0
                )
            out["coverage"] = (frac[:, None], np.ones((n, 1), bool))
    return {m: out[m] for m in names}


def warm_up(
    camera,
    geometry,
    names=MEASUREMENTS,
    sampling: Sampling | None = None,
    occlusion: bool = True,
    threshold: float = FOREGROUND_THRESHOLD,
) -> None:
    """Load (or compile) the sample loops that ``names`` use.

    Load (the first time on a machine: compile, then cache on disk) the compiled loops
    that ``names`` use, by measuring ``geometry`` (one state's limbs) on a blank image of
    ``camera``'s size.
    """
    from .projection import project_limbs

    blank = Pyramid(np.zeros((camera.height, camera.width, 3), np.uint8))
    needs_bg = any(TABLE[m].needs_background for m in names)
    frame = CameraFrame(blank, blank if needs_bg else None, threshold)
    proj = project_limbs(camera, geometry)
    template = Template.capture(frame, proj) if "template" in names else None
    measure(frame, proj, names, sampling, occlusion, template)
