# SPDX-License-Identifier: BSD-3-Clause
"""Image formation: one camera's view of the scene and the person.

The static scene is ray-cast once per camera; the person is triangulated
(20 segments around, 10 along, capped) and rasterised with a per-pixel z-buffer,
both into a pinhole canvas with the camera's own intrinsic matrix, 2x supersampled
and box-filtered.  The Tsai distortion is then applied exactly by ``cv2.remap``: every
output pixel is back-projected in closed form (:meth:`TsaiCamera.pixels_to_normalized`)
onto the canvas, so an image point is exactly where :meth:`TsaiCamera.project` puts it.
Last come a slight optical blur, vignetting, a per-camera colour balance,
per-frame gain flicker, Gaussian sensor noise and JPEG compression (:mod:`.io`).
Background images are the same scene render with fresh noise each; silhouettes are
the distorted person coverage thresholded at one half (the shadow is not part of them).
"""

from __future__ import annotations

import cv2
import numpy as np

from ..camera import TsaiCamera
from .person import _TEX, _Light, _Person, _Surface
from .scene import _Box, _Scene
from .texture import _sample

SUPERSAMPLE = 2


def _cast(box: _Box, origin: np.ndarray, dirs: np.ndarray):
    """Ray parameter, face and face coordinates of rays origin + t dirs (3, N) against ``box``.

    Outside boxes give t = inf where missed; the room (``inside``) gives its exit face.
    Component-major arrays keep the three slab tests elementwise.
    """
    o = ((origin - box.centre) @ box.rotation).astype(np.float32)[:, None]
    d = box.rotation.T.astype(np.float32) @ dirs
    d[np.abs(d) < 1e-12] = 1e-12
    half = box.half.astype(np.float32)[:, None]
    t1, t2 = (-half - o) / d, (half - o) / d
    # the least (greatest) of three rows and the first row holding it, as argmin (argmax)
    # would give, without numpy's slow strided reductions
    if box.inside:
        far = np.maximum(t1, t2)
        axis, t = _first_extreme(far, np.less_equal, np.minimum)
        sign = 1.0
    else:
        near = np.minimum(t1, t2)
        axis, t = _first_extreme(near, np.greater_equal, np.maximum)
        far = np.maximum(t1, t2)
        t[(t > np.minimum(np.minimum(far[0], far[1]), far[2])) | (t <= 1e-6)] = np.inf
        sign = -1.0
    local = o + np.where(np.isfinite(t), t, 0.0) * d + half
    d_axis = np.where(axis == 0, d[0], np.where(axis == 1, d[1], d[2]))
    a = np.where(axis == 0, local[1], local[0])
    b = np.where(axis == 2, local[1], local[2])
    return t, 2 * axis + (sign * d_axis > 0), a, b


def _first_extreme(rows: np.ndarray, wins, pick):
    """Index of the first of three rows that ``wins`` (<= for least) per column, and its value."""
    a, b, c = rows
    axis = np.where(wins(a, b) & wins(a, c), 0, np.where(wins(b, c), 1, 2))
    return axis, pick(pick(a, b), c)


def _face_normals(box: _Box, face: np.ndarray) -> np.ndarray:
    n = np.zeros((face.size, 3))
    n[np.arange(face.size), face // 2] = np.where(face % 2 == 1, 1.0, -1.0)
    n = n @ box.rotation.T
    return -n if box.inside else n


def _fragments(xy: np.ndarray, tris: np.ndarray, width: int, height: int):
    """Pixel centres (integer coordinates) inside triangles.

    Returns flat pixel index, triangle, barycentrics.

    Vectorised over all triangles: every triangle's bounding box is expanded into
    candidate pixels with ``np.repeat``, then tested with its edge functions.
    """
    p0, p1, p2 = xy[tris[:, 0]], xy[tris[:, 1]], xy[tris[:, 2]]
    lo = np.maximum(np.ceil(np.minimum(np.minimum(p0, p1), p2)), 0).astype(np.int64)
    hi = np.minimum(np.floor(np.maximum(np.maximum(p0, p1), p2)), [width - 1, height - 1]).astype(
        np.int64
    )
    size = hi - lo + 1
    e1, e2 = p1 - p0, p2 - p0
    det = e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]
    count = np.where((size > 0).all(axis=1) & (np.abs(det) > 1e-9), size[:, 0] * size[:, 1], 0)
    keep = np.nonzero(count)[0]
    count = count[keep]
    tri = np.repeat(keep, count)
    offset = np.arange(count.sum()) - np.repeat(np.cumsum(count) - count, count)
    w = np.repeat(size[keep, 0], count)
    px = np.repeat(lo[keep, 0], count) + offset % w
    py = np.repeat(lo[keep, 1], count) + offset // w
    dx, dy = px - p0[tri, 0], py - p0[tri, 1]
    inv = 1.0 / det[tri]
    beta = (dx * e2[tri, 1] - dy * e2[tri, 0]) * inv
    gamma = (dy * e1[tri, 0] - dx * e1[tri, 1]) * inv
    inside = (beta >= 0) & (gamma >= 0) & (beta + gamma <= 1)
    return (py * width + px)[inside], tri[inside], beta[inside], gamma[inside]


