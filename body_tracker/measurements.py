"""The four per-limb image measurements (thesis §2.2), each in [0, 1], larger = better.

Every function takes the frame's :class:`~body_tracker.pyramid.Pyramid` for one camera
and the :class:`~body_tracker.projection.Samples` of every particle, and returns
``(values, visible)``, both (N, L): the measurement of each limb of each particle and
whether any of its samples was visible.  A limb with no visible sample has no
measurement; the likelihood gives it the median of recent ones (§2.1.3, §3.1.4).

- ``edge``: mean |steered gradient| across the silhouette lines, max over colour
  channels, averaged over all four pyramid levels, divided by its bound kappa.
- ``ridge``: mean |steered second derivative| across the limb over its interior, at
  the one pyramid level matched to the limb's width (Sidenbladh's scale rule).
- ``background``: fraction of interior samples that differ from the background image
  by more than a threshold, over all four levels.
- ``template``: 1 - mean |I_t - I_t0| over the interior, where I_t0 is the same limb
  point, in the limb's (a, b) coordinates, in the first frame.

Beyond the thesis:

- ``coverage``: the fraction of the frame's foreground (pixels that differ from the
  background, found once per frame on a coarse pyramid level) that falls inside some
  limb of the particle.  ``background`` asks whether each limb lies on foreground; it
  cannot tell two legs stacked on one image leg, or a body that has slid up inside
  its own silhouette, from the truth.  ``coverage`` asks the converse question, whether
  the body explains the foreground, which makes the silhouette term two-sided (as in
  Deutscher, Blake and Reid, CVPR 2000).  It is one value per particle and camera,
  not per limb, and enters the merge like the other measurements.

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

from dataclasses import dataclass

import numpy as np

from .projection import LimbProjection, Samples, area_layout, place, Sampling
from .pyramid import EDGE_KAPPA, RIDGE_KAPPA, Pyramid, sample

MEASUREMENTS = ("edge", "ridge", "background", "template", "coverage")
THESIS_MEASUREMENTS = MEASUREMENTS[:4]
AREA_MEASUREMENTS = ("ridge", "background", "template")
NEEDS_BACKGROUND = ("background", "coverage")


def _channel_max(a: np.ndarray) -> np.ndarray:
    """max over the (short) last axis; numpy's reduction along it is slow."""
    out = a[..., 0]
    for c in range(1, a.shape[-1]):
        out = np.maximum(out, a[..., c])
    return out


def _channel_mean(a: np.ndarray) -> np.ndarray:
    out = a[..., 0]
    for c in range(1, a.shape[-1]):
        out = out + a[..., c]
    return out * np.float32(1.0 / a.shape[-1])


def per_limb_mean(values: np.ndarray, samples: Samples, n_limbs: int):
    """Mean of (N, S) ``values`` over each limb's visible samples -> (N, L), visible (N, L)."""
    layout = samples.layout
    starts = np.searchsorted(layout.limb, np.arange(n_limbs))
    v = samples.valid
    sums = np.add.reduceat(np.where(v, values, 0.0), starts, axis=1)
    counts = np.add.reduceat(v.astype(np.int32), starts, axis=1)
    visible = counts > 0
    return np.where(visible, sums / np.maximum(counts, 1), 0.0), visible


def _levels_mean(per_level, samples, n_limbs):
    total = None
    for v in per_level:
        m, visible = per_limb_mean(v, samples, n_limbs)
        total = m if total is None else total + m
    return np.clip(total / len(per_level), 0.0, 1.0), visible


def edge(pyr: Pyramid, samples: Samples, n_limbs: int):
    nx = samples.normal[..., 0:1]
    ny = samples.normal[..., 1:2]
    c = pyr.channels
    per_level = []
    for level, grad in enumerate(pyr.gradients):
        x, y = pyr.level_coords(samples.x, samples.y, level)
        g = sample(grad, x, y)  # (N, S, 2C)
        steered = np.abs(nx * g[..., :c] + ny * g[..., c:])
        per_level.append(_channel_max(steered) / EDGE_KAPPA)
    return _levels_mean(per_level, samples, n_limbs)


def ridge_levels(width_px: np.ndarray, levels: int) -> np.ndarray:
    """Pyramid level per limb from its image width w (§2.2.2, after Sidenbladh):
    s = max(0, -24 + 4.45 w), level = log4(3 s + 1), rounded and clipped."""
    s = np.maximum(0.0, -24.0 + 4.45 * np.asarray(width_px, dtype=float))
    lv = np.log(3.0 * s + 1.0) / np.log(4.0)
    return np.clip(np.round(lv), 0, levels - 1).astype(int)


def ridge(pyr: Pyramid, samples: Samples, n_limbs: int, limb_levels: np.ndarray):
    c = pyr.channels
    nx = samples.normal[..., 0:1]
    ny = samples.normal[..., 1:2]
    out = np.zeros(samples.x.shape, np.float32)
    lvl_of_sample = limb_levels[samples.layout.limb]
    for level in np.unique(lvl_of_sample):
        cols = np.nonzero(lvl_of_sample == level)[0]
        x, y = pyr.level_coords(samples.x[:, cols], samples.y[:, cols], int(level))
        h = sample(pyr.hessians[int(level)], x, y)  # (N, S', 3C): Ixx, Iyy, Ixy
        r = np.abs(nx[:, cols] ** 2 * h[..., :c] + ny[:, cols] ** 2 * h[..., c:2 * c]
                   + 2.0 * nx[:, cols] * ny[:, cols] * h[..., 2 * c:])
        out[:, cols] = _channel_max(r) / RIDGE_KAPPA
    m, visible = per_limb_mean(out, samples, n_limbs)
    return np.clip(m, 0.0, 1.0), visible


