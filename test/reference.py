# SPDX-License-Identifier: BSD-3-Clause
"""A plain reference implementation of the projection and the measurements.

It follows the definitions in body_tracker/projection.py and measurements.py with
independent formulas and none of the fast path's shortcuts: the image axis as the
Lagrange quadratic through the three projected points (the fast path uses monomial
coefficients), every other limb tested as an occluder (no culling), every map value
computed at the pixel where it is read from the whole-image pyramid levels (no
regions, no upsampled maps), and numpy's float64 throughout.  test_fast_path.py
asserts that the fast path gives the same numbers.
"""

from __future__ import annotations

import weakref

import numpy as np

from body_tracker.body import rotation_about
from body_tracker.measurements import ORIENTATIONS, ridge_levels
from body_tracker.pyramid import EDGE_KAPPA, RIDGE_KAPPA


def limbs(camera, geom):
    """Per (N, L): projected start, middle and end, depths, radii, half-widths, normal."""
    axis = geom.axis
    mid = 0.5 * (geom.start + geom.end)
    w = np.cross(axis, camera.center - mid)
    norm = np.linalg.norm(w, axis=-1, keepdims=True)
    w = np.where(norm > 1e-12, w / np.maximum(norm, 1e-12), geom.cross1)

    def support(radii):
        c1 = np.sum(geom.cross1 * w, axis=-1)
        c2 = np.sum(geom.cross2 * w, axis=-1)
        return np.sqrt((radii[:, 0] * c1) ** 2 + (radii[:, 1] * c2) ** 2)

    r0, r1 = support(geom.radii0), support(geom.radii1)
    px, scale, depth = camera.project_with_scale(np.stack([geom.start, mid, geom.end]))
    d = px[2] - px[0]
    dn = np.linalg.norm(d, axis=-1, keepdims=True)
    tangent = np.where(dn > 1e-9, d / np.maximum(dn, 1e-9), np.array([1.0, 0.0]))
    normal = np.stack([-tangent[..., 1], tangent[..., 0]], axis=-1)
    view = np.abs(np.sum(axis * camera.view_vectors(mid), axis=-1))
    return dict(
        px=px,
        depth=depth,
        r0=r0,
        r1=r1,
        h0=r0 * scale[0],
        h1=r1 * scale[2],
        normal=normal,
        view=view,
    )


def _lagrange(v0, v1, v2, t):
    return v0 * (1 - t) * (1 - 2 * t) + v1 * 4 * t * (1 - t) + v2 * t * (2 * t - 1)


def positions(lb, n, layout):
    """Image x, y and surface depth of every sample of particle n."""
    k, t, s = layout.limb, layout.t, layout.s
    px = lb["px"][:, n, k]  # (3, S, 2)
    axis = _lagrange(px[0], px[1], px[2], t[:, None])
    half = lb["h0"][n, k] + t * (lb["h1"][n, k] - lb["h0"][n, k])
    xy = axis + (s * half)[:, None] * lb["normal"][n, k]
    z = _lagrange(*lb["depth"][:, n, k], t)
    r = lb["r0"][n, k] + t * (lb["r1"][n, k] - lb["r0"][n, k])
    return xy[:, 0], xy[:, 1], z - r * np.sqrt(np.clip(1 - s * s, 0, None))


def visible(lb, n, layout, x, y, depth, width, height, occlusion=True, margin=1.0):
    ok = (x >= margin) & (x <= width - 1 - margin) & (y >= margin) & (y <= height - 1 - margin)
    if not occlusion:
        return ok
    a, b = lb["px"][0, n], lb["px"][2, n]  # (L, 2)
    for m in range(a.shape[0]):
        d = b[m] - a[m]
        length = max(np.hypot(*d), 1e-6)
        rx, ry = x - a[m, 0], y - a[m, 1]
        u = (rx * d[0] + ry * d[1]) / length**2
        v = np.abs(rx * d[1] - ry * d[0]) / length
        h0, h1 = lb["h0"][n, m], lb["h1"][n, m]
        half = h0 + u * (h1 - h0)
        inside = (u >= 0) & (u <= 1) & (v < half) & (layout.limb != m)
        ratio = v / np.maximum(half, 1e-6)
        r = lb["r0"][n, m] + u * (lb["r1"][n, m] - lb["r0"][n, m])
        z0, z2 = lb["depth"][0, n, m], lb["depth"][2, n, m]
        front = z0 + u * (z2 - z0) - r * np.sqrt(np.clip(1 - ratio * ratio, 0, None))
        ok &= ~(inside & (front < depth))
    return ok


