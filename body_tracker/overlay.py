# SPDX-License-Identifier: BSD-3-Clause
"""Pictures for people who look rather than read.

- :func:`draw_pose`: the best pose and the top particles drawn on a camera image,
  in the thesis's colours (§4.1): the most likely particle in blue with an orange
  border, the others from green (likely) to red (less likely).
- :func:`eccentricity_plot`: the sorted cumulative weight curves of §4.2.1.

Drawing uses the cameras' exact projection of limb axis end points and straight
silhouette lines between them (the cheaper level of detail).
"""

from __future__ import annotations

import cv2
import numpy as np

from .body import BodyModel
from .camera import Camera
from .diagnostics import eccentricity_curve
from .projection import project_limbs

_BLUE = (200, 90, 20)
_ORANGE = (0, 140, 255)


def _polygons(model: BodyModel, cam: Camera, states: np.ndarray) -> np.ndarray:
    """(K, L, 4, 2) silhouette quadrilaterals of every limb of every state."""
    proj = project_limbs(cam, model.limb_geometry(states))
    n = proj.normal
    a, b = proj.start_px, proj.end_px
    h0, h1 = proj.half0[..., None], proj.half1[..., None]
    return np.stack([a + h0 * n, b + h1 * n, b - h1 * n, a - h0 * n], axis=2)


def _rank_colour(rank: int, count: int) -> tuple[int, int, int]:
    f = rank / max(count - 1, 1)  # 0 best .. 1 worst: green -> orange -> red
    return (0, int(220 * (1 - f) + 60 * f), int(60 + 195 * f))


def draw_pose(
    image: np.ndarray,
    model: BodyModel,
    cam: Camera,
    best: np.ndarray,
    others: np.ndarray | None = None,
    label: str | None = None,
) -> np.ndarray:
    out = np.ascontiguousarray(
        image.copy() if image.ndim == 3 else cv2.cvtColor(image, cv2.COLOR_GRAY2BGR)
    )
    if others is not None and len(others):
        polys = _polygons(model, cam, np.asarray(others))
        for rank in range(len(others) - 1, -1, -1):
            colour = _rank_colour(rank, len(others))
            for quad in polys[rank]:
                if np.all(np.isfinite(quad)):
                    cv2.polylines(
                        out, [np.round(quad).astype(np.int32)], True, colour, 1, cv2.LINE_AA
                    )
    polys = _polygons(model, cam, np.asarray(best)[None])[0]
    fill = out.copy()
    for quad in polys:
        if np.all(np.isfinite(quad)):
            cv2.fillConvexPoly(fill, np.round(quad).astype(np.int32), _BLUE, cv2.LINE_AA)
    out = cv2.addWeighted(fill, 0.45, out, 0.55, 0.0)
    for quad in polys:
        if np.all(np.isfinite(quad)):
            cv2.polylines(out, [np.round(quad).astype(np.int32)], True, _ORANGE, 2, cv2.LINE_AA)
    if label:
        cv2.putText(out, label, (8, 20), cv2.FONT_HERSHEY_SIMPLEX, 0.55, (0, 0, 0), 3, cv2.LINE_AA)
        cv2.putText(
            out, label, (8, 20), cv2.FONT_HERSHEY_SIMPLEX, 0.55, (255, 255, 255), 1, cv2.LINE_AA
        )
    return out


def eccentricity_plot(curves: dict, size: int = 360) -> np.ndarray:
    """A plot (BGR image) of cumulative sorted weight curves, one per label."""
    img = np.full((size, size, 3), 255, np.uint8)
    m = 36
    span = size - 2 * m

    def pt(x, y):
        return int(m + x * span), int(size - m - y * span)

    cv2.rectangle(img, pt(0, 0), pt(1, 1), (0, 0, 0), 1)
    cv2.line(img, pt(0, 0), pt(1, 1), (180, 180, 180), 1, cv2.LINE_AA)
    palette = [
        (200, 90, 20),
        (0, 140, 255),
        (40, 160, 40),
        (30, 30, 200),
        (150, 60, 150),
        (90, 90, 90),
    ]
    for i, (label, weights) in enumerate(curves.items()):
        x, y = eccentricity_curve(np.asarray(weights), points=200)
        poly = np.array([pt(a, b) for a, b in zip(x, y)], np.int32)
        colour = palette[i % len(palette)]
        cv2.polylines(img, [poly], False, colour, 2, cv2.LINE_AA)
        cv2.putText(
            img,
            str(label),
            (m + 6, m + 16 + 16 * i),
            cv2.FONT_HERSHEY_SIMPLEX,
            0.45,
            colour,
            1,
            cv2.LINE_AA,
        )
    cv2.putText(
        img,
        "fraction of particles (sorted)",
        (m, size - 10),
        cv2.FONT_HERSHEY_SIMPLEX,
        0.4,
        (0, 0, 0),
        1,
        cv2.LINE_AA,
    )
    cv2.putText(
        img,
        "cumulative weight",
        (4, m - 12),
        cv2.FONT_HERSHEY_SIMPLEX,
        0.4,
        (0, 0, 0),
        1,
        cv2.LINE_AA,
    )
    return img
