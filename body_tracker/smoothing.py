# SPDX-License-Identifier: BSD-3-Clause
"""Smoothing a tracked joint trajectory over time (offline only).

The filter publishes each frame's estimate from that frame and the ones before it; the
estimate jitters from frame to frame by the particles' spread.  Offline, where the whole
sequence has been tracked, each joint coordinate can be averaged with its neighbours in
time both ways: a Gaussian of ``sigma`` frames (``body-tracker track --smooth``), the
kernel's samples beyond either end of the sequence taking the end's value (within three
sigmas of an end, a joint that moves there lags a little).  Joints a model lacks (NaN
in every frame) stay NaN; a joint missing in some frames is averaged over the frames
that have it, and stays missing where it was.

A live node cannot do this without waiting for later frames, so the node publishes the
unsmoothed estimates (README, *Offline commands*).
"""

from __future__ import annotations

import numpy as np

# frames: the default sigma of ``body-tracker track --smooth``
SMOOTH = 1.0
TRUNCATE = 3.0  # the kernel reaches this many sigmas


def smooth_track(positions: np.ndarray, sigma: float) -> np.ndarray:
    """``positions`` (F, ...) averaged over frames (axis 0) by a Gaussian of ``sigma`` frames.

    ``sigma`` 0 returns a copy unchanged.  NaN entries take no part and stay NaN.
    """
    from scipy.ndimage import gaussian_filter1d

    if not np.isfinite(sigma) or sigma < 0:
        raise ValueError(f"sigma must be a finite number >= 0, got {sigma!r}")
    p = np.array(positions, dtype=float)
    if sigma == 0 or len(p) < 2:
        return p
    known = np.isfinite(p)
    weight = gaussian_filter1d(
        known.astype(float), sigma, axis=0, mode="nearest", truncate=TRUNCATE
    )
    total = gaussian_filter1d(
        np.where(known, p, 0.0), sigma, axis=0, mode="nearest", truncate=TRUNCATE
    )
    with np.errstate(invalid="ignore", divide="ignore"):
        out = total / weight
    return np.where(known, out, np.nan)
