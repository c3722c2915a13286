"""Gaussian image pyramids (thesis §2.1.2) and the derivatives the measurements steer.

Each level is a Gaussian blur of the one below at half the linear resolution
(``cv2.pyrDown``: 5-tap binomial blur, then every other pixel), four levels in all
("we never consider pyramid levels coarser than that shown in (d)").  Level ``l``
pixel coordinates are level-0 coordinates divided by 2**l, because pyrDown keeps the
even pixels.

First derivatives (for oriented edges) and second derivatives (for oriented ridges)
of every colour channel are computed once per frame and camera, lazily, and only for
the measurements that ask for them.  Images are float32 in [0, 1].
"""

from __future__ import annotations

import cv2
import numpy as np

LEVELS = 4
_MAP_COLS = 4096  # cv2.remap wants maps smaller than 32767 in each dimension


def to_float(image: np.ndarray) -> np.ndarray:
    """uint8 (or float) image -> float32 in [0, 1], always with a channel axis."""
    img = np.asarray(image)
    if img.dtype == np.uint8:
        out = img.astype(np.float32) * np.float32(1.0 / 255.0)
    else:
        out = img.astype(np.float32, copy=False)
    return out[..., None] if out.ndim == 2 else out


def sample(image: np.ndarray, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Bilinear samples of ``image`` (H, W[, C]) at float pixel coordinates.

    ``x`` and ``y`` have any common shape S; the result has shape S + (C,).  Points
    outside the image take the nearest border value (callers mask them anyway).
    """
    shape = np.shape(x)
    n = int(np.prod(shape))
    img = image if image.ndim == 3 else image[..., None]
    channels = img.shape[2]
    if n == 0:
        return np.zeros(shape + (channels,), np.float32)
    rows = -(-n // _MAP_COLS)
    mx = np.zeros(rows * _MAP_COLS, np.float32)
    my = np.zeros(rows * _MAP_COLS, np.float32)
    mx[:n] = np.ravel(x)
    my[:n] = np.ravel(y)
    mx, my = mx.reshape(rows, _MAP_COLS), my.reshape(rows, _MAP_COLS)
    out = []
    # remap handles up to 4 channels per call efficiently
    for c0 in range(0, channels, 4):
        part = np.ascontiguousarray(img[..., c0:c0 + 4])
        r = cv2.remap(part, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
        out.append(r.reshape(rows * _MAP_COLS, -1)[:n])
    return np.concatenate(out, axis=1).reshape(shape + (channels,))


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

    def __len__(self) -> int:
        return len(self.levels)

    @staticmethod
    def level_coords(x, y, level: int):
        s = np.float32(1.0 / (1 << level))
        return np.asarray(x, np.float32) * s, np.asarray(y, np.float32) * s

    @property
    def gradients(self) -> list[np.ndarray]:
        """Per level: (H, W, 2C) float32, channels [Ix(c0..), Iy(c0..)] (Sobel / 8).

        The Sobel derivative of an image in [0, 1] is at most 0.5 per axis, so a
        steered edge response |sin(t) Ix - cos(t) Iy| is at most 1.
        """
        if self._grad is None:
            self._grad = []
            for img in self.levels:
                ix = cv2.Sobel(img, cv2.CV_32F, 1, 0, ksize=3, scale=0.125, borderType=cv2.BORDER_REFLECT)
                iy = cv2.Sobel(img, cv2.CV_32F, 0, 1, ksize=3, scale=0.125, borderType=cv2.BORDER_REFLECT)
                ix = ix if ix.ndim == 3 else ix[..., None]
                iy = iy if iy.ndim == 3 else iy[..., None]
                self._grad.append(np.concatenate([ix, iy], axis=2))
        return self._grad

    @property
    def hessians(self) -> list[np.ndarray]:
        """Per level: (H, W, 3C) float32, channels [Ixx.., Iyy.., Ixy..].

        Ixx, Iyy are [1 -2 1] x [1 2 1]/4 (at most 2 in magnitude on [0, 1] images),
        Ixy is the 3x3 cross kernel / 4 (at most 0.5); a steered ridge response is
        therefore at most 2 + 0.5 = 2.5 (RIDGE_KAPPA).
        """
        if self._hess is None:
            self._hess = []
            for img in self.levels:
                parts = []
                for dx, dy in ((2, 0), (0, 2), (1, 1)):
                    d = cv2.Sobel(img, cv2.CV_32F, dx, dy, ksize=3, scale=0.25, borderType=cv2.BORDER_REFLECT)
                    parts.append(d if d.ndim == 3 else d[..., None])
                self._hess.append(np.concatenate(parts, axis=2))
        return self._hess


RIDGE_KAPPA = 2.5
EDGE_KAPPA = 1.0
