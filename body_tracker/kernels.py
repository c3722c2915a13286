# SPDX-License-Identifier: BSD-3-Clause
"""Compiled inner loops of the projection and the measurements.

The tracker's cost is set by its samples: every particle reads a few hundred image
positions per camera and layer.  In numpy each step over (particles x samples) is a
pass over a large temporary array, and placement, visibility, occlusion and sampling
need dozens of such passes per sample; compiled, each sample is placed, tested and
read in registers once.  These loops are compiled by numba on first use (cached on
disk afterwards) and run over particles in parallel.

Every function here reads the per-particle, per-limb parameter array of
:class:`body_tracker.projection.LimbProjection` (columns below) and a sample layout
(limb, t, s); what each computes is defined in projection.py (positions, depth,
occlusion) and measurements.py (the measurements and their maps).  The tests hold a
plain reference implementation of the same definitions and assert equality.
"""

from __future__ import annotations

from functools import update_wrapper
import math
import os
import threading
from typing import Any

import numpy as np

# numba is imported, and these loops are compiled (or loaded from numba's cache), when one
# of them is first called, not when this module is imported: the synchronizer and replay
# nodes and the commands that never track import the module's names and constants
# without paying for numba's import.  Until then ``prange`` is ``range``: numba reads the
# name when it compiles, by which time it is numba's.
prange = range
_PENDING: list = []  # the loops in definition order, until they are compiled
_NUMBA: Any = None
_LOCK = threading.RLock()


def _numba() -> Any:
    """numba, imported once, with this package's threading layer."""
    global _NUMBA
    with _LOCK:
        if _NUMBA is None:
            import numba

            # numba's own thread pool, not OpenMP's: OpenMP threads spin at each loop's
            # end, which on a machine whose cores other processes also use (the replay and
            # synchronizer nodes, say) made steps slower, not faster.
            # NUMBA_THREADING_LAYER still decides.
            config: Any = numba.config  # attributes the stubs do not list
            if "NUMBA_THREADING_LAYER" not in os.environ:
                config.THREADING_LAYER = "workqueue"
            _NUMBA = numba
        return _NUMBA


def _compile_all() -> None:
    """Replace every pending loop by numba's dispatcher (once, in definition order).

    Each dispatcher compiles its loop, or loads it from numba's cache, on its own first call.
    """
    global prange
    with _LOCK:
        if not _PENDING:
            return
        numba = _numba()
        prange = numba.prange
        here = globals()
        for loop in _PENDING:
            here[loop.name] = numba.njit(**loop.options)(loop.__wrapped__)
        _PENDING.clear()


class _Loop:
    """A loop numba compiles on the first call of any loop here (see the note above)."""

    def __init__(self, fn, options: dict):
        update_wrapper(self, fn)
        self.name = fn.__name__
        self.options = options

    def __call__(self, *args: Any) -> Any:
        _compile_all()
        return globals()[self.name](*args)


def njit(**options):
    """numba.njit(**options), applied when the loops are first called."""

    def wrap(fn) -> Any:
        loop = _Loop(fn, options)
        _PENDING.append(loop)
        return loop

    return wrap


# The per-sample loops: no Python division checks, and floating-point contraction and
# reassociation allowed (not "no NaNs": NaN positions of limbs behind a camera must fail
# the in-image tests).
# They also release the GIL, so a node's message callbacks run while a step computes.
_FAST: dict[str, Any] = dict(
    cache=True,
    parallel=True,
    nogil=True,
    error_model="numpy",
    fastmath={"nsz", "arcp", "contract", "reassoc"},
)


def set_threads(count: int = 0) -> int:
    """Threads the parallel loops use (0: one per core, as numba starts with); returns it."""
    numba = _numba()
    most = int(numba.config.NUMBA_NUM_THREADS)
    count = most if count <= 0 else min(int(count), most)
    numba.set_num_threads(count)
    return count


# Columns of LimbProjection.params.
P0X, P0Y, C1X, C1Y, C2X, C2Y, H0, DH, NX, NY, Z0, ZC1, ZC2, R0, DR, P2X, P2Y, Z2, VIEW = range(19)
N_PARAMS = 19
SLAB = 13  # columns of _slabs's rows: the t range, the slab's coefficients and limits


@njit(cache=True)
def _boxes(pn, boxes):
    """Image bounding box (x0, y0, x1, y1) of every limb of one particle; empty if not finite."""
    for m in range(pn.shape[0]):
        p = pn[m]
        reach = max(abs(p[H0]), abs(p[H0] + p[DH])) + 1.0
        bx = p[P0X] + 0.5 * p[C1X]
        by = p[P0Y] + 0.5 * p[C1Y]
        x0 = min(p[P0X], min(bx, p[P2X])) - reach
        x1 = max(p[P0X], max(bx, p[P2X])) + reach
        y0 = min(p[P0Y], min(by, p[P2Y])) - reach
        y1 = max(p[P0Y], max(by, p[P2Y])) + reach
        if math.isfinite(x0) and math.isfinite(x1) and math.isfinite(y0) and math.isfinite(y1):
            boxes[m, 0] = x0
            boxes[m, 1] = y0
            boxes[m, 2] = x1
            boxes[m, 3] = y1
        else:
            boxes[m, 0] = np.inf
            boxes[m, 1] = np.inf
            boxes[m, 2] = -np.inf
            boxes[m, 3] = -np.inf


@njit(cache=True, inline="always")
def _clip(lo, hi, a, b, low, high):
    """[lo, hi] intersected with the t where low <= a + b t <= high."""
    if abs(b) < 1e-12:
        return (lo, hi) if low <= a <= high else (1.0, 0.0)
    inv = 1.0 / b
    t0, t1 = (low - a) * inv, (high - a) * inv
    if t0 > t1:
        t0, t1 = t1, t0
    return max(lo, t0), min(hi, t1)


@njit(cache=True, inline="always")
def _slab(lo, hi, qx, qy, ex, ey, pm, band_m, reach, half_m):
    """Narrow [lo, hi] to the t where a line's point comes within reach of limb m's band.

    [lo, hi] intersected with the t at which the point q + t e lies within ``reach``
    of limb m's straight band: in m's chord frame (u along, v across, as _covers
    measures them) the band lies in 0 <= u <= length, |v| <= half_m.
    """
    dx, dy, inv = band_m[0], band_m[1], band_m[2]
    rx, ry = qx - pm[P0X], qy - pm[P0Y]
    length = 1.0 / inv
    lo, hi = _clip(
        lo, hi, (rx * dx + ry * dy) * inv, (ex * dx + ey * dy) * inv, -reach, length + reach
    )
    return _clip(
        lo,
        hi,
        (rx * dy - ry * dx) * inv,
        (ex * dy - ey * dx) * inv,
        -(half_m + reach),
        half_m + reach,
    )


