# SPDX-License-Identifier: BSD-3-Clause
"""Resampling schemes for the particle filter: indices of the particles to keep.

Each takes normalised weights W (N,) and returns M ancestor indices.  All are
unbiased: the expected number of copies of particle n is M * W[n].

- ``systematic`` (default): one uniform draw, M evenly spaced points; lowest variance
  in practice.
- ``multinomial``: the thesis's scheme (§1.5 step 1: "pick a random number between
  0 and 1, then find the particle whose weight occupies that space in the
  cumulative particle weight distribution"), M independent draws.
- ``stratified``: one uniform draw per stratum of width 1/M.
- ``residual``: floor(M W) copies deterministically, the rest multinomially.
"""

from __future__ import annotations

import numpy as np

SCHEMES = ("systematic", "multinomial", "stratified", "residual")


def _inverse_cdf(points: np.ndarray, weights: np.ndarray) -> np.ndarray:
    cdf = np.cumsum(weights)
    cdf[-1] = 1.0  # guard against round-off
    return np.minimum(np.searchsorted(cdf, points, side="right"), weights.size - 1)


def systematic(weights, m: int, rng: np.random.Generator) -> np.ndarray:
    return _inverse_cdf((rng.random() + np.arange(m)) / m, np.asarray(weights, float))


def stratified(weights, m: int, rng: np.random.Generator) -> np.ndarray:
    return _inverse_cdf((rng.random(m) + np.arange(m)) / m, np.asarray(weights, float))


def multinomial(weights, m: int, rng: np.random.Generator) -> np.ndarray:
    return _inverse_cdf(rng.random(m), np.asarray(weights, float))


def residual(weights, m: int, rng: np.random.Generator) -> np.ndarray:
    w = np.asarray(weights, float)
    copies = np.floor(m * w).astype(int)
    fixed = np.repeat(np.arange(w.size), copies)
    rest = m - fixed.size
    if rest == 0:
        return fixed
    left = m * w - copies
    extra = _inverse_cdf(rng.random(rest), left / left.sum())
    return np.concatenate([fixed, extra])


def resample(scheme: str, weights, m: int, rng: np.random.Generator) -> np.ndarray:
    try:
        fn = {
            "systematic": systematic,
            "multinomial": multinomial,
            "stratified": stratified,
            "residual": residual,
        }[scheme]
    except KeyError:
        raise ValueError(
            f"unknown resampling scheme {scheme!r}; expected one of {', '.join(SCHEMES)}"
        ) from None
    return fn(weights, m, rng)
