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

Offline, the frames can also be tracked twice: forwards, from the initial pose, and
backwards, from the last frame to the first, starting from the forward estimate of the
last frame (``body-tracker track --backward``, on by default).  Each pass's estimate of a
frame rests on the frames before it in its own direction, so the two trail the motion
from opposite sides and take different paths through the likelihood's near-equal modes;
:func:`two_way` combines them, each joint weighted by how sure each pass is of it (its
particles' spread).  This is the Gaussian form of two-filter smoothing (Briers, Doucet and
Maskell 2010), with the passes' particle clouds summarised by their means and spreads.

Offline, the whole job can also be run more than once, each run with a seed of its own
(``body-tracker track --runs``): the runs take different paths through those modes and
:func:`ensemble_mean` averages their joints.

A live node cannot do any of these without waiting for later frames, so the node publishes the
forward estimate of each frame as it comes (docs/experiments/two-way.md, *The backward pass*).
"""

from __future__ import annotations

import numpy as np

# frames: the default sigma of ``body-tracker track --smooth``
SMOOTH = 1.0
TRUNCATE = 3.0  # the kernel reaches this many sigmas
# track --backward: the frames tracked again from the last back to the first, and combined
BACKWARD = True
GATE = 16.0  # two_way: passes further apart than 4 standard deviations hold different modes
VAR_FLOOR = 1e-6  # m^2: the least particle spread two_way weighs a joint by (1 mm squared)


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


def two_way(
    forward: np.ndarray,
    backward: np.ndarray,
    var_forward: np.ndarray | None = None,
    var_backward: np.ndarray | None = None,
    gate: float = GATE,
) -> np.ndarray:
    """The joints of a forward and a backward pass over the same frames, combined.

    ``forward`` and ``backward`` (F, J, 3) are the two passes' estimates of the same
    frames, in frame order.  With the passes' particle spreads ``var_forward`` and
    ``var_backward`` (F, J: the weighted mean squared distance of the particles' joint
    from their weighted mean, m^2; :meth:`Tracker.joint_spread`), each joint is their
    inverse-variance weighted mean: the pass that is surer of a joint at a frame counts
    more (the Gaussian form of two-filter smoothing; Briers, Doucet and Maskell 2010),
    each spread floored at ``VAR_FLOOR``.  Where the two estimates of a joint lie
    further apart than ``gate`` times the sum of their spreads (squared distance; 16:
    four standard deviations), the passes hold different modes (one has lost that limb)
    and a mean of the two would be neither: the forward pass's estimate is kept there,
    the one that started from the given initial pose.  Without spreads, the plain mean.
    A joint one pass lacks takes the other's value; one both lack stays NaN.
    """
    f, b = np.asarray(forward, float), np.asarray(backward, float)
    if f.shape != b.shape:
        raise ValueError(f"the passes differ in shape: {f.shape} and {b.shape}")
    apart = np.zeros(f.shape[:-1], bool)
    if var_forward is None or var_backward is None:
        wf = np.ones(f.shape[:-1])
        wb = np.ones(b.shape[:-1])
    else:
        vf = np.maximum(np.asarray(var_forward, float), VAR_FLOOR)
        vb = np.maximum(np.asarray(var_backward, float), VAR_FLOOR)
        if vf.shape != f.shape[:-1] or vb.shape != b.shape[:-1]:
            raise ValueError(f"spreads of shape {vf.shape}, {vb.shape} for joints {f.shape}")
        wf, wb = 1.0 / vf, 1.0 / vb
        with np.errstate(invalid="ignore"):
            apart = np.sum((f - b) ** 2, axis=-1) > gate * (vf + vb)
    has_f = np.all(np.isfinite(f), axis=-1) & np.isfinite(wf)
    has_b = np.all(np.isfinite(b), axis=-1) & np.isfinite(wb) & ~(apart & has_f)
    wf = np.where(has_f, wf, 0.0)[..., None]
    wb = np.where(has_b, wb, 0.0)[..., None]
    total = wf + wb
    with np.errstate(invalid="ignore", divide="ignore"):
        out = (wf * np.nan_to_num(f) + wb * np.nan_to_num(b)) / total
    return np.where(total > 0, out, np.nan)


def ensemble_mean(tracks: list) -> np.ndarray:
    """Independent runs' joints, each (F, ...), averaged entry by entry over the runs.

    An entry missing (NaN) in some runs is the mean of the others; missing in all, NaN.
    """
    t = np.array(tracks, dtype=float)
    if len(t) == 0:
        raise ValueError("ensemble_mean needs one run at least")
    known = np.isfinite(t)
    count = known.sum(axis=0)
    total = np.where(known, t, 0.0).sum(axis=0)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(count > 0, total / count, np.nan)