@njit(**_FAST)
def occluders(params):
    """Image boxes, occlusion candidates, bands and t ranges of every limb of every particle.

    Per particle: every limb's image box (N, L, 4: x0, y0, x1, y1); for every limb k
    the other limbs that can hide part of it (cand (N, L, L), n_cand (N, L)); and each
    limb's straight band as occluder (N, L, 6: dx, dy of the chord, 1 / length,
    1 / length^2, and the least and greatest depth of its front surface).

    Limb m can hide part of limb k only if their boxes overlap, m's nearest surface is
    nearer the camera than k's farthest axis point, and some sample of k can fall in m's
    straight band.  ``span`` (N, L, L, 2) holds, per candidate, the range of k's t
    outside which none of k's samples can fall in m's band (the chord point at t is
    farther than k's larger half-width and its axis's bulge from it).
    """
    n_part, n_limbs = params.shape[0], params.shape[1]
    boxes = np.empty((n_part, n_limbs, 4))
    span = np.empty((n_part, n_limbs, n_limbs, 2))  # only the first n_cand are read
    cand = np.empty((n_part, n_limbs, n_limbs), np.int64)
    n_cand = np.empty((n_part, n_limbs), np.int64)
    band = np.empty((n_part, n_limbs, 6))
    scratch = np.empty((n_part, n_limbs, 3))  # reach, nearest surface, farthest axis depth
    for n in prange(n_part):
        pn = params[n]
        bx = boxes[n]
        sc = scratch[n]
        _boxes(pn, bx)
        for k in range(n_limbs):
            p = pn[k]
            bulge = 0.25 * math.sqrt(p[C2X] * p[C2X] + p[C2Y] * p[C2Y])
            sc[k, 0] = max(abs(p[H0]), abs(p[H0] + p[DH])) + bulge + 1.0
            zb = p[Z0] + 0.5 * p[ZC1]  # the depth curve lies within its control values
            sc[k, 1] = min(p[Z0], min(zb, p[Z2])) - max(abs(p[R0]), abs(p[R0] + p[DR]))
            sc[k, 2] = max(p[Z0], max(zb, p[Z2]))
            dx = p[P2X] - p[P0X]
            dy = p[P2Y] - p[P0Y]
            length = max(math.sqrt(dx * dx + dy * dy), 1e-6)
            band[n, k, 0] = dx
            band[n, k, 1] = dy
            band[n, k, 2] = 1.0 / length
            band[n, k, 3] = 1.0 / (length * length)
            # bounds of the band's front surface depth as _covers computes it (axis depth linear
            # between the ends less at most the larger radius)
            band[n, k, 4] = min(p[Z0], p[Z2]) - max(abs(p[R0]), abs(p[R0] + p[DR]))
            band[n, k, 5] = max(p[Z0], p[Z2])
        for k in range(n_limbs):
            c = 0
            pk = pn[k]
            for m in range(n_limbs):
                if k == m or not (
                    bx[k, 0] <= bx[m, 2]
                    and bx[m, 0] <= bx[k, 2]
                    and bx[k, 1] <= bx[m, 3]
                    and bx[m, 1] <= bx[k, 3]
                ):
                    continue
                if sc[m, 1] >= sc[k, 2]:
                    continue
                pm = pn[m]
                # k's samples lie within reach of its chord p0 + t (p2 - p0): the t where that
                # chord point comes within reach of m's band, tested in m's own frame (its
                # band lies in 0 <= u <= length, |v| <= the larger half-width there)
                half_m = max(abs(pm[H0]), abs(pm[H0] + pm[DH]))
                ex, ey = pk[P2X] - pk[P0X], pk[P2Y] - pk[P0Y]
                lo, hi = _slab(
                    0.0, 1.0, pk[P0X], pk[P0Y], ex, ey, pm, band[n, m], sc[k, 0], half_m
                )
                if not lo <= hi:
                    continue
                cand[n, k, c] = m
                span[n, k, c, 0] = lo
                span[n, k, c, 1] = hi
                c += 1
            n_cand[n, k] = c
    return boxes, cand, n_cand, band, span


@njit(cache=True, inline="always")
def _covers(pn, band_m, m, x, y, depth):
    """Whether limb m hides the point (x, y) at ``depth``.

    True if limb m (its band row ``band_m``) covers (x, y) with its straight band and
    its front surface there is nearer the camera than ``depth``.
    """
    if depth <= band_m[4]:  # nearer than all of m's front surface
        return False
    rx = x - pn[m, P0X]
    ry = y - pn[m, P0Y]
    u = (rx * band_m[0] + ry * band_m[1]) * band_m[3]
    if u < 0.0 or u > 1.0:
        return False
    v = abs(rx * band_m[1] - ry * band_m[0]) * band_m[2]
    half = pn[m, H0] + u * pn[m, DH]
    if not v < half:
        return False
    if depth > band_m[5]:  # farther than all of it
        return True
    ratio = v / max(half, 1e-6)
    front = (
        pn[m, Z0]
        + u * (pn[m, Z2] - pn[m, Z0])
        - (pn[m, R0] + u * pn[m, DR]) * math.sqrt(max(0.0, 1.0 - ratio * ratio))
    )
    return front < depth


@njit(cache=True, inline="always")
def _pixel(x, y, x0, y0, rw, rh):
    """Index of the region pixel nearest (x, y) (x, y >= 0 here: truncation rounds)."""
    ix = min(max(int(x + 0.5) - x0, 0), rw - 1)
    iy = min(max(int(y + 0.5) - y0, 0), rh - 1)
    return iy * rw + ix


def orientation_bounds(bins: int) -> np.ndarray:
    """Boundaries between the edge and ridge orientations.

    (bins, 2) unit vectors at the angles (b + 1/2) pi / bins: the boundaries between
    the orientations k pi / bins that _orientation_bin tells apart.
    """
    a = (np.arange(bins) + 0.5) * np.pi / bins
    return np.ascontiguousarray(np.stack([np.cos(a), np.sin(a)], axis=1))


@njit(cache=True, inline="always")
def _orientation_bin(nx, ny, bounds):
    """Nearest orientation bin of a direction.

    Nearest of the orientations k pi / bins (mod pi) to the direction (nx, ny): the
    number of boundaries (``bounds``) its angle in [0, pi) exceeds, found by the sign of
    cross products (an arctangent per limb cost more than its samples' reads).
    """
    bins = bounds.shape[0]
    if not math.isfinite(nx + ny):
        return 0
    if ny < 0.0:
        nx, ny = -nx, -ny
    count = 0
    for b in range(bins):
        if bounds[b, 0] * ny - bounds[b, 1] * nx > 0.0:
            count += 1
    return count % bins


TSAI, OPENCV = 0, 1  # camera model codes of Camera.kernel_model()


