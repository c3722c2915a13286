# SPDX-License-Identifier: BSD-3-Clause
"""Body shape from the person: limb radii fitted to the silhouettes of the first frame.

The initial pose gives the limb lengths; the radii come from average proportions of
the stature (:meth:`body.BodyShape.from_stature`), which fit nobody in particular (on
the shared treadmill capture the model's projected widths fell well short of the
person's silhouette).  At start-up, with the person at the known initial pose and a
background image per camera, each limb's width is measured in every view:

- the foreground is where some channel of the frame differs from the background by
  more than the background threshold (the tracker's own rule), cleaned by a 3x3
  opening and closing;
- scan lines cross the limb's projected axis at fractions ``ALONG`` of its length
  (away from the joints, where limbs meet), along the projected normal;
- from the axis outwards along each scan line the foreground run is followed to its
  ends (holes shorter than ``GAP`` model half-widths, clothes of the scene's colour, are
  bridged); a side counts only where the run ends on background, not where it runs into
  another limb's band (the model's other limbs drawn at ``OTHERS_SCALE`` times their
  radii) or leaves the scan (``REACH`` model half-widths): a silhouette edge there is
  this limb's own;
- a scan line gives the ratio of the silhouette's width (both sides counted) to the
  model's projected width there.

A limb's radius scale is the median over views of each view's median ratio (a view
wrong about a limb, through a ghost or an inpainted hole in its background, then
counts once), pooled with its mirror limb (left and right are alike in a person; one
hidden side borrows the other's) and the full model's chest with the torso below it
(the two halves of one trunk, whose upper half the arms and the head often hide from
the scan lines); it is clipped to ``LIMITS`` and left at 1 when fewer
than ``MIN_LINES`` lines count.  Every semi-axis of the limb, at both
ends, is multiplied by it (the taper and the torso's depth-to-width ratio are kept:
one view sees only a width).

Assumed: the background explains the scene but not the person (a ghost of the person
in the background makes the silhouette, and so the fit, too narrow), clothes differ
from the scene behind them, the initial pose is right to a fraction of a limb's width,
and the person's limbs are not much wider than ``REACH`` times the model's.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import cv2
import numpy as np

from .background import FOREGROUND_THRESHOLD, differs
from .body import BodyModel, build_model
from .camera import Camera
from .kernels import C1X, C1Y, C2X, C2Y, P0X, P0Y
from .projection import project_limbs

SHAPES = ("stature", "fit")  # limb radii: stature proportions, or fitted to the silhouettes

ALONG = np.linspace(0.25, 0.75, 9)  # scan lines, fractions of the limb's length
REACH = 3.0  # how far a scan reaches, in model half-widths
STEP_PX = 0.5  # scan resolution, pixels
GAP = 0.4  # background stretches shorter than this many model half-widths are holes, not the edge
OTHERS_SCALE = 1.2  # other limbs' bands, in their model radii, that stop a scan
LIMITS = (
    0.8,
    2.0,
)  # radius scales a fit may give (narrower is mostly an arm merged with the torso)
MIN_LINES = 6  # scan lines a limb needs (pooled with its mirror) for a fit
VIEW_LINES = 2  # scan lines a view needs to give a limb its median


@dataclass
class ShapeFit:
    """What the silhouettes said about each limb."""

    limbs: tuple  # limb names
    scale: np.ndarray  # (L,) the radius scale applied
    ratio: (
        np.ndarray
    )  # (L,) median over views of the limb's own silhouette / model width (NaN: none)
    lines: np.ndarray  # (L,) scan lines that counted for the limb itself
    per_camera: dict = field(
        default_factory=dict
    )  # camera -> (L,) median ratio in that view (NaN: none)

    def describe(self) -> str:
        return ", ".join(f"{n} x{s:.2f}" for n, s in zip(self.limbs, self.scale))


def foreground(image: np.ndarray, background: np.ndarray, threshold: float) -> np.ndarray:
    """Return the foreground mask of an image against its background.

    (H, W) bool: some channel differs from the background by more than ``threshold``
    of the intensity range, opened and closed with a 3x3 square (speckle, pinholes).
    """
    mask = differs(image, background, threshold).astype(np.uint8)
    k = np.ones((3, 3), np.uint8)
    mask = cv2.morphologyEx(mask, cv2.MORPH_OPEN, k)
    mask = cv2.morphologyEx(mask, cv2.MORPH_CLOSE, k)
    return mask.astype(bool)


def _bands(proj, scale: float, h: int, w: int) -> np.ndarray:
    """(L, H, W) bool: each limb's projected band (particle 0) with radii x ``scale``."""
    a, b, n = proj.start_px[0], proj.end_px[0], proj.normal[0]
    h0, h1 = proj.half0[0][:, None] * scale, proj.half1[0][:, None] * scale
    out = np.zeros((len(a), h, w), np.uint8)
    quads = np.stack([a + h0 * n, b + h1 * n, b - h1 * n, a - h0 * n], axis=1)
    for li, quad in enumerate(quads):
        if np.all(np.isfinite(quad)):
            cv2.fillConvexPoly(
                out[li], np.round(quad * 16).astype(np.int32), 1, cv2.LINE_8, shift=4
            )
    return out.astype(bool)


