# SPDX-License-Identifier: BSD-3-Clause
"""Health of the particle distribution (thesis §4.2.1).

The *eccentricity* plot sorts the normalised weights and draws their cumulative sum
at k/n: a straight diagonal for equal weights, bending towards (1, 0) as a few
particles take all the weight.  We report the curve, its area (0.5 for equal
weights, towards 0 when eccentric; we call this the eccentricity area), and the
effective sample size 1 / sum w^2.
"""

from __future__ import annotations

import numpy as np


def eccentricity_curve(
    weights: np.ndarray, points: int | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """(k/n, cumulative sorted weight), optionally resampled to ``points`` points."""
    w = np.sort(np.asarray(weights, dtype=float))
    n = w.size
    x = np.arange(0, n + 1) / n
    y = np.concatenate([[0.0], np.cumsum(w)])
    y /= y[-1] if y[-1] > 0 else 1.0
    if points is not None and points < n + 1:
        xs = np.linspace(0.0, 1.0, points)
        return xs, np.interp(xs, x, y)
    return x, y


def eccentricity_area(weights: np.ndarray) -> float:
    x, y = eccentricity_curve(weights)
    return float(np.sum(0.5 * (y[1:] + y[:-1]) * np.diff(x)))


def effective_sample_size(weights: np.ndarray) -> float:
    w = np.asarray(weights, dtype=float)
    s = w.sum()
    return float(s * s / np.sum(w * w)) if s > 0 else 0.0