@njit(cache=True, inline="always")
def _project(cam, kind, px, py, pz):
    """Project one world point with the camera's exact model.

    Pixel (u, v), local scale (pixels per metre) and depth of a world point; the
    numbers of camera.py's exact projection (NaN pixels behind the camera).
    """
    xc = cam[0] * px + cam[1] * py + cam[2] * pz + cam[9]
    yc = cam[3] * px + cam[4] * py + cam[5] * pz + cam[10]
    zc = cam[6] * px + cam[7] * py + cam[8] * pz + cam[11]
    if not zc > 1e-9:
        return np.nan, np.nan, np.nan, zc
    x = xc / zc
    y = yc / zc
    if kind == TSAI:
        f, k, sx, dpx, dpy, cx, cy = cam[12], cam[13], cam[14], cam[15], cam[16], cam[17], cam[18]
        ru = math.sqrt(x * x + y * y) * f
        factor = 1.0
        w = k * ru * ru
        if k != 0.0 and ru > 1e-12 and abs(w) < 0.05:
            # Ru = Rd (1 + k Rd^2) as g = Rd / Ru: w g^3 + g - 1 = 0.  Start from its series
            # 1 - w + 3 w^2 (relative error under 12 |w|^3); Newton's error falls as
            # 0.15 e^2 here, so three steps reach the rounding of camera.distort_radius.
            g = 1.0 - w + 3.0 * w * w
            for _ in range(3):
                g2 = g * g
                g -= (g * (1.0 + w * g2) - 1.0) / (1.0 + 3.0 * w * g2)
            factor = g
        elif k != 0.0 and ru > 1e-12:  # camera.distort_radius's closed form
            a = 1.0 / math.sqrt(3.0 * abs(k))
            b = 1.5 * ru * math.sqrt(3.0 * abs(k))
            if k > 0.0:
                rd = 2.0 * a * math.sinh(math.asinh(b) / 3.0)
            elif b <= 1.0:
                rd = 2.0 * a * math.sin(math.asin(b) / 3.0)
            else:
                rd = np.nan
            factor = rd / ru
        u = sx * f * x * factor / dpx + cx
        v = f * y * factor / dpy + cy
        return u, v, f / dpy * factor / zc, zc
    fx, skew, cx, fy, cy = cam[12], cam[13], cam[14], cam[15], cam[16]
    k1, k2, p1, p2, k3, k4, k5, k6 = (
        cam[17],
        cam[18],
        cam[19],
        cam[20],
        cam[21],
        cam[22],
        cam[23],
        cam[24],
    )
    r2 = x * x + y * y
    radial = (1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))) / (1.0 + r2 * (k4 + r2 * (k5 + r2 * k6)))
    xd = x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x)
    yd = y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y
    return fx * xd + skew * yd + cx, fy * yd + cy, fy * radial / zc, zc


@njit(**_FAST)
def limb_params(start, end, cross1, cross2, radii0, radii1, center, cam, kind):
    """Projected parameters of every limb of every particle.

    LimbProjection.params (N, L, N_PARAMS) of every limb of every particle (see
    projection.py for what each column means).
    """
    n_part, n_limbs = start.shape[0], start.shape[1]
    out = np.empty((n_part, n_limbs, N_PARAMS))
    for n in prange(n_part):
        for k in range(n_limbs):
            sx, sy, sz = start[n, k, 0], start[n, k, 1], start[n, k, 2]
            ex, ey, ez = end[n, k, 0], end[n, k, 1], end[n, k, 2]
            ax, ay, az = ex - sx, ey - sy, ez - sz
            an = math.sqrt(ax * ax + ay * ay + az * az)
            ax, ay, az = ax / an, ay / an, az / an
            mx, my, mz = 0.5 * (sx + ex), 0.5 * (sy + ey), 0.5 * (sz + ez)
            tx, ty, tz = center[0] - mx, center[1] - my, center[2] - mz
            wx, wy, wz = ay * tz - az * ty, az * tx - ax * tz, ax * ty - ay * tx
            wn = math.sqrt(wx * wx + wy * wy + wz * wz)
            if wn > 1e-12:  # the silhouette direction; seen exactly end-on, any normal
                wx, wy, wz = wx / wn, wy / wn, wz / wn
            else:
                wx, wy, wz = cross1[n, k, 0], cross1[n, k, 1], cross1[n, k, 2]
            c1 = cross1[n, k, 0] * wx + cross1[n, k, 1] * wy + cross1[n, k, 2] * wz
            c2 = cross2[n, k, 0] * wx + cross2[n, k, 1] * wy + cross2[n, k, 2] * wz
            r0 = math.sqrt((radii0[k, 0] * c1) ** 2 + (radii0[k, 1] * c2) ** 2)
            r1 = math.sqrt((radii1[k, 0] * c1) ** 2 + (radii1[k, 1] * c2) ** 2)
            u0, v0, k0, z0 = _project(cam, kind, sx, sy, sz)
            u1, v1, _, z1 = _project(cam, kind, mx, my, mz)
            u2, v2, k2, z2 = _project(cam, kind, ex, ey, ez)
            dx, dy = u2 - u0, v2 - v0
            dn = math.sqrt(dx * dx + dy * dy)
            if dn > 1e-9:
                dx, dy = dx / dn, dy / dn
            else:
                dx, dy = 1.0, 0.0
            o = out[n, k]
            o[P0X], o[P0Y] = u0, v0
            o[C1X], o[C1Y] = 4.0 * u1 - 3.0 * u0 - u2, 4.0 * v1 - 3.0 * v0 - v2
            o[C2X], o[C2Y] = 2.0 * (u0 + u2) - 4.0 * u1, 2.0 * (v0 + v2) - 4.0 * v1
            o[H0] = r0 * k0
            o[DH] = r1 * k2 - r0 * k0
            o[NX], o[NY] = -dy, dx
            o[Z0] = z0
            o[ZC1] = 4.0 * z1 - 3.0 * z0 - z2
            o[ZC2] = 2.0 * (z0 + z2) - 4.0 * z1
            o[R0] = r0
            o[DR] = r1 - r0
            o[P2X], o[P2Y] = u2, v2
            o[Z2] = z2
            tn = math.sqrt(tx * tx + ty * ty + tz * tz)
            o[VIEW] = abs(ax * tx + ay * ty + az * tz) / tn  # |cos| of axis and line of sight
    return out


