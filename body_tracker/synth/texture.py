# SPDX-License-Identifier: BSD-3-Clause
"""Colour and texture helpers shared by the person's clothing and the scene's materials."""

from __future__ import annotations

import cv2
import numpy as np


def _hsv(h, s, v) -> np.ndarray:
    px = np.array([[[int(h * 179) % 180, int(s * 255), int(v * 255)]]], dtype=np.uint8)
    return cv2.cvtColor(px, cv2.COLOR_HSV2RGB)[0, 0] / 255.0


def _periodic_noise(rng, h: int, w: int, sigma: float) -> np.ndarray:
    """Unit-variance Gaussian-smoothed noise (h, w), periodic in both directions."""
    n = rng.standard_normal((h, w)).astype(np.float32)
    pad = int(np.ceil(3 * sigma)) + 1
    big = np.pad(n, pad, mode="wrap")
    big = cv2.GaussianBlur(big, (0, 0), sigma, borderType=cv2.BORDER_REFLECT)
    out = big[pad : pad + h, pad : pad + w]
    return (out - out.mean()) / (out.std() + 1e-9)


def _sample(image: np.ndarray, x: np.ndarray, y: np.ndarray, wrap: bool = True) -> np.ndarray:
    """Bilinear lookup of ``image`` (H, W[, C]) at texel coordinates x, y (wrapping or clamped)."""
    h, w = image.shape[:2]
    x0, y0 = np.floor(x), np.floor(y)
    fx, fy = x - x0, y - y0
    x0, y0 = x0.astype(np.int64), y0.astype(np.int64)
    if wrap:
        xs, ys = (x0 % w, (x0 + 1) % w), (y0 % h, (y0 + 1) % h)
    else:
        xs = (np.clip(x0, 0, w - 1), np.clip(x0 + 1, 0, w - 1))
        ys = (np.clip(y0, 0, h - 1), np.clip(y0 + 1, 0, h - 1))
    if image.ndim == 3:
        fx, fy = fx[:, None], fy[:, None]
    return (image[ys[0], xs[0]] * (1 - fx) + image[ys[0], xs[1]] * fx) * (1 - fy) + (
        image[ys[1], xs[0]] * (1 - fx) + image[ys[1], xs[1]] * fx
    ) * fy