def bilinear(img, x, y):
    """Interpolate img (H, W, C) at float positions, border replicated."""
    h, w = img.shape[:2]
    x = np.clip(x, 0, w - 1)
    y = np.clip(y, 0, h - 1)
    x0 = np.minimum(np.floor(x).astype(int), w - 1)
    y0 = np.minimum(np.floor(y).astype(int), h - 1)
    x1, y1 = np.minimum(x0 + 1, w - 1), np.minimum(y0 + 1, h - 1)
    fx, fy = (x - x0)[:, None], (y - y0)[:, None]
    img = img.astype(float)
    return (
        (1 - fx) * (1 - fy) * img[y0, x0]
        + fx * (1 - fy) * img[y0, x1]
        + (1 - fx) * fy * img[y1, x0]
        + fx * fy * img[y1, x1]
    )


def _angle(b):
    a = b * np.pi / ORIENTATIONS
    return np.cos(a), np.sin(a)


def _bin(nx, ny):
    if not np.isfinite(nx + ny):
        return 0  # no sample of such a limb is visible
    a = np.arctan2(ny, nx) % np.pi
    return int(np.floor(a / (np.pi / ORIENTATIONS) + 0.5)) % ORIENTATIONS


def _per_channel(values, inverse, parts):
    """Return values (H, W, parts x C) with each channel divided by its factor.

    ``inverse`` = 1 / factor.
    """
    return values if inverse is None else values * np.tile(inverse, parts)


# Whole-image steered levels, computed once per pyramid, orientation and contrast: the
# same images every call would compute again.
_STEERED: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def _steered(pyr, key, make):
    images = _STEERED.setdefault(pyr, {})
    if key not in images:
        images[key] = make()
    return images[key]


def _edge_images(pyr, b, contrast):
    c, s = _angle(b)
    inv = None if contrast is None else 1.0 / np.asarray(contrast, float)
    out = []
    for g in pyr.gradients:
        g = _per_channel(g, inv, 2)
        ch = g.shape[2] // 2
        out.append(np.abs(c * g[..., :ch] + s * g[..., ch:]).max(axis=2)[..., None] / EDGE_KAPPA)
    return out


def edge_value(pyr, ix, iy, b, contrast=None):
    key = ("edge", b, None if contrast is None else tuple(np.asarray(contrast, float).ravel()))
    total = np.zeros(ix.size)
    for lv, steered in enumerate(_steered(pyr, key, lambda: _edge_images(pyr, b, contrast))):
        total += bilinear(steered, ix / 2**lv, iy / 2**lv)[:, 0]
    return total / len(pyr)


def _ridge_image(pyr, b, level, contrast):
    c, s = _angle(b)
    hs = _per_channel(
        pyr.hessians[level], None if contrast is None else 1.0 / np.asarray(contrast, float), 3
    )
    ch = hs.shape[2] // 3
    steered = np.abs(
        c * c * hs[..., :ch] + s * s * hs[..., ch : 2 * ch] + 2 * c * s * hs[..., 2 * ch :]
    )
    return steered.max(axis=2)[..., None] / RIDGE_KAPPA


def ridge_value(pyr, ix, iy, b, level, contrast=None):
    key = (
        "ridge",
        b,
        level,
        None if contrast is None else tuple(np.asarray(contrast, float).ravel()),
    )
    image = _steered(pyr, key, lambda: _ridge_image(pyr, b, level, contrast))
    return bilinear(image, ix / 2**level, iy / 2**level)[:, 0]


def foreground_value(pyr, bg, ix, iy, threshold, gain=None):
    total = np.zeros(ix.size)
    inv = None if gain is None else 1.0 / np.asarray(gain, float)
    for lv in range(len(pyr)):
        diff = bilinear(
            _per_channel(pyr.levels[lv], inv, 1) - bg.levels[lv], ix / 2**lv, iy / 2**lv
        )
        total += np.abs(diff).max(axis=1) > threshold
    return total / len(pyr)


def colours(pyr, ix, iy, gain=None):
    inv = None if gain is None else 1.0 / np.asarray(gain, float)
    return np.concatenate(
        [
            bilinear(_per_channel(pyr.levels[lv], inv, 1), ix / 2**lv, iy / 2**lv)
            for lv in range(len(pyr))
        ],
        axis=1,
    )


