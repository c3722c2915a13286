# SPDX-License-Identifier: BSD-3-Clause
"""Camera models (thesis §1.3): Tsai with radial distortion, and OpenCV's pinhole model.

Both map world points (metres, the calibration's world frame) to pixels.  The thesis
keeps cameras at several "levels of detail": the exact non-linear projection for
tracking, cheaper ones where exactness is not needed.  Here that is

- ``project(points)``: exact.  For Tsai the distortion is defined from distorted to
  undistorted, so projecting solves the cubic Ru = Rd (1 + kappa1 Rd^2) in closed
  form (a trigonometric / hyperbolic root, stable for every radius), never by a few
  fixed-point steps.
- ``project(points, detail="linear")``: the pinhole part only, no distortion (for
  quick drawing and for bounds).
- ``pixels_per_metre(points)``: the local image scale at a point, used to turn a 3D
  limb radius into a silhouette half-width without projecting more points.

Tsai lengths are millimetres, as in Reg Willson's code and the calibration file;
everything here takes and returns metres.
"""

from __future__ import annotations

import cv2
import numpy as np

_MM = 1000.0
#: The most a lens's distortion scales the image corners' distance from the principal point
#: (undistorted / distorted, or its inverse); real lenses stay well within a factor of 2.
MAX_DISTORTION = 10.0


def rotation_zyx(rx: float, ry: float, rz: float) -> np.ndarray:
    """R = Rz(rz) Ry(ry) Rx(rx) (Tsai's convention in the calibration file)."""
    cx, sx = np.cos(rx), np.sin(rx)
    cy, sy = np.cos(ry), np.sin(ry)
    cz, sz = np.cos(rz), np.sin(rz)
    rxm = np.array([[1, 0, 0], [0, cx, -sx], [0, sx, cx]])
    rym = np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]])
    rzm = np.array([[cz, -sz, 0], [sz, cz, 0], [0, 0, 1]])
    return rzm @ rym @ rxm


def angles_zyx(r: np.ndarray) -> tuple[float, float, float]:
    """Inverse of :func:`rotation_zyx`: (rx, ry, rz) with ry in [-pi/2, pi/2]."""
    ry = float(np.arcsin(-np.clip(r[2, 0], -1.0, 1.0)))
    if abs(r[2, 0]) < 1.0 - 1e-12:
        rx = float(np.arctan2(r[2, 1], r[2, 2]))
        rz = float(np.arctan2(r[1, 0], r[0, 0]))
    else:  # gimbal lock: put everything in rz
        rx = 0.0
        rz = float(np.arctan2(-r[0, 1], r[1, 1]))
    return rx, ry, rz


def distort_radius(ru: np.ndarray, kappa1: float) -> np.ndarray:
    """Solve Ru = Rd (1 + kappa1 Rd^2) for the physical root Rd (same units as Ru).

    With A = 1/sqrt(3|k|) and b = (3 Ru / 2) sqrt(3|k|), Cardano's root of the
    depressed cubic Rd^3 + Rd/k - Ru/k = 0 is

        k > 0:  Rd = 2 A sinh(asinh(b) / 3)      (the only real root)
        k < 0:  Rd = 2 A sin(asin(b) / 3)        (the smallest positive of three)

    Both forms lose no precision as Ru -> 0.  For k < 0 radii beyond the fold of
    the distortion curve (b > 1) have no preimage and give NaN.
    """
    ru = np.asarray(ru, dtype=float)
    k = float(kappa1)
    if k == 0.0:
        return ru.copy()
    a = 1.0 / np.sqrt(3.0 * abs(k))
    b = 1.5 * ru * np.sqrt(3.0 * abs(k))
    if k > 0:
        return 2.0 * a * np.sinh(np.arcsinh(b) / 3.0)
    with np.errstate(invalid="ignore"):
        rd = 2.0 * a * np.sin(np.arcsin(np.where(b <= 1.0, b, np.nan)) / 3.0)
    return rd