@njit(cache=True, nogil=True)
def extents(params, width, height, pad):
    """Mean image length and width of every limb, and the pixel box of all samples.

    Mean image length and width (L,) of every limb over the particles where they are
    finite, and the level-0 pixel box (x0, y0, x1, y1), inclusive and clipped to the
    image, holding every sample of every particle: each limb's control polygon (the
    quadratic axis lies in the hull of p0, p0 + c1 / 2 and p2) widened by its larger
    half-width and ``pad``.
    """
    n_part, n_limbs = params.shape[0], params.shape[1]
    length = np.zeros(n_limbs)
    wide = np.zeros(n_limbs)
    n_len = np.zeros(n_limbs)
    n_wide = np.zeros(n_limbs)
    lo_x, lo_y, hi_x, hi_y = np.inf, np.inf, -np.inf, -np.inf
    for n in range(n_part):
        for k in range(n_limbs):
            p = params[n, k]
            ln = math.hypot(p[P2X] - p[P0X], p[P2Y] - p[P0Y])
            if math.isfinite(ln):
                length[k] += ln
                n_len[k] += 1
            wd = 2.0 * p[H0] + p[DH]
            if math.isfinite(wd):
                wide[k] += wd
                n_wide[k] += 1
            reach = max(abs(p[H0]), abs(p[H0] + p[DH])) + pad
            bx = p[P0X] + 0.5 * p[C1X]
            by = p[P0Y] + 0.5 * p[C1Y]
            x0 = min(p[P0X], min(bx, p[P2X])) - reach
            x1 = max(p[P0X], max(bx, p[P2X])) + reach
            y0 = min(p[P0Y], min(by, p[P2Y])) - reach
            y1 = max(p[P0Y], max(by, p[P2Y])) + reach
            if math.isfinite(x0 + x1 + y0 + y1):
                lo_x, hi_x = min(lo_x, x0), max(hi_x, x1)
                lo_y, hi_y = min(lo_y, y0), max(hi_y, y1)
    for k in range(n_limbs):
        length[k] = length[k] / n_len[k] if n_len[k] > 0 else 0.0
        wide[k] = wide[k] / n_wide[k] if n_wide[k] > 0 else 0.0
    box = np.zeros(4, np.int64)
    if math.isfinite(lo_x + hi_x + lo_y + hi_y):
        box[0] = min(max(int(math.floor(lo_x)), 0), width - 1)
        box[1] = min(max(int(math.floor(lo_y)), 0), height - 1)
        box[2] = max(min(max(int(math.ceil(hi_x)), 0), width - 1), box[0])
        box[3] = max(min(max(int(math.ceil(hi_y)), 0), height - 1), box[1])
    return length, wide, box


@njit(cache=True, inline="always")
def _limb(pn, k):
    """The columns of limb k that place its samples, read once per limb."""
    return (
        pn[k, P0X],
        pn[k, C1X],
        pn[k, C2X],
        pn[k, P0Y],
        pn[k, C1Y],
        pn[k, C2Y],
        pn[k, H0],
        pn[k, DH],
        pn[k, NX],
        pn[k, NY],
        pn[k, Z0],
        pn[k, ZC1],
        pn[k, ZC2],
        pn[k, R0],
        pn[k, DR],
    )


@njit(cache=True, inline="always")
def _position(lk, tj, sj):
    """Image position of the sample (t, s) of a limb (``lk`` from _limb)."""
    ax, bx, cx, ay, by, cy, h0, dh, nx, ny = (
        lk[0],
        lk[1],
        lk[2],
        lk[3],
        lk[4],
        lk[5],
        lk[6],
        lk[7],
        lk[8],
        lk[9],
    )
    hw = sj * (h0 + dh * tj)
    return ax + tj * (bx + tj * cx) + hw * nx, ay + tj * (by + tj * cy) + hw * ny


@njit(cache=True, inline="always")
def _search(t, j0, j1, value, right):
    """First j in [j0, j1) with t[j] >= value (``right``: > value); t ascends there."""
    lo, hi = j0, j1
    while lo < hi:
        mid = (lo + hi) >> 1
        if t[mid] < value or (right and t[mid] == value):
            lo = mid + 1
        else:
            hi = mid
    return lo


@njit(cache=True, inline="always")
def _slabs(pn, n, k, count, cand, band, span, slab):
    """Per candidate i of limb k, slab[i]: what _mark_hidden needs for any run of k.

    A run's samples lie within the axis's bulge (and 1 pixel) of the straight line
    q + t e, q = p0 + s h0 n, e = p2 - p0 + s dh n.  In candidate m's chord frame (u
    along, v across, in pixels, as _slab measures them) that line is
    u = U0 + s U1 + t (E0 + s E1) and v = V0 + s V1 + t (F0 + s F1).  Row i holds the
    candidate's span, U0, U1, E0, E1, V0, V1, F0, F1, and the limits -reach,
    length + reach (for u) and half_m + reach (for |v|), in pixels.
    """
    pk = pn[k]
    reach = 0.25 * math.sqrt(pk[C2X] * pk[C2X] + pk[C2Y] * pk[C2Y]) + 1.0
    ex, ey = pk[P2X] - pk[P0X], pk[P2Y] - pk[P0Y]
    hx, hy = pk[H0] * pk[NX], pk[H0] * pk[NY]
    gx, gy = pk[DH] * pk[NX], pk[DH] * pk[NY]
    for i in range(count):
        m = cand[n, k, i]
        pm = pn[m]
        dx, dy, inv = band[n, m, 0], band[n, m, 1], band[n, m, 2]
        rx, ry = pk[P0X] - pm[P0X], pk[P0Y] - pm[P0Y]
        row = slab[i]
        row[0] = span[n, k, i, 0]
        row[1] = span[n, k, i, 1]
        row[2] = (rx * dx + ry * dy) * inv
        row[3] = (hx * dx + hy * dy) * inv
        row[4] = (ex * dx + ey * dy) * inv
        row[5] = (gx * dx + gy * dy) * inv
        row[6] = (rx * dy - ry * dx) * inv
        row[7] = (hx * dy - hy * dx) * inv
        row[8] = (ex * dy - ey * dx) * inv
        row[9] = (gx * dy - gy * dx) * inv
        row[10] = -reach
        row[11] = 1.0 / inv + reach
        row[12] = max(abs(pm[H0]), abs(pm[H0] + pm[DH])) + reach