def measure(
    camera,
    geom,
    pyr,
    bg,
    names,
    edge_layout,
    area_layout,
    threshold=0.12,
    template=None,
    occlusion=True,
    exposure=None,
):
    """Map name -> (values (N, L), visible (N, L)), computed sample by sample.

    ``exposure`` (gain, contrast per channel): the frame's colours are divided by the gains,
    its derivatives by the contrasts.
    """
    gain, contrast = (None, None) if exposure is None else (exposure.gain, exposure.contrast)
    lb = limbs(camera, geom)
    n_part, n_limbs = lb["h0"].shape
    out = {m: (np.zeros((n_part, n_limbs)), np.zeros((n_part, n_limbs), bool)) for m in names}
    widths = np.nanmean(
        np.where(np.isfinite(lb["h0"] + lb["h1"]), lb["h0"] + lb["h1"], np.nan), axis=0
    )
    levels = ridge_levels(np.nan_to_num(widths), len(pyr))
    for n in range(n_part):
        for kind, layout in (("edge", edge_layout), ("area", area_layout)):
            x, y, depth = positions(lb, n, layout)
            ok = visible(lb, n, layout, x, y, depth, camera.width, camera.height, occlusion)
            ix, iy = np.floor(x + 0.5), np.floor(y + 0.5)
            for k in range(n_limbs):
                sel = ok & (layout.limb == k)
                if kind == "edge" and "edge" in names:
                    nx, ny = lb["normal"][n, k]
                    length = max(np.hypot(*(lb["px"][2, n, k] - lb["px"][0, n, k])), 1e-6)
                    taper = (lb["h1"][n, k] - lb["h0"][n, k]) / length
                    vals = np.zeros(sel.sum())
                    for side in (1.0, -1.0):
                        pick = layout.s[sel] * side > 0
                        b = _bin(nx - taper * side * ny, ny + taper * side * nx)
                        vals[pick] = edge_value(pyr, ix[sel][pick], iy[sel][pick], b, contrast)
                    _put(out, "edge", n, k, vals)
                if kind == "area":
                    if "background" in names:
                        _put(
                            out,
                            "background",
                            n,
                            k,
                            foreground_value(pyr, bg, ix[sel], iy[sel], threshold, gain),
                        )
                    if "ridge" in names:
                        b = _bin(*lb["normal"][n, k])
                        _put(
                            out,
                            "ridge",
                            n,
                            k,
                            ridge_value(pyr, ix[sel], iy[sel], b, levels[k], contrast),
                        )
                    if "template" in names:
                        ref, ref_ok = template.lookup(layout)
                        use = sel & ref_ok
                        diff = np.abs(colours(pyr, ix[use], iy[use], gain) - ref[use]).mean(axis=1)
                        _put(out, "template", n, k, 1.0 - diff)
    return out


def _put(out, name, n, k, vals):
    values, vis = out[name]
    vis[n, k] = vals.size > 0
    values[n, k] = np.clip(vals.mean(), 0, 1) if vals.size else 0.0


def coverage(camera, geom, points, margin=1.0):
    lb = limbs(camera, geom)
    a, b = lb["px"][0], lb["px"][2]  # (N, L, 2)
    out = np.zeros(a.shape[0])
    for n in range(a.shape[0]):
        covered = np.zeros(len(points), bool)
        for m in range(a.shape[1]):
            d = b[n, m] - a[n, m]
            length = max(np.hypot(*d), 1e-6)
            rel = points - a[n, m]
            u = (rel[:, 0] * d[0] + rel[:, 1] * d[1]) / length**2
            across = np.abs(rel[:, 0] * d[1] - rel[:, 1] * d[0]) / length
            half = lb["h0"][n, m] + u * (lb["h1"][n, m] - lb["h0"][n, m]) + margin
            covered |= (u >= 0) & (u <= 1) & (across <= half)
        out[n] = covered.mean()
    return out


def forward(model, states: np.ndarray):
    """BodyModel.forward in numpy: per joint R = R_1 R_2 ... rest, chained to the root."""
    states = np.atleast_2d(np.asarray(states, dtype=float))
    n = states.shape[0]
    rot = np.empty((n, len(model.joints), 3, 3))
    pos = np.empty((n, len(model.joints), 3))
    for j, joint in enumerate(model.joints):
        local = np.broadcast_to(np.eye(3), (n, 3, 3))
        for axis, k in joint.axes:
            local = local @ rotation_about(axis, states[:, k])
        local = local @ joint.rest
        if joint.parent < 0:
            base = np.zeros((n, 3))
            if joint.translation is not None:
                base = states[:, list(joint.translation)]
            rot[:, j] = local
            pos[:, j] = base + joint.offset
        else:
            prot = rot[:, joint.parent]
            rot[:, j] = prot @ local
            pos[:, j] = pos[:, joint.parent] + prot @ joint.offset
    return rot, pos


def limb_geometry(model, states: np.ndarray, whole: bool = False):
    """BodyModel.limb_geometry in numpy: (start, end, cross1, cross2), (N, L, 3) each.

    A limb's world axis and cross-section axes are its joint's rotation of the limb's
    direction (times length), cross1 and direction x cross1; its axis runs over the
    limb's extent of that axis from the joint (``whole``: all of it).
    """
    rot, pos = forward(model, states)
    out = ([], [], [], [])
    for lb in model.limbs:
        r, p = rot[:, lb.joint], pos[:, lb.joint]
        along = r @ (np.asarray(lb.direction, float) * lb.length)
        lo, hi = (0.0, 1.0) if whole else lb.extent
        for part, value in zip(
            out,
            (
                p + lo * along,
                p + hi * along,
                r @ np.asarray(lb.cross1, float),
                r @ np.cross(lb.direction, lb.cross1),
            ),
        ):
            part.append(value)
    return tuple(np.stack(part, axis=1) for part in out)
