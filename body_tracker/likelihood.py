# SPDX-License-Identifier: BSD-3-Clause
"""Dynamic likelihood mappings (thesis §3.1) and merging across measurements (§3.2.2).

Each measurement function has its own Gaussian over its measurement values, refitted
from a window of its recent measurements:

- mean mu = the largest measurement in the window (§3.1.1: mu >= Max(M));
- sigma = m_max - m_lambda, where m_lambda is the lambda-quantile of the window, so the
  top (1 - lambda) of the measurements lie within sigma of mu (§3.1.3).

Defaults follow §4.2: edge 0.9, ridge 0.9, background 0.45, template 0.45.  The
window holds the last ``window`` frames of measurements (every particle, limb and
camera), and mu, sigma are refitted every ``refit_every`` frames.  A limb with no
visible sample gets the median of the window (§3.1.4) before the mapping is
evaluated, so it neither rewards nor penalises its particle.

Everything stays in the log domain: the log-likelihood of one measurement value is
-(m - mu)^2 / (2 sigma^2) (the normalising constant is the same for all particles).

Beyond the thesis, the mapping can be made robust: with ``outlier_z`` = c, a
measurement more than c sigmas from mu costs no more than one at c sigmas (a
truncated quadratic, i.e. a Gaussian mixed with a flat outlier density).  One limb
seen by one camera can then no longer veto a pose on its own.  This matters on real
footage: where a limb's colour matches the background (dark hair against a dark
wall), the background measurement of the true pose is near zero, and the head's
large static weight (Table 3.2) let that one value drag the whole body off the
person.  ``outlier_z`` = inf is the thesis's mapping.
"""

from __future__ import annotations

from collections import deque

import numpy as np

DEFAULT_LAMBDAS = {
    "edge": 0.9,
    "ridge": 0.9,
    "background": 0.45,
    "template": 0.45,
    "coverage": 0.45,
}
_MIN_SIGMA = 1e-4


class DynamicGaussian:
    """The likelihood mapping p(m | m_k) of one measurement function."""

    def __init__(
        self, lam: float, window: int = 3, refit_every: int = 1, outlier_z: float = np.inf
    ):
        if not 0.0 < lam < 1.0:
            raise ValueError(f"lambda must lie in (0, 1), not {lam}")
        if window < 1 or refit_every < 1:
            raise ValueError("window and refit_every must be at least 1")
        if not outlier_z > 0:
            raise ValueError(f"outlier_z must be positive, not {outlier_z}")
        self.lam = float(lam)
        self.outlier_z = float(outlier_z)
        self.refit_every = int(refit_every)
        self._frames: deque = deque(maxlen=int(window))
        self._since_fit = 0
        self.mu = 1.0
        self.sigma = 1.0
        self.median = 0.5
        self.fitted = False

    @property
    def window(self) -> np.ndarray:
        return np.concatenate(list(self._frames)) if self._frames else np.zeros(0, np.float32)

    def add(self, values: np.ndarray) -> None:
        """Remember one frame's visible measurements; refit when due."""
        v = np.asarray(values, dtype=np.float32).ravel()
        v = v[np.isfinite(v)]
        if v.size == 0:
            return
        self._frames.append(v)
        self._since_fit += 1
        if not self.fitted or self._since_fit >= self.refit_every:
            self.refit()

    def refit(self) -> None:
        w = self.window
        if w.size == 0:
            return
        self.mu = float(w.max())
        self.sigma = max(self.mu - float(np.quantile(w, self.lam)), _MIN_SIGMA)
        self.median = float(np.median(w))
        self.fitted = True
        self._since_fit = 0

    def log_likelihood(self, values: np.ndarray) -> np.ndarray:
        z = np.minimum(
            np.abs(np.asarray(values, dtype=float) - self.mu) / self.sigma, self.outlier_z
        )
        return -0.5 * z * z

    def observe(self, values: np.ndarray, visible: np.ndarray, learn: bool = True) -> np.ndarray:
        """Log-likelihoods of one frame's measurements.

        One frame: fill hidden limbs with the median of *previous* measurements,
        add the visible ones to the window (unless ``learn`` is false: a second look
        at the same frame), and return the log-likelihoods.
        """
        values = np.asarray(values, dtype=float)
        visible = np.asarray(visible, dtype=bool)
        median_before = self.median if self.fitted else None
        if learn or not self.fitted:
            self.add(values[visible])
        fill = self.median if median_before is None else median_before
        return self.log_likelihood(np.where(visible, values, fill))


def normalise_log(log_w: np.ndarray) -> np.ndarray:
    """Log weights that sum to one in the linear domain (log-sum-exp)."""
    log_w = np.asarray(log_w, dtype=float)
    top = np.max(log_w)
    if not np.isfinite(top):
        return np.full(log_w.shape, -np.log(log_w.size))
    return log_w - (top + np.log(np.sum(np.exp(log_w - top))))


def merge(log_likelihoods) -> np.ndarray:
    """§3.2.2: normalise each measurement's particle distribution, multiply, renormalise.

    The thesis writes pi_trans = exp(LogMax - log pi_orig), which would invert the
    weights (the best particle would get the least); the intent, and what we do, is
    pi_trans = exp(log pi_orig - LogMax).  The product is taken in the log domain.
    Normalising each factor first changes the log weights only by a constant per
    measurement, so this equals summing the log-likelihoods; it is kept explicit
    because it keeps every intermediate in a sane range.
    """
    total = None
    for ll in log_likelihoods:
        n = normalise_log(ll)
        total = n if total is None else total + n
    if total is None:
        raise ValueError("no measurements to merge")
    return normalise_log(total)