def _nearest(pixels: np.ndarray, depth: np.ndarray, size: int) -> np.ndarray:
    """Indices of the nearest fragment of every covered pixel (the z-buffer)."""
    zbuf = np.full(size, np.inf)
    np.minimum.at(zbuf, pixels, depth)
    win = np.nonzero(depth <= zbuf[pixels])[0]
    owner = np.full(size, -1)
    owner[pixels[win]] = win
    return owner[owner >= 0]


def _oriented_face_normals(verts, normals, tris):
    n = np.cross(verts[tris[:, 1]] - verts[tris[:, 0]], verts[tris[:, 2]] - verts[tris[:, 0]])
    sign = np.sign(np.sum(n * normals[tris].sum(axis=1), axis=1))
    return n * sign[:, None]


class _View:
    """One camera: its pinhole canvas, distortion map, scene render and sensor."""

    def __init__(self, cam: TsaiCamera, scene: _Scene, light: _Light, rng):
        self.cam = cam
        self.light = light
        k = cam.intrinsic_matrix()
        self.fx, self.fy, self.cx, self.cy = k[0, 0], k[1, 1], k[0, 2], k[1, 2]
        # every output (distorted) pixel, back-projected in closed form onto the pinhole canvas
        u, v = np.meshgrid(np.arange(cam.width, dtype=float), np.arange(cam.height, dtype=float))
        x, y = cam.pixels_to_normalized(u, v)
        cu, cv_ = self.fx * x + self.cx, self.fy * y + self.cy
        self.ox, self.oy = int(np.floor(cu.min())) - 4, int(np.floor(cv_.min())) - 4
        self.w1, self.h1 = (
            int(np.ceil(cu.max())) - self.ox + 5,
            int(np.ceil(cv_.max())) - self.oy + 5,
        )
        self.map_x = (cu - self.ox).astype(np.float32)
        self.map_y = (cv_ - self.oy).astype(np.float32)
        colour, depth, floor = self._scene(scene.room, scene.boxes)
        self.depth = depth  # supersampled
        self.scene = cv2.resize(colour, (self.w1, self.h1), interpolation=cv2.INTER_AREA)
        self.floor = cv2.resize(
            floor.astype(np.float32), (self.w1, self.h1), interpolation=cv2.INTER_AREA
        )
        self.static = self._distort(self.scene)  # the background images
        if scene.occluder is not None and scene.occluder_camera == cam.name:
            # the frames see the occluder, the background images (``static``) do not
            colour, self.depth, floor = self._scene(scene.room, scene.boxes + [scene.occluder])
            self.scene = cv2.resize(colour, (self.w1, self.h1), interpolation=cv2.INTER_AREA)
            self.floor = cv2.resize(
                floor.astype(np.float32), (self.w1, self.h1), interpolation=cv2.INTER_AREA
            )
        lz = light.direction[2]
        self.shadow = 0.7 * light.diffuse * lz / (light.ambient + light.diffuse * lz)
        # sensor: noise level, colour balance, vignetting
        self.noise = rng.uniform(2.0, 4.0)
        self.gain = rng.uniform(0.94, 1.06, 3).astype(np.float32)
        half_w, half_h = cam.width / 2, cam.height / 2
        r2 = ((u - half_w) ** 2 + (v - half_h) ** 2) / (half_w**2 + half_h**2)
        self.vignette = (1.0 - rng.uniform(0.05, 0.15) * r2).astype(np.float32)[..., None]

    def _pixels(self, verts: np.ndarray, scale: int):
        """Canvas coordinates and depth.

        At ``scale`` x supersampling; pixel centres at integers.
        """
        pc = self.cam.to_camera(verts)
        z = pc[..., 2]
        x1 = self.fx * pc[..., 0] / z + self.cx - self.ox
        y1 = self.fy * pc[..., 1] / z + self.cy - self.oy
        return np.stack([scale * x1 + (scale - 1) / 2, scale * y1 + (scale - 1) / 2], axis=-1), z

    def _scene(self, room: _Box, boxes: list):
        """Ray-cast the room and ``boxes`` into the supersampled canvas: colour, depth, floor flag.

        Rays are scaled to unit camera-frame z, so the ray parameter is the depth the
        person's z-buffer compares; each box is tested only inside its projected
        bounding rectangle.
        """
        ss = SUPERSAMPLE
        ws, hs = self.w1 * ss, self.h1 * ss
        x = ((np.arange(ws) + 0.5) / ss - 0.5 + self.ox - self.cx) / self.fx
        y = ((np.arange(hs) + 0.5) / ss - 0.5 + self.oy - self.cy) / self.fy
        cam_rays = np.empty((3, hs, ws), dtype=np.float32)
        cam_rays[0], cam_rays[1], cam_rays[2] = x[None, :], y[:, None], 1.0
        rays = (self.cam.rotation.T.astype(np.float32) @ cam_rays.reshape(3, -1)).reshape(
            3, hs, ws
        )
        origin = self.cam.center
        t, face, a, b = _cast(room, origin, rays.reshape(3, -1))
        depth, face, a, b = (v.reshape(hs, ws) for v in (t, face, a, b))
        owner = np.full((hs, ws), -1)
        blocks = []
        for k, box in enumerate(boxes):
            px, z = self._pixels(box.corners(), ss)
            if (z > 0.05).all():
                c0, r0 = np.maximum(np.floor(px.min(axis=0)).astype(int) - 1, 0)
                c1, r1 = np.minimum(np.ceil(px.max(axis=0)).astype(int) + 2, [ws, hs])
            elif (z > 0.0).any():  # straddles the camera plane
                c0, r0, c1, r1 = 0, 0, ws, hs
            else:  # behind the camera
                c0, r0, c1, r1 = 0, 0, 0, 0
            block = (slice(r0, r1), slice(c0, c1))
            blocks.append(block)
            if r1 <= r0 or c1 <= c0:
                continue
            tb, fb, ab, bb = _cast(box, origin, rays[(slice(None),) + block].reshape(3, -1))
            shape = (r1 - r0, c1 - c0)
            tb, fb, ab, bb = (v.reshape(shape) for v in (tb, fb, ab, bb))
            closer = tb < depth[block]
            for full, part in ((depth, tb), (face, fb), (a, ab), (b, bb)):
                full[block][closer] = part[closer]
            owner[block][closer] = k
        colour = np.empty((hs, ws, 3), dtype=np.float32)
        for k, box in enumerate([room] + boxes):
            block = blocks[k - 1] if k else (slice(None), slice(None))
            on = owner[block] == k - 1
            if not on.any():
                continue
            f = face[block][on]
            albedo = box.material(
                f, a[block][on].astype(np.float64), b[block][on].astype(np.float64)
            )
            # six faces, six shades: each pixel takes its face's
            colour[block][on] = albedo * self.light.shade(_face_normals(box, np.arange(6)))[f]
        return colour, depth, (owner == -1) & (face == 4)

    def _distort(self, canvas: np.ndarray) -> np.ndarray:
        return cv2.remap(
            canvas, self.map_x, self.map_y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE
        )

    def render(self, surf: _Surface, person: _Person):
        """The frame (H, W, 3 float RGB) and the person's silhouette (H, W bool)."""
        ss = SUPERSAMPLE
        verts, normals = surf.verts[0], surf.normals[0]
        canvas = self.scene.copy()
        self._cast_shadow(canvas, verts, normals, surf.tris)
        # visible triangles: geometric normal (oriented by the smooth normals) facing the camera
        fn = _oriented_face_normals(verts, normals, surf.tris)
        front = np.sum(fn * (self.cam.center - verts[surf.tris[:, 0]]), axis=1) > 0
        tris = surf.tris[front]
        xy, z = self._pixels(verts, ss)
        used = xy[np.unique(tris)]
        j0 = max((int(np.floor(used[:, 0].min())) // ss - 1) * ss, 0)
        i0 = max((int(np.floor(used[:, 1].min())) // ss - 1) * ss, 0)
        j1 = min((int(np.ceil(used[:, 0].max())) // ss + 2) * ss, self.w1 * ss)
        i1 = min((int(np.ceil(used[:, 1].max())) // ss + 2) * ss, self.h1 * ss)
        w, h = j1 - j0, i1 - i0
        pix, tri, beta, gamma = _fragments(xy - [j0, i0], tris, w, h)
        corner = tris[tri]
        alpha = 1.0 - beta - gamma
        frag_z = 1.0 / (alpha / z[corner[:, 0]] + beta / z[corner[:, 1]] + gamma / z[corner[:, 2]])
        sel = _nearest(pix, frag_z, w * h)
        sel = sel[frag_z[sel] < self.depth[i0:i1, j0:j1].ravel()[pix[sel]]]
        corner = corner[sel]
        wts = np.stack([alpha[sel], beta[sel], gamma[sel]], axis=1)[..., None]
        n = np.sum(normals[corner] * wts, axis=1)
        n /= np.linalg.norm(n, axis=1, keepdims=True)
        uv = np.sum(surf.uv[corner] * wts, axis=1)
        part = surf.part[corner[:, 0]]
        texel_x = uv[:, 0] * _TEX - 0.5
        texel_y = part * _TEX + np.clip(uv[:, 1], 0, 1) * (_TEX - 1)
        colour = _sample(person.atlas, texel_x, texel_y) * person.light.shade(n)
        patch = np.zeros((h * w, 3), dtype=np.float32)
        cover = np.zeros(h * w, dtype=np.float32)
        patch[pix[sel]] = colour
        cover[pix[sel]] = 1.0
        small = (w // ss, h // ss)
        patch_small = cv2.resize(patch.reshape(h, w, 3), small, interpolation=cv2.INTER_AREA)
        cover_small = cv2.resize(cover.reshape(h, w), small, interpolation=cv2.INTER_AREA)
        r, c = slice(i0 // ss, i1 // ss), slice(j0 // ss, j1 // ss)
        canvas[r, c] = canvas[r, c] * (1 - cover_small[..., None]) + patch_small
        mask = np.zeros((self.h1, self.w1), dtype=np.float32)
        mask[r, c] = cover_small
        return self._distort(canvas), self._distort(mask) > 0.5

    def _cast_shadow(self, canvas, verts, normals, tris):
        """Darken the floor under the body's shadow (projected along the light, softened)."""
        light = self.light.direction
        onto_floor = verts - (verts[:, 2] / light[2])[:, None] * light
        fn = _oriented_face_normals(verts, normals, tris)
        tris = tris[fn @ light > 0]
        xy, _ = self._pixels(onto_floor, 1)
        pad = 6
        j0 = max(int(np.floor(xy[:, 0].min())) - pad, 0)
        i0 = max(int(np.floor(xy[:, 1].min())) - pad, 0)
        j1 = min(int(np.ceil(xy[:, 0].max())) + pad, self.w1)
        i1 = min(int(np.ceil(xy[:, 1].max())) + pad, self.h1)
        if j1 <= j0 or i1 <= i0:
            return
        pix, _, _, _ = _fragments(xy - [j0, i0], tris, j1 - j0, i1 - i0)
        hit = np.zeros((i1 - i0) * (j1 - j0), dtype=np.float32)
        hit[pix] = 1.0
        shade = cv2.GaussianBlur(hit.reshape(i1 - i0, j1 - j0), (0, 0), 1.5)
        dim = 1.0 - self.shadow * shade * self.floor[i0:i1, j0:j1]
        canvas[i0:i1, j0:j1] *= dim[..., None]

    def expose(self, image: np.ndarray, rng, exposure: np.ndarray | None = None) -> np.ndarray:
        """Optics and sensor: blur, vignetting, colour balance, gain flicker, noise; uint8 RGB.

        The blur is slight.

        ``exposure`` (RGB gains) is a change of the scene's light or the camera's auto
        exposure since the background images were taken: it scales the light reaching
        the sensor, before its noise and clipping.
        """
        gain = self.gain * (1 + rng.normal(0, 0.006))
        if exposure is not None:
            gain = gain * exposure
        out = cv2.GaussianBlur(image, (0, 0), 0.6) * self.vignette * gain
        out = out * 255.0 + rng.standard_normal(out.shape, dtype=np.float32) * self.noise
        return np.clip(np.rint(out), 0, 255).astype(np.uint8)