class Camera:
    """What every camera model offers.  Subclasses define the intrinsic mapping."""

    model = "abstract"

    def __init__(
        self, name: str, width: int, height: int, rotation: np.ndarray, translation: np.ndarray
    ):
        self.name = name
        self.width = int(width)
        self.height = int(height)
        self.rotation = np.asarray(rotation, dtype=float)  # world -> camera
        self.translation = np.asarray(translation, dtype=float)  # metres
        self.center = -self.rotation.T @ self.translation

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.name!r}, {self.width}x{self.height})"

    # -- the intrinsic mapping, defined by each model -------------------------------------
    _kernel_code: int  # kernels.TSAI or kernels.OPENCV

    def focal_pixels(self) -> float:
        raise NotImplementedError

    def _kernel_params(self) -> np.ndarray:
        raise NotImplementedError

    def _radial_factor(self, r_normalized):
        raise NotImplementedError

    def _normalized_to_pixels(self, x, y, detail, factor=None):
        raise NotImplementedError

    def pixels_to_normalized(self, u, v):
        raise NotImplementedError

    def intrinsic_matrix(self) -> np.ndarray:
        raise NotImplementedError

    def plumb_bob(self, samples: int = 40) -> tuple[np.ndarray, np.ndarray, float]:
        """The closest OpenCV plumb_bob model: (K, D = [k1, k2, 0, 0, k3], rms pixels)."""
        raise NotImplementedError

    def to_camera(self, points: np.ndarray) -> np.ndarray:
        return np.asarray(points, dtype=float) @ self.rotation.T + self.translation

    def depth(self, points: np.ndarray) -> np.ndarray:
        p = np.asarray(points, dtype=float)
        return p @ self.rotation[2] + self.translation[2]

    def view_vectors(self, points: np.ndarray) -> np.ndarray:
        """Unit vectors from ``points`` (..., 3) towards the camera centre."""
        v = self.center - np.asarray(points, dtype=float)
        return v / np.linalg.norm(v, axis=-1, keepdims=True)

    def optical_axis(self) -> np.ndarray:
        return self.rotation[2].copy()

    # subclasses: _normalized_to_pixels(x, y, detail), _radial_factor(r),
    # pixels_to_normalized(u, v)
    def project(self, points: np.ndarray, detail: str = "exact") -> np.ndarray:
        """Pixels (..., 2) of world points (..., 3); NaN behind the camera."""
        return self.project_with_scale(points, detail)[0]

    def project_with_scale(self, points: np.ndarray, detail: str = "exact"):
        """Pixels (..., 2), local scale in pixels per metre (...) and depth (...) at once.

        The scale is the image size of a short segment orthogonal to the ray: the
        focal length over the depth, times the distortion's radial factor Rd/Ru (the
        thesis's cheaper level of detail for silhouettes).
        """
        pc = self.to_camera(points)
        z = pc[..., 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            zs = np.where(z > 1e-9, z, np.nan)
            x, y = pc[..., 0] / zs, pc[..., 1] / zs
        factor = self._radial_factor(np.hypot(x, y)) if detail == "exact" else 1.0
        u, v = self._normalized_to_pixels(x, y, detail, factor)
        return np.stack([u, v], axis=-1), self.focal_pixels() * factor / zs, z

    def backproject(self, pixels: np.ndarray) -> np.ndarray:
        """Unit world-frame ray directions (..., 3) through ``pixels`` (..., 2)."""
        pix = np.asarray(pixels, dtype=float)
        x, y = self.pixels_to_normalized(pix[..., 0], pix[..., 1])
        d = np.stack([x, y, np.ones_like(x)], axis=-1) @ self.rotation  # R^T d
        return d / np.linalg.norm(d, axis=-1, keepdims=True)

    def pixels_per_metre(self, points: np.ndarray) -> np.ndarray:
        """Local image scale (pixels per metre, orthogonal to the ray) at ``points``."""
        return self.project_with_scale(points)[1]

    def kernel_model(self) -> tuple[int, np.ndarray]:
        """The camera as kernels.py's compiled projection takes it.

        (model code, parameters) for the compiled projection of kernels.py: the
        rotation (9, row-major) and translation (3) of world -> camera, then the model's
        own numbers.
        """
        return self._kernel_code, np.concatenate(
            [self.rotation.ravel(), self.translation, self._kernel_params()]
        )

    def in_image(self, pixels: np.ndarray, margin: float = 0.0) -> np.ndarray:
        u, v = pixels[..., 0], pixels[..., 1]
        return (
            (u >= -margin)
            & (u <= self.width - 1 + margin)
            & (v >= -margin)
            & (v <= self.height - 1 + margin)
        )

    def corners(self) -> np.ndarray:
        """The image's four corner pixels (4, 2)."""
        w, h = self.width - 1.0, self.height - 1.0
        return np.array([[0.0, 0.0], [w, 0.0], [0.0, h], [w, h]])

    def distortion_problem(self) -> str | None:
        """Why the distortion is no lens over this image, or None when it is one.

        A lens's distortion is a monotonic radial mapping over the image (else pixels
        beyond its fold have no single ray and the projection cannot be inverted there),
        and it moves the image corners by less than :data:`MAX_DISTORTION` times their
        distance from the principal point, either way (kappa1 = 1e6 1/mm^2, or an
        OpenCV k1 of 1e9, squeezes the whole scene into a few pixels or a whole
        hemisphere into the image).
        """
        return None


class TsaiCamera(Camera):
    """Reg Willson's Tsai model, parameters and units as in the calibration file."""

    model = "tsai"
    PARAMS = (
        "ncx",
        "nfx",
        "dx",
        "dy",
        "dpx",
        "dpy",
        "cx",
        "cy",
        "sx",
        "f",
        "kappa1",
        "tx",
        "ty",
        "tz",
        "rx",
        "ry",
        "rz",
    )

    def __init__(self, name: str, width: int, height: int, **p: float):
        missing = [k for k in self.PARAMS if k not in p]
        if missing:
            raise TypeError(f"Tsai camera {name!r} lacks {', '.join(missing)}")
        self.params = {k: float(p[k]) for k in self.PARAMS}
        rot = rotation_zyx(p["rx"], p["ry"], p["rz"])
        super().__init__(name, width, height, rot, np.array([p["tx"], p["ty"], p["tz"]]) / _MM)

    def __getattr__(self, key):
        params = self.__dict__.get("params", {})
        if key in params:
            return params[key]
        raise AttributeError(key)

    _kernel_code = 0  # kernels.TSAI

    def focal_pixels(self) -> float:
        """Vertical focal length in pixels (horizontal is sx times it, scaled by dpy/dpx)."""
        return self.params["f"] / self.params["dpy"]

    def _kernel_params(self) -> np.ndarray:
        p = self.params
        return np.array([p["f"], p["kappa1"], p["sx"], p["dpx"], p["dpy"], p["cx"], p["cy"]])

    def _radial_factor(self, r_normalized):
        """Rd / Ru at normalised radius r = Ru / f."""
        f, k = self.params["f"], self.params["kappa1"]
        ru = np.asarray(r_normalized, dtype=float) * f
        rd = distort_radius(ru, k)
        with np.errstate(invalid="ignore", divide="ignore"):
            return np.where(ru > 1e-12, rd / np.where(ru > 1e-12, ru, 1.0), 1.0)

    def _normalized_to_pixels(self, x, y, detail, factor=None):
        p = self.params
        xu, yu = p["f"] * x, p["f"] * y
        if detail == "exact":
            s = self._radial_factor(np.hypot(x, y)) if factor is None else factor
            xu, yu = xu * s, yu * s
        elif detail != "linear":
            raise ValueError(f"unknown detail level {detail!r}")
        return p["sx"] * xu / p["dpx"] + p["cx"], yu / p["dpy"] + p["cy"]

    def pixels_to_normalized(self, u, v):
        """Closed-form back-projection: pixel -> distorted -> undistorted sensor point."""
        p = self.params
        xd = (np.asarray(u, dtype=float) - p["cx"]) * p["dpx"] / p["sx"]
        yd = (np.asarray(v, dtype=float) - p["cy"]) * p["dpy"]
        g = 1.0 + p["kappa1"] * (xd * xd + yd * yd)
        return xd * g / p["f"], yd * g / p["f"]

    def intrinsic_matrix(self) -> np.ndarray:
        p = self.params
        return np.array(
            [
                [p["sx"] * p["f"] / p["dpx"], 0.0, p["cx"]],
                [0.0, p["f"] / p["dpy"], p["cy"]],
                [0.0, 0.0, 1.0],
            ]
        )

    def plumb_bob(self, samples: int = 40) -> tuple[np.ndarray, np.ndarray, float]:
        """The closest OpenCV plumb_bob model: (K, D = [k1, k2, 0, 0, k3], rms pixels).

        K is Tsai's own pinhole matrix; k1..k3 are fitted by least squares to the
        exact radial factor Rd/Ru over the image, so the residual (returned) is what
        a consumer of CameraInfo loses by not knowing Tsai's model.
        """
        us, vs = np.meshgrid(
            np.linspace(0, self.width - 1, samples), np.linspace(0, self.height - 1, samples)
        )
        x, y = self.pixels_to_normalized(us.ravel(), vs.ravel())
        r2 = x * x + y * y
        factor = self._radial_factor(np.sqrt(r2))
        a = np.stack([r2, r2**2, r2**3], axis=1)
        k, *_ = np.linalg.lstsq(a, factor - 1.0, rcond=None)
        d = np.array([k[0], k[1], 0.0, 0.0, k[2]])
        kmat = self.intrinsic_matrix()
        approx = OpenCVCamera(
            self.name, self.width, self.height, kmat, d, np.zeros(3), np.zeros(3)
        )
        pu, pv = approx._normalized_to_pixels(x, y, "exact")
        rms = float(np.sqrt(np.mean((pu - us.ravel()) ** 2 + (pv - vs.ravel()) ** 2)))
        return kmat, d, rms

    def distortion_problem(self) -> str | None:
        """See :meth:`Camera.distortion_problem`: Ru = Rd (1 + kappa1 Rd^2) over the image."""
        p = self.params
        k = p["kappa1"]
        c = self.corners()
        xd = (c[:, 0] - p["cx"]) * p["dpx"] / p["sx"]
        yd = (c[:, 1] - p["cy"]) * p["dpy"]
        rd2 = float(np.max(xd * xd + yd * yd))
        if k < 0 and 3.0 * -k * rd2 >= 1.0:  # dRu/dRd = 1 + 3 kappa1 Rd^2 reaches 0
            fold = 1.0 / np.sqrt(-3.0 * k) / p["dpy"]
            return (
                f"kappa1 = {k:g} folds the distortion back {fold:.0f} pixels from the principal "
                f"point, inside the {self.width}x{self.height} image (not invertible there)"
            )
        factor = 1.0 + k * rd2
        if not 1.0 / MAX_DISTORTION <= factor <= MAX_DISTORTION:
            return (
                f"kappa1 = {k:g} puts the image corners {factor:.3g} times as far from the "
                f"principal point undistorted as distorted (no lens does more than "
                f"{MAX_DISTORTION:g}; kappa1 is in 1/mm^2)"
            )
        return None


class OpenCVCamera(Camera):
    """OpenCV's pinhole + Brown-Conrady model: K, D (4, 5 or 8), rvec, tvec (metres)."""

    model = "opencv"

    def __init__(self, name, width, height, k, d, rvec, tvec):
        self.k = np.asarray(k, dtype=float).reshape(3, 3)
        d = np.asarray(d, dtype=float).ravel()
        if d.size not in (4, 5, 8):
            raise ValueError(f"camera {name!r}: d must hold 4, 5 or 8 values, not {d.size}")
        self.d = d
        self._d8 = np.zeros(8)
        self._d8[: d.size] = d
        self.rvec = np.asarray(rvec, dtype=float).ravel()
        rot, _ = cv2.Rodrigues(self.rvec)
        super().__init__(name, width, height, rot, np.asarray(tvec, dtype=float).ravel())

    _kernel_code = 1  # kernels.OPENCV

    def focal_pixels(self) -> float:
        return float(self.k[1, 1])

    def _kernel_params(self) -> np.ndarray:
        k = self.k
        return np.concatenate([[k[0, 0], k[0, 1], k[0, 2], k[1, 1], k[1, 2]], self._d8])

    def _distortion(self, x, y):
        k1, k2, p1, p2, k3, k4, k5, k6 = self._d8
        r2 = x * x + y * y
        radial = (1 + r2 * (k1 + r2 * (k2 + r2 * k3))) / (1 + r2 * (k4 + r2 * (k5 + r2 * k6)))
        xd = x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x * x)
        yd = y * radial + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y
        return xd, yd

    def _radial_factor(self, r):
        k1, k2, _, _, k3, k4, k5, k6 = self._d8
        r2 = np.asarray(r, dtype=float) ** 2
        return (1 + r2 * (k1 + r2 * (k2 + r2 * k3))) / (1 + r2 * (k4 + r2 * (k5 + r2 * k6)))

    def _normalized_to_pixels(self, x, y, detail, factor=None):
        # the tangential terms make OpenCV's distortion more than a radial factor
        if detail == "exact":
            x, y = self._distortion(x, y)
        elif detail != "linear":
            raise ValueError(f"unknown detail level {detail!r}")
        k = self.k
        return k[0, 0] * x + k[0, 1] * y + k[0, 2], k[1, 1] * y + k[1, 2]

    def pixels_to_normalized(self, u, v):
        u = np.asarray(u, dtype=float)
        v = np.asarray(v, dtype=float)
        pts = np.stack([u.ravel(), v.ravel()], axis=-1).reshape(-1, 1, 2)
        crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 50, 1e-12)
        if hasattr(cv2, "undistortPointsIter"):  # OpenCV 4's name for the variant with criteria
            und = cv2.undistortPointsIter(pts, self.k, self.d, None, None, crit)
        else:  # OpenCV 5 merged it into undistortPoints
            und = cv2.undistortPoints(pts, self.k, self.d, criteria=crit)
        und = und.reshape(-1, 2)
        return und[:, 0].reshape(u.shape), und[:, 1].reshape(u.shape)

    def intrinsic_matrix(self) -> np.ndarray:
        return self.k.copy()

    def plumb_bob(self, samples: int = 40):
        """K and D as CameraInfo's plumb_bob takes them (exact for 5 coefficients)."""
        d = self._d8[:5].copy()
        exact = not np.any(self._d8[5:])
        return self.k.copy(), d, 0.0 if exact else float("nan")

    def distortion_problem(self) -> str | None:
        """See :meth:`Camera.distortion_problem`: the radial part of D over the image.

        The distorted radius r (1 + k1 r^2 + k2 r^4 + k3 r^6) / (1 + k4 r^2 + k5 r^4
        + k6 r^6) of the undistorted normalised radius r must rise (and its denominator
        stay positive) from 0 to the image corners' radius, reached within
        :data:`MAX_DISTORTION` times it either way.  The tangential terms are left out.
        """
        k1, k2, _, _, k3, k4, k5, k6 = self._d8

        def below(r):
            r2 = r * r
            return 1 + r2 * (k4 + r2 * (k5 + r2 * k6))

        def distorted(r):
            r2 = r * r
            with np.errstate(all="ignore"):
                return r * (1 + r2 * (k1 + r2 * (k2 + r2 * k3))) / below(r)

        k = self.k
        c = self.corners()
        yd = (c[:, 1] - k[1, 2]) / k[1, 1]
        xd = (c[:, 0] - k[0, 2] - k[0, 1] * yd) / k[0, 0]
        corner = float(np.max(np.hypot(xd, yd)))
        r = np.linspace(0.0, MAX_DISTORTION * corner, 4001)
        rd = distorted(r)
        reached = np.nonzero(rd >= corner)[0]
        end = int(reached[0]) if reached.size else len(r) - 1
        broken = (below(r[1 : end + 1]) <= 0) | ~(np.diff(rd[: end + 1]) > 0)
        coefficients = [float(v) for v in self.d]
        if np.any(broken):
            at = int(np.argmax(broken))  # the last radius where the mapping still rises
            fold = float(np.nanmax(rd[: at + 1])) * k[1, 1]
            return (
                f"distortion d = {coefficients} folds back {fold:.3g} pixels from the "
                f"principal point, inside the {self.width}x{self.height} image (not "
                "invertible there)"
            )
        if not reached.size:
            factor = f"over {MAX_DISTORTION:g}"
        else:  # the corner's undistorted radius, by bisection on its rising grid step
            lo, hi = float(r[max(end - 1, 0)]), float(r[end])
            for _ in range(60):
                mid = 0.5 * (lo + hi)
                lo, hi = (mid, hi) if distorted(mid) < corner else (lo, mid)
            if hi >= corner / MAX_DISTORTION:
                return None
            factor = f"{hi / corner:.3g}"
        return (
            f"distortion d = {coefficients} puts the image corners {factor} times as far "
            f"from the principal point undistorted as distorted (no lens does more than "
            f"{MAX_DISTORTION:g} either way)"
        )


def look_at(
    center: np.ndarray, target: np.ndarray, up=(0.0, 0.0, 1.0)
) -> tuple[np.ndarray, np.ndarray]:
    """(R, t) of a camera at ``center`` looking at ``target``; image y points down."""
    center = np.asarray(center, dtype=float)
    z = np.asarray(target, dtype=float) - center
    z /= np.linalg.norm(z)
    x = np.cross(z, np.asarray(up, dtype=float))
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    rot = np.stack([x, y, z])
    return rot, -rot @ center