@njit(cache=True, inline="always")
def _mark_hidden(pn, lk, n, k, count, t, s, j0, j1, cand, band, slab, hidden):
    """Mark the samples of one run that another limb hides.

    hidden[j - j0] for the samples j of one run [j0, j1) of limb k (one s, t
    ascending): True where a candidate limb hides it.

    The run's samples lie within the axis's bulge of the straight line
    p0 + s h0 n + t (p2 - p0 + s dh n); each candidate is tested only on the samples whose
    point of that line comes within reach of its band (and within its span), found by
    bisection, so a sample is visited once per candidate that can reach it.
    """
    if count == 0 or j1 <= j0:
        for j in range(j0, j1):
            hidden[j - j0] = False
        return
    sr = s[j0]
    z0, zc1, zc2, r0, dr = lk[10], lk[11], lk[12], lk[13], lk[14]
    for j in range(j0, j1):
        hidden[j - j0] = False
    for i in range(count):
        m = cand[n, k, i]
        band_m = band[n, m]
        sp = slab[i]
        lo, hi = _clip(sp[0], sp[1], sp[2] + sr * sp[3], sp[4] + sr * sp[5], sp[10], sp[11])
        lo, hi = _clip(lo, hi, sp[6] + sr * sp[7], sp[8] + sr * sp[9], -sp[12], sp[12])
        if not lo <= hi:
            continue
        for j in range(_search(t, j0, j1, lo, False), _search(t, j0, j1, hi, True)):
            if hidden[j - j0]:
                continue
            tj = t[j]
            x, y = _position(lk, tj, sr)
            depth = (
                z0 + tj * (zc1 + tj * zc2) - (r0 + dr * tj) * math.sqrt(max(0.0, 1.0 - sr * sr))
            )
            hidden[j - j0] = _covers(pn, band_m, m, x, y, depth)


@njit(cache=True, inline="always")
def _visible(lk, tj, sj, hidden, margin, xmax, ymax):
    """Image position of the sample (t, s) of a limb, and whether it counts.

    It counts when inside the image by ``margin`` and not ``hidden``.
    """
    x, y = _position(lk, tj, sj)
    return x, y, x >= margin and x <= xmax and y >= margin and y <= ymax and not hidden


# The kernels below share one loop: per particle n, limb k and run r of k's samples,
# _mark_hidden decides which samples another limb hides; then each sample j is placed
# (projection.py) and, if inside the image by ``margin`` and not hidden, read at the
# nearest region pixel of the kernel's maps (measurements.py).  A layout's runs: see
# projection.Layout.


@njit(**_FAST)
def place(
    params,
    runs,
    limb_runs,
    longest,
    t,
    s,
    occlusion,
    w,
    h,
    margin,
    boxes,
    cand,
    n_cand,
    band,
    span,
):
    """Positions (N, S) x, y and visibility of a layout for every particle."""
    n_part, n_limbs = params.shape[0], params.shape[1]
    n_s = t.size
    xs = np.zeros((n_part, n_s))
    ys = np.zeros((n_part, n_s))
    valid = np.zeros((n_part, n_s), np.bool_)
    xmax, ymax = w - 1.0 - margin, h - 1.0 - margin
    for n in prange(n_part):
        pn = params[n]
        hidden = np.empty(longest, np.bool_)  # _mark_hidden sets each run's part
        slab = np.empty((n_limbs, SLAB))  # _slabs sets each limb's candidates' rows
        for k in range(n_limbs):
            lk = _limb(pn, k)
            count = n_cand[n, k] if occlusion else 0
            _slabs(pn, n, k, count, cand, band, span, slab)
            for r in range(limb_runs[k], limb_runs[k + 1]):
                j0, j1 = runs[r], runs[r + 1]
                _mark_hidden(pn, lk, n, k, count, t, s, j0, j1, cand, band, slab, hidden)
                for j in range(j0, j1):
                    x, y, valid[n, j] = _visible(
                        lk, t[j], s[j], hidden[j - j0], margin, xmax, ymax
                    )
                    if math.isfinite(x) and math.isfinite(y):
                        xs[n, j] = x
                        ys[n, j] = y
    return xs, ys, valid


@njit(**_FAST)
def edge_sums(
    params,
    runs,
    limb_runs,
    longest,
    t,
    s,
    occlusion,
    w,
    h,
    margin,
    boxes,
    cand,
    n_cand,
    band,
    span,
    x0,
    y0,
    rw,
    rh,
    edge_map,
    bounds,
):
    """Per-limb sums and counts of the edge map over the visible silhouette samples.

    Per-limb sums and counts of the edge map over each particle's visible silhouette
    samples, read at the orientation of each silhouette line's normal (``edge_map`` is
    (region pixels, bins) flattened).
    """
    n_part, n_limbs = params.shape[0], params.shape[1]
    plane = rw * rh
    sums = np.zeros((n_part, n_limbs))
    counts = np.zeros((n_part, n_limbs), np.int64)
    xmax, ymax = w - 1.0 - margin, h - 1.0 - margin
    for n in prange(n_part):
        pn = params[n]
        hidden = np.empty(longest, np.bool_)  # _mark_hidden sets each run's part
        slab = np.empty((n_limbs, SLAB))  # _slabs sets each limb's candidates' rows
        for k in range(n_limbs):
            lk = _limb(pn, k)
            nx, ny = pn[k, NX], pn[k, NY]
            taper = pn[k, DH] / max(
                math.hypot(pn[k, P2X] - pn[k, P0X], pn[k, P2Y] - pn[k, P0Y]), 1e-6
            )
            bin_pos = _orientation_bin(
                nx - taper * ny, ny + taper * nx, bounds
            )  # the silhouette lines converge
            bin_neg = _orientation_bin(nx + taper * ny, ny - taper * nx, bounds)
            count = n_cand[n, k] if occlusion else 0
            _slabs(pn, n, k, count, cand, band, span, slab)
            acc = 0.0
            cnt = 0
            for r in range(limb_runs[k], limb_runs[k + 1]):
                j0, j1 = runs[r], runs[r + 1]
                _mark_hidden(pn, lk, n, k, count, t, s, j0, j1, cand, band, slab, hidden)
                for j in range(j0, j1):
                    x, y, ok = _visible(lk, t[j], s[j], hidden[j - j0], margin, xmax, ymax)
                    if not ok:
                        continue
                    acc += edge_map[
                        (bin_pos if s[j] > 0.0 else bin_neg) * plane + _pixel(x, y, x0, y0, rw, rh)
                    ]
                    cnt += 1
            sums[n, k] = acc
            counts[n, k] = cnt
    return sums, counts


