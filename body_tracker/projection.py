"""Limb projections: where the measurements look (thesis §2.2, §2.1.3).

A tapered cylinder projects to a band around its projected axis, bounded by two
silhouette lines.  For every particle, limb and camera this module projects points of
the 3D axis with the camera's exact model (so radial distortion bends the band as it
bends the image), turns the 3D radius into a half-width with the local image scale
(the thesis's cheaper "level of detail" for silhouettes), and lays out samples:

- silhouette samples on both lines, a fixed number per unit length in the image
  (Figure 2.5), for the oriented edge measurement;
- interior samples on a grid in the limb's own (a, b) coordinates, a fixed number per
  unit area (Figure 2.9), for ridges, background subtraction and template matching.

Sample counts are decided per camera, limb and frame from the particles' mean
projection, so every particle of a frame is sampled on the same (a, b) grid and the
whole set is one array operation.  Self-occlusion: a sample is hidden if another limb
of the same particle covers it in the image and is nearer the camera there.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .body import LimbGeometry
from .camera import Camera


@dataclass
class Sampling:
    """Sample densities in level-0 pixels (thesis: samples per unit length / area)."""

    edge_spacing: float = 4.0  # pixels between silhouette samples along a line
    area_spacing: float = 6.0  # pixels between interior samples
    max_along: int = 40
    max_across: int = 8
    min_along: int = 3
    min_across: int = 2


@dataclass
class Layout:
    """Particle-independent sample positions in limb coordinates for one camera."""

    limb: np.ndarray  # (S,) limb index of each sample
    t: np.ndarray  # (S,) fraction along the axis, joint end = 0
    s: np.ndarray  # (S,) across the limb in [-1, 1]; +-1 are the silhouette lines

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
    normal: np.ndarray  # (N, S, 2) unit image normal of the local silhouette line


@dataclass
class LimbProjection:
    """Every limb of every particle seen by one camera."""

    camera: Camera
    geometry: LimbGeometry
    start_px: np.ndarray  # (N, L, 2)
    end_px: np.ndarray  # (N, L, 2)
    half0: np.ndarray  # (N, L) silhouette half-width at the joint end, pixels
    half1: np.ndarray  # (N, L) at the far end
    depth0: np.ndarray  # (N, L) metres, along the optical axis
    depth1: np.ndarray
    radius0: np.ndarray  # (N, L) 3D half-width seen by this camera, metres
    radius1: np.ndarray
    normal: np.ndarray  # (N, L, 2) unit image normal of the projected axis
    silhouette_dir: np.ndarray  # (N, L, 3) 3D direction of the silhouette offset

    @property
    def length_px(self) -> np.ndarray:
        return np.linalg.norm(self.end_px - self.start_px, axis=-1)

    @property
    def width_px(self) -> np.ndarray:
        return self.half0 + self.half1


def _support(geom: LimbGeometry, w: np.ndarray, radii: np.ndarray) -> np.ndarray:
    """Half-width of the elliptical cross-section along unit ``w`` (N, L, 3)."""
    c1 = np.sum(geom.cross1 * w, axis=-1)
    c2 = np.sum(geom.cross2 * w, axis=-1)
    return np.sqrt((radii[:, 0] * c1) ** 2 + (radii[:, 1] * c2) ** 2)


def project_limbs(camera: Camera, geom: LimbGeometry) -> LimbProjection:
    axis = geom.axis
    mid = 0.5 * (geom.start + geom.end)
    to_cam = camera.center - mid
    w = np.cross(axis, to_cam)
    norm = np.linalg.norm(w, axis=-1, keepdims=True)
    # seen exactly end-on there is no silhouette direction: take any normal
    w = np.where(norm > 1e-12, w / np.maximum(norm, 1e-12), geom.cross1)
    r0 = _support(geom, w, geom.radii0)
    r1 = _support(geom, w, geom.radii1)
    ends = np.stack([geom.start, geom.end], axis=0)  # (2, N, L, 3)
    px = camera.project(ends)
    scale = camera.pixels_per_metre(ends)
    depth = camera.depth(ends)
    d = px[1] - px[0]
    dn = np.linalg.norm(d, axis=-1, keepdims=True)
    tangent = np.where(dn > 1e-9, d / np.maximum(dn, 1e-9), np.array([1.0, 0.0]))
    normal = np.stack([-tangent[..., 1], tangent[..., 0]], axis=-1)
    return LimbProjection(
        camera=camera, geometry=geom, start_px=px[0], end_px=px[1],
        half0=r0 * scale[0], half1=r1 * scale[1], depth0=depth[0], depth1=depth[1],
        radius0=r0, radius1=r1, normal=normal, silhouette_dir=w,
    )


def _counts(total: np.ndarray, spacing: float, lo: int, hi: int) -> np.ndarray:
    return np.clip(np.round(total / spacing), lo, hi).astype(int)


def edge_layout(proj: LimbProjection, sampling: Sampling) -> Layout:
    """Silhouette samples: both lines, ``edge_spacing`` pixels apart (mean particle)."""
    length = np.nanmean(proj.length_px, axis=0)
    length = np.where(np.isfinite(length), length, 0.0)
    n = _counts(length, sampling.edge_spacing, sampling.min_along, sampling.max_along)
    limb, t, s = [], [], []
    for li, k in enumerate(n):
        tt = (np.arange(k) + 0.5) / k
        for side in (1.0, -1.0):
            limb.append(np.full(k, li))
            t.append(tt)
            s.append(np.full(k, side))
    return Layout(np.concatenate(limb), np.concatenate(t), np.concatenate(s))


def area_layout(proj: LimbProjection, sampling: Sampling) -> Layout:
    """Interior samples on an (a, b) grid, about ``area_spacing`` pixels apart."""
    length = np.nanmean(proj.length_px, axis=0)
    width = np.nanmean(proj.width_px, axis=0)
    length = np.where(np.isfinite(length), length, 0.0)
    width = np.where(np.isfinite(width), width, 0.0)
    na = _counts(length, sampling.area_spacing, sampling.min_along, sampling.max_along)
    nb = _counts(width, sampling.area_spacing, sampling.min_across, sampling.max_across)
    limb, t, s = [], [], []
    for li, (ka, kb) in enumerate(zip(na, nb)):
        ta, sb = np.meshgrid((np.arange(ka) + 0.5) / ka, (np.arange(kb) + 0.5) / kb * 2 - 1, indexing="ij")
        limb.append(np.full(ka * kb, li))
        t.append(ta.ravel())
        s.append(sb.ravel())
    return Layout(np.concatenate(limb), np.concatenate(t), np.concatenate(s))


def place(proj: LimbProjection, layout: Layout, occlusion: bool = True, margin: float = 1.0) -> Samples:
    """Image positions of ``layout`` for every particle, with visibility."""
    geom, cam = proj.geometry, proj.camera
    li, t, s = layout.limb, layout.t, layout.s
    start, end = geom.start[:, li], geom.end[:, li]  # (N, S, 3)
    pts = start + t[None, :, None] * (end - start)
    axis_px, scale, depth = cam.project_with_scale(pts)
    radius = proj.radius0[:, li] + t * (proj.radius1[:, li] - proj.radius0[:, li])
    half = radius * scale
    normal = proj.normal[:, li]
    x = axis_px[..., 0] + s * half * normal[..., 0]
    y = axis_px[..., 1] + s * half * normal[..., 1]
    # the silhouette lines of a tapered limb converge: their normals tilt by the taper
    taper = ((proj.half1 - proj.half0) / np.maximum(proj.length_px, 1e-6))[:, li] * s
    side = np.stack([normal[..., 0] - taper * normal[..., 1], normal[..., 1] + taper * normal[..., 0]], axis=-1)
    side /= np.linalg.norm(side, axis=-1, keepdims=True)
    valid = ((x >= margin) & (x <= cam.width - 1 - margin) & (y >= margin) & (y <= cam.height - 1 - margin))
    x = np.nan_to_num(x).astype(np.float32)
    y = np.nan_to_num(y).astype(np.float32)
    if occlusion and len(geom.radii0) > 1:
        surface = (depth - radius * np.sqrt(np.clip(1.0 - s * s, 0.0, 1.0))).astype(np.float32)
        valid &= ~occluded(proj, x, y, surface, li)
    return Samples(layout, x, y, valid, side.astype(np.float32))


def occluded(proj: LimbProjection, x: np.ndarray, y: np.ndarray, depth: np.ndarray, owner: np.ndarray) -> np.ndarray:
    """(N, S) True where a point of limb ``owner`` is behind another limb of its particle.

    Each other limb is its projected band: the point is covered if it lies between the
    band's ends and within the local half-width of its image axis, and hidden if that
    limb's front surface there is nearer the camera than the point.  Limbs whose bands
    cannot touch for any particle are not tested against each other.
    """
    hidden = np.zeros(x.shape, bool)
    a = proj.start_px.astype(np.float32)
    d = (proj.end_px - proj.start_px).astype(np.float32)
    length = np.maximum(np.linalg.norm(d, axis=-1), 1e-6)
    tx, ty = d[..., 0] / length, d[..., 1] / length
    h0, h1 = proj.half0.astype(np.float32), proj.half1.astype(np.float32)
    reach = np.maximum(h0, h1)[..., None]
    with np.errstate(invalid="ignore"):
        lo = np.nanmin(np.minimum(proj.start_px, proj.end_px) - reach, axis=0)  # (L, 2)
        hi = np.nanmax(np.maximum(proj.start_px, proj.end_px) + reach, axis=0)
    n_limbs = a.shape[1]
    for m in range(n_limbs):
        others = [k for k in range(n_limbs) if k != m and np.all(lo[k] <= hi[m]) and np.all(lo[m] <= hi[k])]
        if not others:
            continue
        cols = np.nonzero(np.isin(owner, others))[0]
        dx = x[:, cols] - a[:, m, 0:1]
        dy = y[:, cols] - a[:, m, 1:2]
        u = (dx * tx[:, m, None] + dy * ty[:, m, None]) / length[:, m, None]
        v = np.abs(dx * ty[:, m, None] - dy * tx[:, m, None])
        half = h0[:, m, None] + u * (h1 - h0)[:, m, None]
        inside = (u >= 0.0) & (u <= 1.0) & (v < half)
        rows, k = np.nonzero(inside)
        if rows.size == 0:
            continue
        uu = u[rows, k]
        r = proj.radius0[rows, m] + uu * (proj.radius1[rows, m] - proj.radius0[rows, m])
        ratio = v[rows, k] / np.maximum(half[rows, k], 1e-6)
        front = (proj.depth0[rows, m] + uu * (proj.depth1[rows, m] - proj.depth0[rows, m])
                 - r * np.sqrt(np.clip(1.0 - ratio * ratio, 0.0, 1.0)))
        c = cols[k]
        hidden[rows[front < depth[rows, c]], c[front < depth[rows, c]]] = True
    return hidden
