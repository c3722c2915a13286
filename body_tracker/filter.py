# SPDX-License-Identifier: BSD-3-Clause
"""CONDENSATION (thesis §1.5; Isard and Blake 1998).

Each step: (1) resample the posterior at t-1, (2) propagate every particle through the
temporal prior, (3) weigh it by the image likelihood, (4-5) normalise.  Because the
proposal is the prior itself, the importance weight is the likelihood alone.  The
filter knows nothing about images: the likelihood is a function from states (N, D)
to log weights (N,), so it is tested here with toy models and used by the tracker
with the thesis's measurements.

Resampling happens every step, as in the thesis, unless ``ess_threshold`` < 1 asks
for it only when the effective sample size falls below that fraction of N.

Annealing (beyond the thesis).  With ``layers`` > 1 each step refines the particle
set in the manner of Deutscher, Blake and Reid's annealed particle filter (CVPR
2000): the propagated particles are weighed by the likelihood raised to a power
beta < 1 chosen so that a fraction ``survival`` of them effectively survives,
resampled, and diffused again with the prior's noise scaled by ``anneal_scale``
per layer; the last layer weighs with the likelihood itself (beta = 1).  This
spends ``layers`` likelihood evaluations per frame to follow fast limbs that
plain CONDENSATION loses with the same number of particles; ``layers=1`` is the
thesis's filter exactly.

Tempering (beyond the thesis).  On real footage the likelihood is sharper than the
model is right (the limbs are cylinders, the measurements correlated across samples
and cameras), and the final weights collapse onto a handful of particles, so the
estimate jumps with whichever particle scored luckiest.  ``temper`` multiplies the
final layer's log-likelihood by a fixed factor; ``target_ess`` (a fraction of N, 0:
off) lowers the final exponent, as the annealing layers do theirs, until the weights
keep that effective sample size.  ``temper=1, target_ess=0`` is plain importance
weighting.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .diagnostics import effective_sample_size
from .likelihood import normalise_log
from .prior import TemporalPrior
from .resampling import SCHEMES, resample


@dataclass
class Estimate:
    mean: np.ndarray  # (D,) weighted posterior mean
    best: np.ndarray  # (D,) the heaviest particle
    top_states: np.ndarray  # (K, D) heaviest first
    top_weights: np.ndarray  # (K,)
    ess: float


class ParticleFilter:
    def __init__(
        self,
        prior: TemporalPrior,
        particles: int,
        rng: np.random.Generator,
        resampling: str = "systematic",
        ess_threshold: float = 1.0,
        layers: int = 1,
        survival: float = 0.5,
        anneal_scale: float = 0.5,
        temper: float = 1.0,
        target_ess: float = 0.0,
    ):
        if particles < 1:
            raise ValueError("need at least one particle")
        if layers < 1:
            raise ValueError("need at least one layer")
        if not 0.0 < survival <= 1.0 or not 0.0 < anneal_scale <= 1.0:
            raise ValueError("survival and anneal_scale must lie in (0, 1]")
        if not 0.0 < temper <= 1.0 or not 0.0 <= target_ess <= 1.0:
            raise ValueError("temper must lie in (0, 1] and target_ess in [0, 1]")
        self.temper = float(temper)
        self.target_ess = float(target_ess)
        self.layers = int(layers)
        self.survival = float(survival)
        self.anneal_scale = float(anneal_scale)
        self.prior = prior
        self.model = prior.model
        self.n = int(particles)
        self.rng = rng
        self.resampling = resampling
        self.ess_threshold = float(ess_threshold)
        # empty until initialise(): (N, D) states, their states one frame ago, (N,) log weights
        self.states = np.empty((0, self.model.dim))
        self.previous = np.empty((0, self.model.dim))
        self.log_weights = np.empty(0)
        if (
            resampling not in SCHEMES
        ):  # checked without drawing: the random stream stays the filter's
            raise ValueError(
                f"unknown resampling scheme {resampling!r}; expected one of {', '.join(SCHEMES)}"
            )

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
        self.prior.reset(state)

    def step(self, log_likelihood, top_k: int = 10) -> Estimate:
        """One frame.

        ``log_likelihood(states (N, D), layer)`` returns log weights (N,); ``layer`` counts
        the annealing layers of this frame from 0.
        """
        if not len(self.states):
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
        ll = self._evaluate(log_likelihood, moved, 0)
        for layer in range(1, self.layers):
            beta = (
                annealing_exponent(carried, ll, self.survival * self.n)
                if np.isfinite(ll).any()
                else 1.0
            )
            w = np.exp(normalise_log(carried + beta * ll))
            pick = resample(self.resampling, w, self.n, self.rng)
            parents = parents[pick]
            scale = self.anneal_scale**layer
            moved = self.prior.perturb(moved[pick], scale, self.rng)
            carried = np.full(self.n, -np.log(self.n))
            ll = self._evaluate(log_likelihood, moved, layer)
        self.log_weights = normalise_log(carried + self.final_exponent(carried, ll) * ll)
        self.previous, self.states = parents, moved
        est = self.estimate(top_k)
        self.prior.observe(est.mean)  # the adaptive noise and the stance foot follow it
        return est

    def final_exponent(self, carried: np.ndarray, ll: np.ndarray) -> float:
        """Return the exponent of the likelihood in the final weights.

        The power of the likelihood in the final weights: ``temper``, lowered further
        where needed to keep an effective sample size of ``target_ess`` * N.
        """
        beta = self.temper
        if self.target_ess > 0 and np.isfinite(ll).any():
            beta *= annealing_exponent(carried, beta * ll, self.target_ess * self.n)
        return beta

    def _evaluate(self, log_likelihood, states: np.ndarray, layer: int) -> np.ndarray:
        ll = np.asarray(log_likelihood(states, layer), dtype=float)
        if ll.shape != (self.n,):
            raise ValueError(f"likelihood returned shape {ll.shape}, expected ({self.n},)")
        return np.where(np.isfinite(ll), ll, -np.inf)

    def estimate(self, top_k: int = 10) -> Estimate:
        w = self.weights
        mean = w @ self.states
        wraps = self.model.wraps
        if wraps.any():
            a = self.states[:, wraps]
            mean[wraps] = np.arctan2(w @ np.sin(a), w @ np.cos(a))
        order = np.argsort(-w, kind="stable")[: max(1, top_k)]
        return Estimate(
            mean=mean,
            best=self.states[order[0]].copy(),
            top_states=self.states[order].copy(),
            top_weights=w[order].copy(),
            ess=effective_sample_size(w),
        )


def annealing_exponent(
    carried: np.ndarray, ll: np.ndarray, target_ess: float, iterations: int = 40
) -> float:
    """The annealing exponent of one layer.

    The largest beta in (0, 1] whose weights exp(carried + beta * ll) keep an effective
    sample size of at least ``target_ess`` (bisection: the ESS falls as beta grows).
    """
    n = carried.size

    def ess(beta):
        # the effective sample size of exp(carried + beta * ll), normalised: the constant
        # cancels in (sum w)^2 / sum w^2, so only the largest log weight is taken out
        x = carried + beta * ll
        top = np.max(x)
        if not np.isfinite(top):
            return float(n)  # normalise_log's uniform weights
        w = np.exp(x - top)
        s = w.sum()
        return float(s * s / np.dot(w, w))

    if ess(1.0) >= target_ess:
        return 1.0
    lo, hi = 0.0, 1.0
    for _ in range(iterations):
        mid = 0.5 * (lo + hi)
        if ess(mid) >= target_ess:
            lo = mid
        else:
            hi = mid
    return max(lo, 1e-6)