@njit(**_FAST)
def area_sums(
    params,
    runs,
    limb_runs,
    longest,
    t,
    s,
    occlusion,
    w,
    h,
    margin,
    boxes,
    cand,
    n_cand,
    band,
    span,
    x0,
    y0,
    rw,
    rh,
    foreground,
    ridge_maps,
    ridge_level,
    bounds,
    colours,
    channels,
    reference,
    reference_ok,
):
    """Per-limb sums of the area measurements over the visible interior samples.

    Per-limb sums over each particle's visible interior samples of: the foreground
    map (if not empty), the ridge map of the limb's level at the limb normal's orientation
    (if not empty) and template agreement 1 - mean |colour - reference| (if ``colours``
    is not empty; counted only where the reference was visible).  ``ridge_maps`` and
    ``colours`` may also be None, which the compiler knows: that loop has no test per
    sample for them (measurements.measure passes None for edge + background alone).
    """
    n_part, n_limbs = params.shape[0], params.shape[1]
    use_fg = foreground.size > 0
    use_ridge = ridge_maps is not None and ridge_maps.size > 0
    use_tpl = colours is not None and colours.size > 0
    plane = rw * rh
    bins = bounds.shape[0]
    counts = np.zeros((n_part, n_limbs), np.int64)
    fg_sums = np.zeros((n_part, n_limbs))
    ridge_sums = np.zeros((n_part, n_limbs))
    tpl_sums = np.zeros((n_part, n_limbs))
    tpl_counts = np.zeros((n_part, n_limbs), np.int64)
    xmax, ymax = w - 1.0 - margin, h - 1.0 - margin
    # limb-major: every particle's samples of one limb read one small part of the maps,
    # which stays in the cache; particle-major order reads the whole body's region per
    # particle, the same sums at several times the cost where limbs are large (the edge
    # loop reads one orientation plane per limb side, and particle-major suits it)
    for k in range(n_limbs):
        for n in prange(n_part):
            pn = params[n]
            hidden = np.empty(longest, np.bool_)  # _mark_hidden sets each run's part
            slab = np.empty((n_limbs, SLAB))  # _slabs sets the candidates' rows
            lk = _limb(pn, k)
            ridge_off = 0
            if ridge_maps is not None and use_ridge:
                ridge_off = ridge_level[k] * plane * bins + _orientation_bin(
                    pn[k, NX], pn[k, NY], bounds
                )
            count = n_cand[n, k] if occlusion else 0
            _slabs(pn, n, k, count, cand, band, span, slab)
            cnt = 0
            fg_acc = 0.0
            ridge_acc = 0.0
            tpl_acc = 0.0
            tpl_cnt = 0
            for r in range(limb_runs[k], limb_runs[k + 1]):
                j0, j1 = runs[r], runs[r + 1]
                _mark_hidden(pn, lk, n, k, count, t, s, j0, j1, cand, band, slab, hidden)
                for j in range(j0, j1):
                    x, y, ok = _visible(lk, t[j], s[j], hidden[j - j0], margin, xmax, ymax)
                    if not ok:
                        continue
                    q = _pixel(x, y, x0, y0, rw, rh)
                    cnt += 1
                    if use_fg:
                        fg_acc += foreground[q]
                    if ridge_maps is not None and use_ridge:
                        ridge_acc += ridge_maps[ridge_off + q * bins]
                    if colours is not None and use_tpl and reference_ok[j]:
                        d = 0.0
                        for c in range(channels):
                            d += abs(colours[q * channels + c] - reference[j * channels + c])
                        tpl_acc += 1.0 - d / channels
                        tpl_cnt += 1
            counts[n, k] = cnt
            fg_sums[n, k] = fg_acc
            ridge_sums[n, k] = ridge_acc
            tpl_sums[n, k] = tpl_acc
            tpl_counts[n, k] = tpl_cnt
    return counts, fg_sums, ridge_sums, tpl_sums, tpl_counts


COVER_CELL = 16.0  # pixels: the grid coverage files the foreground points in


