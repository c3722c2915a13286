# SPDX-License-Identifier: BSD-3-Clause
"""Limb projections: where the measurements look (thesis §2.2, §2.1.3).

A tapered cylinder projects to a band around its projected axis, bounded by two
silhouette lines.  For every particle, limb and camera this module projects three
points of the 3D axis (both ends and the middle) with the camera's exact model, and
lays the band out in the image from them:

- the image axis is the quadratic through the three projections, a(t) = p0 + c1 t + c2 t^2
  for t in [0, 1] (radial distortion bends a straight limb; a quadratic follows the bend
  to well under a pixel for limbs of a few hundred pixels, where the thesis projects the
  end points only);
- the half-width is the 3D radius seen by the camera times the local image scale at
  each end (the thesis's cheaper "level of detail" for silhouettes), linear in between;
- a sample at limb coordinates (t, s), s in [-1, 1] across the limb, lies at
  a(t) + s h(t) n, with n the unit normal of the chord p0 -> p2; s = +-1 are the
  silhouette lines.  Its depth is the axis depth (quadratic through the three depths)
  less the radius times sqrt(1 - s^2): the cylinder's surface facing the camera.

Sample layouts (which (limb, t, s) are sampled) are decided per camera, limb and frame
from the particles' mean projection, so every particle of a frame is sampled on the
same grid:

- silhouette samples on both lines, a fixed number per unit length in the image
  (Figure 2.5), for the oriented edge measurement;
- interior samples on a grid in the limb's own (t, s) coordinates, a fixed number per
  unit area (Figure 2.9), for ridges, background subtraction and template matching.

Self-occlusion: a sample is hidden if it lies inside the band of another limb of the
same particle (the straight band between that limb's projected ends) and that limb's
front surface there is nearer the camera than the sample.  Limbs whose bounding boxes
do not overlap in a particle's image are not tested against each other.

Everything per particle and limb is packed into one (N, L, P) array,
:class:`LimbProjection.params`, which the compiled loops of :mod:`body_tracker.kernels`
read; :func:`place` returns the samples' image positions and visibility for callers that
want them (template capture, drawing, tests).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from functools import lru_cache

import numpy as np

from . import kernels
from .body import LimbGeometry
from .camera import Camera
from .kernels import C1X, C1Y, C2X, C2Y, DH, H0, NX, NY, P0X, P0Y, P2X, P2Y, VIEW


@dataclass
class Sampling:
    """Sample densities in level-0 pixels (thesis: samples per unit length / area)."""

    edge_spacing: float = 4.0  # pixels between silhouette samples along a line
    area_spacing: float = 6.0  # pixels between interior samples
    max_along: int = 40
    max_across: int = 8
    min_along: int = 3
    min_across: int = 2

    def spaced(self, factor: float) -> Sampling:
        """These densities with the samples ``factor`` times farther apart.

        The counts' limits are kept: 2 reads about a quarter of a large limb's interior
        samples and half its silhouette samples.
        """
        if factor == 1.0:
            return self
        return replace(
            self,
            edge_spacing=self.edge_spacing * factor,
            area_spacing=self.area_spacing * factor,
        )


@dataclass
class Layout:
    """Particle-independent sample positions in limb coordinates for one camera.

    Samples are ordered by limb, every limb has at least one (``min_along``), so limb
    ``l`` owns the columns ``starts[l]:starts[l + 1]``.
    """

    limb: np.ndarray  # (S,) limb index of each sample
    t: np.ndarray  # (S,) fraction along the axis, joint end = 0
    s: np.ndarray  # (S,) across the limb in [-1, 1]; +-1 are the silhouette lines

    def __post_init__(self):
        self.limb = np.ascontiguousarray(self.limb, dtype=np.int64)
        self.t = np.ascontiguousarray(self.t, dtype=np.float64)
        self.s = np.ascontiguousarray(self.s, dtype=np.float64)
        n_limbs = int(self.limb.max()) + 1 if self.limb.size else 0
        self.starts = np.searchsorted(self.limb, np.arange(n_limbs + 1)).astype(np.int64)
        if np.any(np.diff(self.limb) < 0):
            raise ValueError("layout samples must be ordered by limb")
        # Runs: maximal stretches of one limb's samples with one s and t ascending (the
        # compiled loops find the samples another limb can hide by bisection in t, along
        # the line the run's s gives).
        new_run = np.ones(self.size, bool)
        new_run[1:] = (
            (self.limb[1:] != self.limb[:-1])
            | (self.t[1:] < self.t[:-1])
            | (self.s[1:] != self.s[:-1])
        )
        first = np.flatnonzero(new_run)
        self.runs = np.append(first, self.size).astype(np.int64)
        self.limb_runs = np.searchsorted(first, self.starts).astype(np.int64)
        self.longest = int(np.diff(self.runs).max()) if self.size else 0

    @property
    def runs_args(self) -> tuple:
        """What the compiled loops take of the layout before t and s."""
        return self.runs, self.limb_runs, self.longest

    @property
    def size(self) -> int:
        return self.limb.size


@dataclass
class Samples:
    """Image positions of a layout for every particle, and which ones count."""

    layout: Layout
    x: np.ndarray  # (N, S) level-0 pixels
    y: np.ndarray
    valid: np.ndarray  # (N, S) inside the image and not hidden by another limb


@dataclass
class LimbProjection:
    """Every limb of every particle seen by one camera."""

    camera: Camera
    geometry: LimbGeometry
    params: np.ndarray  # (N, L, N_PARAMS) float64, the layout above
    _occluders: tuple | None = None
    _extents: tuple | None = None

    @property
    def start_px(self) -> np.ndarray:
        return self.params[..., [P0X, P0Y]]

    @property
    def end_px(self) -> np.ndarray:
        return self.params[..., [P2X, P2Y]]

    @property
    def mid_px(self) -> np.ndarray:
        p = self.params
        return p[..., [P0X, P0Y]] + 0.5 * p[..., [C1X, C1Y]] + 0.25 * p[..., [C2X, C2Y]]

    def points_px(self, t) -> np.ndarray:
        """Pixels (..., T, 2) of each projected axis at the fractions ``t`` (T,) of its length."""
        t = np.asarray(t, float)[:, None]
        p = self.params
        p0, c1, c2 = (
            p[..., [x, y]][..., None, :] for x, y in ((P0X, P0Y), (C1X, C1Y), (C2X, C2Y))
        )
        return p0 + t * c1 + t**2 * c2

    @property
    def normal(self) -> np.ndarray:
        return self.params[..., [NX, NY]]

    @property
    def half0(self) -> np.ndarray:
        return self.params[..., H0]

    @property
    def half1(self) -> np.ndarray:
        return self.params[..., H0] + self.params[..., DH]

    @property
    def length_px(self) -> np.ndarray:
        return np.linalg.norm(self.end_px - self.start_px, axis=-1)

    @property
    def width_px(self) -> np.ndarray:
        return self.half0 + self.half1

    @property
    def n_limbs(self) -> int:
        return self.params.shape[1]

    @property
    def view_cosine(self) -> np.ndarray:
        """(N, L) |cos| of the angle between each limb's axis and the camera's line of sight."""
        return self.params[..., VIEW]

    def extents(self) -> tuple:
        """kernels.extents: mean length and width (L,) over the particles, pixel box."""
        if self._extents is None:
            cam = self.camera
            self._extents = kernels.extents(self.params, cam.width, cam.height, 2.0)
        return self._extents

    @property
    def occluders(self) -> tuple:
        """kernels.occluders of these limbs, computed once per projection."""
        if self._occluders is None:
            self._occluders = kernels.occluders(self.params)
        return self._occluders


def project_limbs(camera: Camera, geom: LimbGeometry) -> LimbProjection:
    """Project every limb of every particle (kernels.limb_params computes the columns)."""
    kind, cam = camera.kernel_model()
    c = np.ascontiguousarray
    params = kernels.limb_params(
        c(geom.start, float),
        c(geom.end, float),
        c(geom.cross1, float),
        c(geom.cross2, float),
        c(geom.radii0, float),
        c(geom.radii1, float),
        c(camera.center, float),
        cam,
        kind,
    )
    return LimbProjection(camera=camera, geometry=geom, params=params)


def _counts(total: np.ndarray, spacing: float, lo: int, hi: int) -> np.ndarray:
    return np.clip(np.round(total / spacing), lo, hi).astype(int)


def edge_layout(proj: LimbProjection, sampling: Sampling) -> Layout:
    """Silhouette samples: both lines, ``edge_spacing`` pixels apart (mean particle)."""
    length, _, _ = proj.extents()
    return _edge_layout(
        tuple(
            int(k)
            for k in _counts(length, sampling.edge_spacing, sampling.min_along, sampling.max_along)
        )
    )


def area_layout(proj: LimbProjection, sampling: Sampling) -> Layout:
    """Interior samples on an (a, b) grid, about ``area_spacing`` pixels apart."""
    length, width, _ = proj.extents()
    na = _counts(length, sampling.area_spacing, sampling.min_along, sampling.max_along)
    nb = _counts(width, sampling.area_spacing, sampling.min_across, sampling.max_across)
    return _area_layout(tuple(int(k) for k in na), tuple(int(k) for k in nb))


# A layout depends on its per-limb counts only, which change little from one evaluation
# to the next: each is built once (layouts are read, never changed).
@lru_cache(maxsize=512)
def _edge_layout(counts: tuple) -> Layout:
    limb, t, s = [], [], []
    for li, k in enumerate(counts):
        tt = (np.arange(k) + 0.5) / k
        for side in (1.0, -1.0):
            limb.append(np.full(k, li))
            t.append(tt)
            s.append(np.full(k, side))
    return _frozen(Layout(np.concatenate(limb), np.concatenate(t), np.concatenate(s)))


@lru_cache(maxsize=512)
def _area_layout(along: tuple, across: tuple) -> Layout:
    limb, t, s = [], [], []
    for li, (ka, kb) in enumerate(zip(along, across)):
        # s-major: each of the kb lines across the limb is one run along it (see Layout)
        ta, sb = np.meshgrid(
            (np.arange(ka) + 0.5) / ka, (np.arange(kb) + 0.5) / kb * 2 - 1, indexing="xy"
        )
        limb.append(np.full(ka * kb, li))
        t.append(ta.ravel())
        s.append(sb.ravel())
    return _frozen(Layout(np.concatenate(limb), np.concatenate(t), np.concatenate(s)))


def _frozen(layout: Layout) -> Layout:
    for a in (layout.limb, layout.t, layout.s, layout.starts, layout.runs, layout.limb_runs):
        a.flags.writeable = False
    return layout


def fixed_layout(n_limbs: int, along: int, across: int) -> Layout:
    """The same (along x across) interior grid on every limb (template capture)."""
    ta, sb = np.meshgrid(
        (np.arange(along) + 0.5) / along, (np.arange(across) + 0.5) / across * 2 - 1, indexing="ij"
    )
    return Layout(
        np.repeat(np.arange(n_limbs), along * across),
        np.tile(ta.ravel(), n_limbs),
        np.tile(sb.ravel(), n_limbs),
    )


def place(
    proj: LimbProjection, layout: Layout, occlusion: bool = True, margin: float = 1.0
) -> Samples:
    """Image positions of ``layout`` for every particle, with visibility."""
    cam = proj.camera
    x, y, valid = kernels.place(
        proj.params,
        *layout.runs_args,
        layout.t,
        layout.s,
        bool(occlusion),
        float(cam.width),
        float(cam.height),
        float(margin),
        *proj.occluders,
    )
    return Samples(layout, x, y, valid)


def region(proj: LimbProjection) -> tuple[int, int, int, int]:
    """Level-0 pixel box that holds every sample of every particle.

    Level-0 pixel box (x0, y0, x1, y1), inclusive, that holds every sample of every
    particle that lies inside the image (see kernels.extents).
    """
    x0, y0, x1, y1 = (int(v) for v in proj.extents()[2])
    return x0, y0, x1, y1
