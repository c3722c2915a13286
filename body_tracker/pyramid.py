# SPDX-License-Identifier: BSD-3-Clause
"""Gaussian image pyramids (thesis §2.1.2) and the derivatives the measurements steer.

Each level is a Gaussian blur of the one below at half the linear resolution
(``cv2.pyrDown``: 5-tap binomial blur, then every other pixel), four levels in all
("we never consider pyramid levels coarser than that shown in (d)").  Level ``l``
pixel coordinates are level-0 coordinates divided by 2**l, because pyrDown keeps the
even pixels.

First derivatives (for oriented edges) and second derivatives (for oriented ridges)
of every colour channel are computed lazily, only for the measurements that ask for
them, and only over the region of the image the particles can reach
(:func:`level_window`, :func:`upsample`).  Images are float32 in [0, 1].
"""

from __future__ import annotations

import cv2
import numpy as np

LEVELS = 4


def to_float(image: np.ndarray) -> np.ndarray:
    """uint8 (or float) image -> float32 in [0, 1], always with a channel axis."""
    img = np.asarray(image)
    if img.dtype == np.uint8:
        out = img.astype(np.float32)
        out *= np.float32(1.0 / 255.0)
    else:
        out = img.astype(np.float32, copy=False)
    return out[..., None] if out.ndim == 2 else out


def gradient(img: np.ndarray) -> np.ndarray:
    """(H, W, 2C) float32, channels [Ix(c0..), Iy(c0..)] (Sobel / 8).

    The Sobel derivative of an image in [0, 1] is at most 0.5 per axis, so a
    steered edge response |sin(t) Ix - cos(t) Iy| is at most 1.
    """
    ix = cv2.Sobel(img, cv2.CV_32F, 1, 0, ksize=3, scale=0.125, borderType=cv2.BORDER_REFLECT)
    iy = cv2.Sobel(img, cv2.CV_32F, 0, 1, ksize=3, scale=0.125, borderType=cv2.BORDER_REFLECT)
    ix = ix if ix.ndim == 3 else ix[..., None]
    iy = iy if iy.ndim == 3 else iy[..., None]
    return np.concatenate([ix, iy], axis=2)


def hessian(img: np.ndarray) -> np.ndarray:
    """(H, W, 3C) float32, channels [Ixx.., Iyy.., Ixy..].

    Ixx, Iyy are [1 -2 1] x [1 2 1]/4 (at most 2 in magnitude on [0, 1] images),
    Ixy is the 3x3 cross kernel / 4 (at most 0.5); a steered ridge response is
    therefore at most 2 + 0.5 = 2.5 (RIDGE_KAPPA).
    """
    parts = []
    for dx, dy in ((2, 0), (0, 2), (1, 1)):
        d = cv2.Sobel(img, cv2.CV_32F, dx, dy, ksize=3, scale=0.25, borderType=cv2.BORDER_REFLECT)
        parts.append(d if d.ndim == 3 else d[..., None])
    return np.concatenate(parts, axis=2)


def level_window(shape: tuple, level: int, box: tuple, pad: int = 2) -> tuple[int, int, int, int]:
    """The pixels of one level that the reads over a level-0 box need.

    The level-``level`` pixels (x0, y0, x1, y1), end exclusive, that bilinear reads at
    ``p / 2**level`` need for every level-0 pixel p of ``box`` (x0, y0, x1, y1 inclusive),
    plus ``pad`` pixels on each side so that 3x3 derivatives there equal the whole image's.
    """
    h, w = shape[:2]
    f = 1 << level
    bx0, by0, bx1, by1 = box
    return (
        max(bx0 // f - pad, 0),
        max(by0 // f - pad, 0),
        min(-(-bx1 // f) + pad + 1, w),
        min(-(-by1 // f) + pad + 1, h),
    )


def upsample(part: np.ndarray, origin: tuple[int, int], level: int, box: tuple) -> np.ndarray:
    """Bilinear values of a level's map at every level-0 pixel of a box.

    Bilinear values of a level-``level`` map at ``p / 2**level`` for every level-0 pixel p
    of ``box``: (h, w[, C]) float32.  ``part`` holds the level's pixels from ``origin`` on.

    For level 0 this is the crop itself; otherwise the sample positions fall on
    multiples of 1 / 2**level, which OpenCV's interpolation table holds exactly.
    """
    bx0, by0, bx1, by1 = box
    ox, oy = origin
    size = (bx1 - bx0 + 1, by1 - by0 + 1)
    if level == 0:
        return part[by0 - oy : by1 - oy + 1, bx0 - ox : bx1 - ox + 1]
    f = 1.0 / (1 << level)
    m = np.array([[f, 0.0, bx0 * f - ox], [0.0, f, by0 * f - oy]])
    out = cv2.warpAffine(
        part,
        m,
        size,
        flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
        borderMode=cv2.BORDER_REPLICATE,
    )
    return out if out.ndim == part.ndim else out[..., None]


class Pyramid:
    """Four levels of one image, with first and second derivatives on demand."""

    def __init__(self, image: np.ndarray, levels: int = LEVELS):
        base = to_float(image)
        self.shape = base.shape[:2]
        self.channels = base.shape[2]
        self.levels = [base]
        for _ in range(levels - 1):
            down = cv2.pyrDown(self.levels[-1])
            self.levels.append(down if down.ndim == 3 else down[..., None])
        self._grad: list | None = None
        self._hess: list | None = None
        self._memo: dict = {}

    def memo(self, key, compute):
        """``compute()``, once per pyramid and key.

        ``compute()``, once per pyramid and key (what is derived from an image that stays,
        such as a background's statistics).
        """
        if key not in self._memo:
            self._memo[key] = compute()
        return self._memo[key]

    def __len__(self) -> int:
        return len(self.levels)

    @staticmethod
    def level_coords(x, y, level: int):
        s = np.float32(1.0 / (1 << level))
        return np.asarray(x, np.float32) * s, np.asarray(y, np.float32) * s

    @property
    def gradients(self) -> list[np.ndarray]:
        """Per level: :func:`gradient` of the whole level."""
        if self._grad is None:
            self._grad = [gradient(img) for img in self.levels]
        return self._grad

    @property
    def hessians(self) -> list[np.ndarray]:
        """Per level: :func:`hessian` of the whole level."""
        if self._hess is None:
            self._hess = [hessian(img) for img in self.levels]
        return self._hess


RIDGE_KAPPA = 2.5
EDGE_KAPPA = 1.0