@njit(cache=True, nogil=True)
def _point_grid(px, py, cell):
    """The points filed by grid cell: origin, size, cell starts (CSR) and point order."""
    n_pts = px.size
    gx0, gy0 = math.floor(px.min()), math.floor(py.min())
    nx = int((px.max() - gx0) // cell) + 1
    ny = int((py.max() - gy0) // cell) + 1
    key = np.empty(n_pts, np.int64)
    for q in range(n_pts):
        key[q] = int((py[q] - gy0) // cell) * nx + int((px[q] - gx0) // cell)
    order = np.argsort(key, kind="mergesort")
    starts = np.zeros(nx * ny + 1, np.int64)
    for q in range(n_pts):
        starts[key[q] + 1] += 1
    for c in range(nx * ny):
        starts[c + 1] += starts[c]
    return gx0, gy0, nx, ny, starts, order


@njit(**_FAST)
def coverage(params, px, py, margin):
    """Fraction (N,) of the points (px, py) inside some limb's straight band (+ margin).

    Each limb tests only the points filed in the grid cells its box (+ margin) overlaps,
    and a point once covered is not tested again: the cost follows the points near each
    limb, not all points times all limbs.
    """
    n_part, n_limbs = params.shape[0], params.shape[1]
    n_pts = px.size
    out = np.zeros(n_part)
    if n_pts == 0:
        return out
    gx0, gy0, nx, ny, starts, order = _point_grid(px, py, COVER_CELL)
    all_boxes = np.empty((n_part, n_limbs, 4))
    seen = np.zeros((n_part, n_pts), np.bool_)
    for n in prange(n_part):
        pn = params[n]
        boxes = all_boxes[n]
        _boxes(pn, boxes)
        hit = seen[n]
        covered = 0
        for m in range(n_limbs):
            bx0, by0 = boxes[m, 0] - margin, boxes[m, 1] - margin
            bx1, by1 = boxes[m, 2] + margin, boxes[m, 3] + margin
            if not (bx0 <= bx1 and by0 <= by1):
                continue  # no box (a limb not finite)
            fx0, fx1 = (bx0 - gx0) / COVER_CELL, (bx1 - gx0) / COVER_CELL
            fy0, fy1 = (by0 - gy0) / COVER_CELL, (by1 - gy0) / COVER_CELL
            if fx1 < 0.0 or fy1 < 0.0 or fx0 >= nx or fy0 >= ny:
                continue  # clamped before the cast: a box may lie far off
            cx0, cx1 = int(max(fx0, 0.0)), int(min(fx1, nx - 1.0))
            cy0, cy1 = int(max(fy0, 0.0)), int(min(fy1, ny - 1.0))
            dx = pn[m, P2X] - pn[m, P0X]
            dy = pn[m, P2Y] - pn[m, P0Y]
            length = max(math.sqrt(dx * dx + dy * dy), 1e-6)
            for cy in range(cy0, cy1 + 1):
                for i in range(starts[cy * nx + cx0], starts[cy * nx + cx1 + 1]):
                    q = order[i]
                    if hit[q]:
                        continue
                    x, y = px[q], py[q]
                    if x < bx0 or x > bx1 or y < by0 or y > by1:
                        continue
                    rx = x - pn[m, P0X]
                    ry = y - pn[m, P0Y]
                    u = (rx * dx + ry * dy) / (length * length)
                    if u < 0.0 or u > 1.0:
                        continue
                    if abs(rx * dy - ry * dx) / length <= pn[m, H0] + u * pn[m, DH] + margin:
                        hit[q] = True
                        covered += 1
        out[n] = covered / n_pts
    return out


@njit(cache=True, nogil=True, fastmath=True)
def steer_max(deriv, weights, scale):
    """Steered derivative responses, maximum over the colour channels.

    Steered responses of per-pixel derivatives of a 3-channel image, max over channels:
    out[y, x, b] = max_c |sum_d weights[d, b] deriv[y, x, 3 d + c]| * scale, for 2 (first
    derivatives Ix, Iy) or 3 (second derivatives Ixx, Iyy, Ixy) terms d.

    Serial: the tracker builds the cameras' maps in threads of its own, and numba's
    thread pool must not be entered from several threads at once.
    """
    h, w = deriv.shape[0], deriv.shape[1]
    n_d, bins = weights.shape
    out = np.empty((h, w, bins), np.float32)
    w0 = weights[0].copy()
    w1 = weights[1].copy()
    w2 = weights[2].copy() if n_d > 2 else np.zeros(bins, np.float32)
    for y in range(h):
        for x in range(w):
            g = deriv[y, x]
            a0, a1, a2 = g[0], g[1], g[2]
            b0, b1, b2 = g[3], g[4], g[5]
            c0 = g[6] if n_d > 2 else np.float32(0.0)
            c1 = g[7] if n_d > 2 else np.float32(0.0)
            c2 = g[8] if n_d > 2 else np.float32(0.0)
            o = out[y, x]
            for b in range(bins):
                r0 = abs(w0[b] * a0 + w1[b] * b0 + w2[b] * c0)
                r1 = abs(w0[b] * a1 + w1[b] * b1 + w2[b] * c1)
                r2 = abs(w0[b] * a2 + w1[b] * b2 + w2[b] * c2)
                o[b] = max(r0, max(r1, r2)) * scale
    return out


@njit(cache=True, inline="always")
def _sobel(img, c, y, ym, yp, x, xm, xp):
    """3x3 Sobel derivatives (Ix, Iy) / 8 of channel c at (x, y), neighbours given."""
    two, eighth = np.float32(2.0), np.float32(0.125)
    ix = (img[ym, xp, c] + two * img[y, xp, c] + img[yp, xp, c]) - (
        img[ym, xm, c] + two * img[y, xm, c] + img[yp, xm, c]
    )
    iy = (img[yp, xm, c] + two * img[yp, x, c] + img[yp, xp, c]) - (
        img[ym, xm, c] + two * img[ym, x, c] + img[ym, xp, c]
    )
    return ix * eighth, iy * eighth


@njit(cache=True, nogil=True, fastmath=True)
def steered_edges(img, channel_scale, weights, scale, x0, y0, width, height):
    """The edge map of one pyramid level's window of a 3-channel image, in one pass.

    out[b, y, x] = max_c |weights[0, b] Ix + weights[1, b] Iy| * channel_scale[c] * scale
    for the pixels (x0 + x, y0 + y) of ``img`` (H, W, 3), x < width, y < height, where
    Ix, Iy are 3x3 Sobel derivatives / 8 of channel c with reflected borders (as
    pyramid.gradient computes them).  Serial, like steer_max.
    """
    h, w = img.shape[0], img.shape[1]
    bins = weights.shape[1]
    out = np.empty((bins, height, width), np.float32)
    w0 = weights[0].copy()
    w1 = weights[1].copy()
    s0, s1, s2 = channel_scale[0], channel_scale[1], channel_scale[2]
    row = np.empty((6, width), np.float32)  # one output row's derivatives: Ix, Iy of each channel
    for oy in range(height):
        y = y0 + oy
        ym = y - 1 if y > 0 else 0  # BORDER_REFLECT: pixel -1 is pixel 0
        yp = y + 1 if y < h - 1 else h - 1
        for ox in range(width):
            x = x0 + ox
            xm = x - 1 if x > 0 else 0
            xp = x + 1 if x < w - 1 else w - 1
            ax, ay = _sobel(img, 0, y, ym, yp, x, xm, xp)
            bx, by = _sobel(img, 1, y, ym, yp, x, xm, xp)
            cx, cy = _sobel(img, 2, y, ym, yp, x, xm, xp)
            row[0, ox], row[1, ox] = ax * s0, ay * s0
            row[2, ox], row[3, ox] = bx * s1, by * s1
            row[4, ox], row[5, ox] = cx * s2, cy * s2
        for b in range(bins):  # each orientation's plane row written in order
            u, v = w0[b], w1[b]
            for ox in range(width):
                r0 = abs(u * row[0, ox] + v * row[1, ox])
                r1 = abs(u * row[2, ox] + v * row[3, ox])
                r2 = abs(u * row[4, ox] + v * row[5, ox])
                out[b, oy, ox] = max(r0, max(r1, r2)) * scale
    return out


@njit(cache=True, inline="always")
def _half_step(q, origin, size):
    """Bilinear taps (i0, i1, weight of i1) at q / 2 - origin, clamped (BORDER_REPLICATE)."""
    sq = 0.5 * q - origin
    i = int(math.floor(sq))
    return min(max(i, 0), size - 1), min(max(i + 1, 0), size - 1), np.float32(sq - i)


@njit(cache=True, nogil=True, fastmath=True)
def add_upsampled(fine, fx0, fy0, coarse, cx0, cy0):
    """fine[b] += the bilinear values of coarse[b] at q / 2 for every pixel q of fine.

    ``fine`` (B, H, W) holds a level's pixels from (fx0, fy0) on, ``coarse`` (B, h, w)
    the next coarser level's from (cx0, cy0) on; beyond coarse's border its edge
    pixels repeat (OpenCV's warpAffine with INTER_LINEAR and BORDER_REPLICATE computes the
    same).  Serial.
    """
    bins, height, width = fine.shape
    h, w = coarse.shape[1], coarse.shape[2]
    ix0 = np.empty(width, np.int64)
    ix1 = np.empty(width, np.int64)
    fx = np.empty(width, np.float32)
    for x in range(width):
        ix0[x], ix1[x], fx[x] = _half_step(fx0 + x, cx0, w)
    column = np.empty(w, np.float32)  # one row of coarse, interpolated between its rows first
    for b in range(bins):
        for y in range(height):
            iy0, iy1, fy = _half_step(fy0 + y, cy0, h)
            gy = np.float32(1.0) - fy
            for i in range(w):
                column[i] = coarse[b, iy0, i] * gy + coarse[b, iy1, i] * fy
            for x in range(width):
                a = column[ix0[x]]
                fine[b, y, x] += a + (column[ix1[x]] - a) * fx[x]


@njit(cache=True, inline="always")
def _taps(q, scale, origin, size):
    """Bilinear taps (i0, i1, weight of i1) at q * scale - origin, clamped (BORDER_REPLICATE)."""
    sq = q * scale - origin
    i = int(math.floor(sq))
    return min(max(i, 0), size - 1), min(max(i + 1, 0), size - 1), np.float32(sq - i)


@njit(cache=True, nogil=True, fastmath=True)
def add_foreground(total, bx0, by0, diff, ox, oy, level, threshold):
    """Add one level's foreground votes to ``total``.

    total[y, x] += 1 where the bilinear value of ``diff`` at level-0 pixel
    (bx0 + x, by0 + y) / 2**level exceeds ``threshold`` in some channel's magnitude.
    ``diff`` (h, w, 3) is one pyramid level's frame less its background, from level
    pixel (ox, oy) on; beyond its border its edge pixels repeat (as pyramid.upsample
    reads it).  The weights are OpenCV's four-term form.  Serial.
    """
    height, width = total.shape
    h, w = diff.shape[0], diff.shape[1]
    f = 1.0 / (1 << level)
    ix0 = np.empty(width, np.int64)
    ix1 = np.empty(width, np.int64)
    fx = np.empty(width, np.float32)
    for x in range(width):
        ix0[x], ix1[x], fx[x] = _taps(bx0 + x, f, ox, w)
    one = np.float32(1.0)
    for y in range(height):
        iy0, iy1, fy = _taps(by0 + y, f, oy, h)
        for x in range(width):
            a, b, gx = ix0[x], ix1[x], fx[x]
            w00, w01, w10, w11 = (one - gx) * (one - fy), gx * (one - fy), (one - gx) * fy, gx * fy
            best = np.float32(0.0)
            for c in range(3):
                v = (
                    diff[iy0, a, c] * w00
                    + diff[iy0, b, c] * w01
                    + diff[iy1, a, c] * w10
                    + diff[iy1, b, c] * w11
                )
                best = max(best, abs(v))
            if best > threshold:
                total[y, x] += one


@njit(**_FAST)
def forward_kinematics(states, parent, n_axes, axis, axis_dof, rest, translation, offset):
    """World rotation (N, J, 3, 3) and origin (N, J, 3) of every joint of every state.

    Joint j (parents before children) turns by R = R_1 R_2 ... rest, R_a the rotation
    about its unit ``axis[j, a]`` by the angle ``states[:, axis_dof[j, a]]`` (Rodrigues:
    I + sin K + (1 - cos) K^2), for a < n_axes[j]; a root (parent -1) sits at the states'
    ``translation[j]`` dofs (where >= 0) plus ``offset[j]``, a child at its parent's origin
    plus the parent's rotation of ``offset[j]`` (body.BodyModel.forward's definitions).
    """
    n, n_joints = states.shape[0], parent.shape[0]
    rot = np.empty((n, n_joints, 3, 3))
    pos = np.empty((n, n_joints, 3))
    for p in prange(n):
        local = np.empty((3, 3))
        turn = np.empty((3, 3))
        tmp = np.empty((3, 3))
        for j in range(n_joints):
            for r in range(3):
                for c in range(3):
                    local[r, c] = 1.0 if r == c else 0.0
            for a in range(n_axes[j]):
                x, y, z = axis[j, a, 0], axis[j, a, 1], axis[j, a, 2]
                angle = states[p, axis_dof[j, a]]
                s, v = math.sin(angle), 1.0 - math.cos(angle)
                # I + s K + v K^2 with K the cross-product matrix of (x, y, z)
                turn[0, 0] = 1.0 - v * (y * y + z * z)
                turn[0, 1] = -s * z + v * x * y
                turn[0, 2] = s * y + v * x * z
                turn[1, 0] = s * z + v * x * y
                turn[1, 1] = 1.0 - v * (x * x + z * z)
                turn[1, 2] = -s * x + v * y * z
                turn[2, 0] = -s * y + v * x * z
                turn[2, 1] = s * x + v * y * z
                turn[2, 2] = 1.0 - v * (x * x + y * y)
                for r in range(3):
                    for c in range(3):
                        tmp[r, c] = (
                            local[r, 0] * turn[0, c]
                            + local[r, 1] * turn[1, c]
                            + local[r, 2] * turn[2, c]
                        )
                local[:, :] = tmp
            for r in range(3):
                for c in range(3):
                    tmp[r, c] = (
                        local[r, 0] * rest[j, 0, c]
                        + local[r, 1] * rest[j, 1, c]
                        + local[r, 2] * rest[j, 2, c]
                    )
            q = parent[j]
            if q < 0:
                for r in range(3):
                    base = states[p, translation[j, r]] if translation[j, r] >= 0 else 0.0
                    pos[p, j, r] = base + offset[j, r]
                    for c in range(3):
                        rot[p, j, r, c] = tmp[r, c]
            else:
                for r in range(3):
                    pos[p, j, r] = pos[p, q, r] + (
                        rot[p, q, r, 0] * offset[j, 0]
                        + rot[p, q, r, 1] * offset[j, 1]
                        + rot[p, q, r, 2] * offset[j, 2]
                    )
                    for c in range(3):
                        rot[p, j, r, c] = (
                            rot[p, q, r, 0] * tmp[0, c]
                            + rot[p, q, r, 1] * tmp[1, c]
                            + rot[p, q, r, 2] * tmp[2, c]
                        )
    return rot, pos


@njit(**_FAST)
def limb_axes(rot, pos, joint, frame, ext0, ext1):
    """Each limb's axis ends and cross-section axes in the world, (N, L, 3) each, contiguous.

    Limb l hangs from joint ``joint[l]``: its world axis (times length) and cross-section
    axes are that joint's rotation of ``frame[l]`` (rows: axis x length, cross1, cross2), and
    its axis runs from ext0[l] to ext1[l] of the axis from the joint's origin
    (body.BodyModel.limb_geometry's definitions).
    """
    n, n_limbs = rot.shape[0], joint.shape[0]
    start = np.empty((n, n_limbs, 3))
    end = np.empty((n, n_limbs, 3))
    cross1 = np.empty((n, n_limbs, 3))
    cross2 = np.empty((n, n_limbs, 3))
    for p in prange(n):
        for k in range(n_limbs):
            j = joint[k]
            for r in range(3):
                along = (
                    rot[p, j, r, 0] * frame[k, 0, 0]
                    + rot[p, j, r, 1] * frame[k, 0, 1]
                    + rot[p, j, r, 2] * frame[k, 0, 2]
                )
                cross1[p, k, r] = (
                    rot[p, j, r, 0] * frame[k, 1, 0]
                    + rot[p, j, r, 1] * frame[k, 1, 1]
                    + rot[p, j, r, 2] * frame[k, 1, 2]
                )
                cross2[p, k, r] = (
                    rot[p, j, r, 0] * frame[k, 2, 0]
                    + rot[p, j, r, 1] * frame[k, 2, 1]
                    + rot[p, j, r, 2] * frame[k, 2, 2]
                )
                start[p, k, r] = pos[p, j, r] + ext0[k] * along
                end[p, k, r] = pos[p, j, r] + ext1[k] * along
    return start, end, cross1, cross2