def scan_ratios(model: BodyModel, state: np.ndarray, camera: Camera, mask: np.ndarray) -> list:
    """Per limb, the silhouette/model width ratios of the scan lines that count in one view."""
    geom = model.limb_geometry(np.asarray(state, float)[None])
    proj = project_limbs(camera, geom)
    h, w = mask.shape
    bands = _bands(proj, OTHERS_SCALE, h, w)
    p = proj.params[0]
    out = []
    for li in range(proj.n_limbs):
        others = bands[np.arange(len(bands)) != li].any(axis=0) & ~bands[li]
        t = ALONG
        axis = (
            p[li, [P0X, P0Y]][None]
            + t[:, None] * p[li, [C1X, C1Y]][None]
            + (t * t)[:, None] * p[li, [C2X, C2Y]][None]
        )  # (T, 2)
        n = proj.normal[0, li]
        half = proj.half0[0, li] + t * (proj.half1[0, li] - proj.half0[0, li])  # (T,)
        ratios = []
        for k in range(len(t)):
            if not (np.all(np.isfinite(axis[k])) and half[k] > 1.0):
                continue
            reach = REACH * half[k]
            s = np.arange(0.0, reach, STEP_PX)
            ends = []
            for sign in (1.0, -1.0):
                xy = np.round(axis[k][None] + sign * s[:, None] * n[None]).astype(int)
                inside = (xy[:, 0] >= 0) & (xy[:, 0] < w) & (xy[:, 1] >= 0) & (xy[:, 1] < h)
                if not inside.all():
                    break
                fg = mask[xy[:, 1], xy[:, 0]]
                blocked = others[xy[:, 1], xy[:, 0]]
                if not fg[: max(2, int(0.5 * half[k] / STEP_PX))].any():
                    break  # the axis is not on the silhouette here
                end = _run_end(fg, max(2, int(round(GAP * half[k] / STEP_PX))))
                if end is None or blocked[: end + 1].any():
                    break  # runs into another limb or past the scan: not this limb's edge
                ends.append(s[end] - 0.5 * STEP_PX)  # the edge lies between the last two samples
            if len(ends) == 2:
                ratios.append((ends[0] + ends[1]) / (2.0 * half[k]))
        out.append(np.array(ratios))
    return out


def _run_end(fg: np.ndarray, gap: int) -> int | None:
    """Return where a scan line's foreground run ends, bridging short holes; None if it does not.

    Index of the first sample of the first background stretch of at least ``gap``
    samples after the first foreground one (holes shorter than that, a shirt's stripe of
    the wall's colour, are bridged); None when the scan ends first.
    """
    on = np.flatnonzero(fg)
    if on.size == 0:
        return None
    bg = ~fg[on[0] :]
    # length of the background stretch starting at each sample
    run = np.zeros(bg.size + 1, int)
    for i in range(bg.size - 1, -1, -1):
        run[i] = run[i + 1] + 1 if bg[i] else 0
    hit = np.flatnonzero(run[:-1] >= gap)
    return int(on[0] + hit[0]) if hit.size else None


def _mirror(name: str) -> str | None:
    """The limb whose lines a limb's scale pools with its own: its mirror, or its trunk half."""
    halves = {"torso": "chest", "chest": "torso"}
    if name in halves:
        return halves[name]
    for a, b in (("right_", "left_"), ("left_", "right_")):
        if name.startswith(a):
            return b + name[len(a) :]
    return None


def fit_shape(
    model: BodyModel,
    state: np.ndarray,
    cameras: list,
    images: list,
    backgrounds: list,
    threshold: float = FOREGROUND_THRESHOLD,
) -> ShapeFit:
    """Fit a radius scale per limb to the silhouettes of one frame with the person at a known pose.

    Radius scale per limb from the silhouettes of ``images`` (one per camera) with the
    person at ``state``; see the module docstring.
    """
    names = model.limb_names
    pooled: list[list[np.ndarray]] = [[] for _ in names]
    per_camera = {}
    for cam, img, bg in zip(cameras, images, backgrounds):
        got = scan_ratios(
            model, state, cam, foreground(np.asarray(img), np.asarray(bg), threshold)
        )
        per_camera[cam.name] = np.array([np.median(r) if r.size else np.nan for r in got])
        for li, r in enumerate(got):
            pooled[li].append(r)
    own = [np.concatenate(r) if r else np.zeros(0) for r in pooled]
    # one view's median per limb: a view whose foreground is wrong around a limb (a ghost,
    # an inpainted hole, a second person) then counts once, not by its number of lines
    views = [[np.median(r) for r in per_view if r.size >= VIEW_LINES] for per_view in pooled]
    scale = np.ones(len(names))
    ratio = np.full(len(names), np.nan)
    for li, name in enumerate(names):
        m = _mirror(name)
        if views[li]:
            ratio[li] = float(np.median(views[li]))
        both = [li] + ([names.index(m)] if m in names else [])
        lines = sum(own[k].size for k in both)
        medians = [v for k in both for v in views[k]]
        if lines >= MIN_LINES and medians:
            scale[li] = float(np.clip(np.median(medians), *LIMITS))
    return ShapeFit(
        limbs=names,
        scale=scale,
        ratio=ratio,
        lines=np.array([r.size for r in own]),
        per_camera=per_camera,
    )


def with_radius_scale(
    model: BodyModel, scale, torso: bool = True, limits: str = "thesis"
) -> BodyModel:
    """Return the same model with each limb's radii scaled.

    The same model (kinematics, joint ranges) with each limb's radii x ``scale`` (L,)
    or one number for all.
    """
    scale = np.broadcast_to(np.asarray(scale, float), (len(model.limbs),))
    seg = dict(model.shape.segments)
    for limb, s in zip(model.limbs, scale):  # the limb's own size: a foot may have no segment
        seg[limb.name] = (limb.length, limb.radii0 * s, limb.radii1 * s)
    shape = replace(model.shape, segments=seg)
    name = model.name
    if name == "lower_body_legs":
        name, torso = "lower_body", False
    return build_model(name, shape, torso=torso, limits=limits, spine=model.has_spine)
