"""CONDENSATION (thesis §1.5; Isard and Blake 1998).

Each step: (1) resample the posterior at t-1, (2) propagate every particle through the
temporal prior, (3) weigh it by the image likelihood, (4-5) normalise.  Because the
proposal is the prior itself, the importance weight is the likelihood alone.  The
filter knows nothing about images: the likelihood is a function from states (N, D)
to log weights (N,), so it is tested here with toy models and used by the tracker
with the thesis's measurements.

Resampling happens every step, as in the thesis, unless ``ess_threshold`` < 1 asks
for it only when the effective sample size falls below that fraction of N.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .diagnostics import effective_sample_size
from .likelihood import normalise_log
from .prior import TemporalPrior
from .resampling import resample


@dataclass
class Estimate:
    mean: np.ndarray  # (D,) weighted posterior mean
    best: np.ndarray  # (D,) the heaviest particle
    top_states: np.ndarray  # (K, D) heaviest first
    top_weights: np.ndarray  # (K,)
    ess: float


class ParticleFilter:
    def __init__(self, prior: TemporalPrior, particles: int, rng: np.random.Generator,
                 resampling: str = "systematic", ess_threshold: float = 1.0):
        if particles < 1:
            raise ValueError("need at least one particle")
        self.prior = prior
        self.model = prior.model
        self.n = int(particles)
        self.rng = rng
        self.resampling = resampling
        self.ess_threshold = float(ess_threshold)
        self.states = None
        self.previous = None
        self.log_weights = None
        resample(resampling, np.ones(1), 1, rng)  # validates the scheme name early

    @property
    def weights(self) -> np.ndarray:
        return np.exp(self.log_weights)

    def initialise(self, state: np.ndarray, spread: np.ndarray | None = None) -> None:
        """All particles at the known initial configuration (optionally spread)."""
        s = np.repeat(np.asarray(state, dtype=float)[None], self.n, axis=0)
        if spread is not None:
            s = self.model.clip(s + self.rng.standard_normal(s.shape) * spread)
        self.states = s
        self.previous = s.copy()
        self.log_weights = np.full(self.n, -np.log(self.n))

    def step(self, log_likelihood, top_k: int = 10) -> Estimate:
        if self.states is None:
            raise RuntimeError("initialise the filter before stepping it")
        w = self.weights
        if effective_sample_size(w) < self.ess_threshold * self.n + 1e-9:
            idx = resample(self.resampling, w, self.n, self.rng)
            carried = np.full(self.n, -np.log(self.n))
        else:
            idx = np.arange(self.n)
            carried = self.log_weights
        parents, grand = self.states[idx], self.previous[idx]
        moved = self.prior.propagate(parents, grand, self.rng)
        ll = np.asarray(log_likelihood(moved), dtype=float)
        if ll.shape != (self.n,):
            raise ValueError(f"likelihood returned shape {ll.shape}, expected ({self.n},)")
        self.log_weights = normalise_log(carried + np.where(np.isfinite(ll), ll, -np.inf))
        self.previous, self.states = parents, moved
        return self.estimate(top_k)

    def estimate(self, top_k: int = 10) -> Estimate:
        w = self.weights
        mean = w @ self.states
        wraps = self.model.wraps
        if wraps.any():
            a = self.states[:, wraps]
            mean[wraps] = np.arctan2(w @ np.sin(a), w @ np.cos(a))
        order = np.argsort(-w, kind="stable")[: max(1, top_k)]
        return Estimate(mean=mean, best=self.states[order[0]].copy(), top_states=self.states[order].copy(),
                        top_weights=w[order].copy(), ess=effective_sample_size(w))