def background(pyr: Pyramid, bg: Pyramid, samples: Samples, n_limbs: int, threshold: float):
    per_level = []
    for level in range(len(pyr)):
        x, y = pyr.level_coords(samples.x, samples.y, level)
        diff = _channel_max(np.abs(sample(pyr.levels[level], x, y) - sample(bg.levels[level], x, y)))
        per_level.append((diff > threshold).astype(np.float32))
    return _levels_mean(per_level, samples, n_limbs)


@dataclass
class Template:
    """First-frame appearance of every limb in one camera, on a fixed (a, b) grid."""

    values: list  # per level: (L, A, B, C) float32
    valid: np.ndarray  # (L, A, B) visible at t0

    @classmethod
    def capture(cls, pyr: Pyramid, proj: LimbProjection, along: int = 24, across: int = 8):
        """Sample the limbs of a single-particle projection (the initial pose)."""
        n_limbs = proj.start_px.shape[1]
        fixed = Sampling(area_spacing=1e-9, max_along=along, min_along=along,
                         max_across=across, min_across=across)
        samples = place(proj, area_layout(proj, fixed))
        values = []
        for level in range(len(pyr)):
            x, y = pyr.level_coords(samples.x, samples.y, level)
            v = sample(pyr.levels[level], x, y)[0]  # (S, C)
            values.append(v.reshape(n_limbs, along, across, -1))
        return cls(values, samples.valid[0].reshape(n_limbs, along, across))

    def lookup(self, level: int, samples: Samples):
        """Template values (S, C) and validity (S,) at a layout's (limb, t, s)."""
        lay = samples.layout
        _, na, nb = self.valid.shape
        ga = np.clip(lay.t * na - 0.5, 0, na - 1)
        gb = np.clip((lay.s + 1.0) * 0.5 * nb - 0.5, 0, nb - 1)
        a0 = np.minimum(np.floor(ga).astype(int), na - 2)
        b0 = np.minimum(np.floor(gb).astype(int), nb - 2)
        fa, fb = (ga - a0)[:, None], (gb - b0)[:, None]
        v = self.values[level]
        li = lay.limb
        out = ((1 - fa) * (1 - fb) * v[li, a0, b0] + fa * (1 - fb) * v[li, a0 + 1, b0]
               + (1 - fa) * fb * v[li, a0, b0 + 1] + fa * fb * v[li, a0 + 1, b0 + 1])
        near_a, near_b = np.round(ga).astype(int), np.round(gb).astype(int)
        return out.astype(np.float32), self.valid[li, near_a, near_b]


def template(pyr: Pyramid, tpl: Template, samples: Samples, n_limbs: int):
    per_level = []
    ok = None
    for level in range(len(pyr)):
        x, y = pyr.level_coords(samples.x, samples.y, level)
        ref, ref_ok = tpl.lookup(level, samples)
        diff = _channel_mean(np.abs(sample(pyr.levels[level], x, y) - ref[None]))
        per_level.append(1.0 - diff)
        ok = ref_ok
    masked = Samples(samples.layout, samples.x, samples.y, samples.valid & ok[None], samples.normal)
    return _levels_mean(per_level, masked, n_limbs)


def foreground_points(pyr: Pyramid, bg: Pyramid, threshold: float, level: int = 2,
                      max_points: int = 400) -> np.ndarray:
    """Level-0 pixel positions (P, 2) of up to ``max_points`` foreground pixels.

    Foreground is where the frame differs from the background by more than
    ``threshold`` (max over channels) at pyramid ``level``; an even subsample keeps
    the count bounded whatever the person's size in the image.
    """
    level = min(level, len(pyr) - 1)
    diff = _channel_max(np.abs(pyr.levels[level] - bg.levels[level]))
    ys, xs = np.nonzero(diff > threshold)
    if xs.size > max_points:
        pick = np.linspace(0, xs.size - 1, max_points).round().astype(int)
        xs, ys = xs[pick], ys[pick]
    scale = float(2 ** level)
    # the centre of a level-k pixel in level-0 pixel coordinates
    return np.stack([(xs + 0.5) * scale - 0.5, (ys + 0.5) * scale - 0.5], axis=1).astype(np.float32)


def coverage(points: np.ndarray, proj: LimbProjection, margin: float = 1.0):
    """Fraction (N, 1) of ``points`` inside some limb band of each particle.

    A point is inside a limb when it projects between the band's ends and lies within
    the band's half-width there (plus ``margin`` pixels).  With no foreground at all
    the measurement is missing (visible False) and the likelihood fills it in.
    """
    n = proj.start_px.shape[0]
    if len(points) == 0:
        return np.zeros((n, 1)), np.zeros((n, 1), bool)
    a = proj.start_px.astype(np.float32)[:, :, None, :]  # (N, L, 1, 2)
    d = (proj.end_px - proj.start_px).astype(np.float32)[:, :, None, :]
    length = np.maximum(np.sqrt(np.sum(d * d, axis=-1)), 1e-6)  # (N, L, 1)
    rel = points[None, None] - a  # (N, L, P, 2)
    u = (rel[..., 0] * d[..., 0] + rel[..., 1] * d[..., 1]) / (length * length)
    across = np.abs(rel[..., 0] * d[..., 1] - rel[..., 1] * d[..., 0]) / length
    h0 = proj.half0.astype(np.float32)[..., None]
    h1 = proj.half1.astype(np.float32)[..., None]
    half = h0 + np.clip(u, 0.0, 1.0) * (h1 - h0) + margin
    with np.errstate(invalid="ignore"):
        inside = (u >= 0.0) & (u <= 1.0) & (across <= half)
    covered = inside.any(axis=1)  # (N, P)
    return covered.mean(axis=1, keepdims=True), np.ones((n, 1), bool)
