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

Islands (beyond the thesis; Verge, Dubarry, Del Moral and Moulines, Statistics and
Computing 2015).  On real footage the likelihood has several near-equal modes (an arm
raised or hanging, a leg in front or behind), and one filter's resampling picks one of
them by chance, frame after frame: runs that differ only by their seed end up far apart,
and the mean of several such runs is better than any of them.  With ``islands`` K > 1
the N particles are K groups of N / K that never mix: each is resampled, annealed and
tempered within itself as a filter of its own, its weights sum to 1 / K, and the
estimate (the weighted mean over all particles) is the mean of the K islands' means.
The likelihood is still evaluated once for all N particles.  ``islands=1`` is the one
filter above, draw for draw.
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
        islands: int = 1,
    ):
        if particles < 1:
            raise ValueError("need at least one particle")
        if not 1 <= islands <= particles:
            raise ValueError(f"islands must lie in [1, particles], got {islands}")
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
        self.islands = int(islands)
        # each island's particles: contiguous slices of near-equal size
        bounds = np.linspace(0, self.n, self.islands + 1).round().astype(int)
        self._slices = [slice(int(a), int(b)) for a, b in zip(bounds[:-1], bounds[1:])]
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
        self.log_weights = self._uniform()
        self.prior.reset(state)

    def _uniform(self) -> np.ndarray:
        """Log weights, uniform within each island, each island's summing to 1 / islands."""
        if self.islands == 1:
            return np.full(self.n, -np.log(self.n))
        out = np.empty(self.n)
        for sl in self._slices:
            out[sl] = -np.log(sl.stop - sl.start) - np.log(self.islands)
        return out

    def _within(self, log_w: np.ndarray, sl: slice) -> np.ndarray:
        """An island's log weights renormalised to sum to 1 (the whole set: as they are)."""
        return log_w if self.islands == 1 else normalise_log(log_w[sl])

    def _resample(self, log_w: np.ndarray) -> np.ndarray:
        """Ancestor indices, each island resampled from its own weights."""
        if self.islands == 1:
            return resample(self.resampling, np.exp(log_w), self.n, self.rng)
        idx = np.empty(self.n, dtype=np.intp)
        for sl in self._slices:
            w = np.exp(normalise_log(log_w[sl]))
            idx[sl] = sl.start + resample(self.resampling, w, sl.stop - sl.start, self.rng)
        return idx

    def step(self, log_likelihood, top_k: int = 10) -> Estimate:
        """One frame.

        ``log_likelihood(states (N, D), layer)`` returns log weights (N,); ``layer`` counts
        the annealing layers of this frame from 0.
        """
        if not len(self.states):
            raise RuntimeError("initialise the filter before stepping it")
        if self._needs_resampling():
            idx = self._resample(self.log_weights)
            carried = self._uniform()
        else:
            idx = np.arange(self.n)
            carried = self.log_weights
        parents, grand = self.states[idx], self.previous[idx]
        moved = self.prior.propagate(parents, grand, self.rng)
        ll = self._evaluate(log_likelihood, moved, 0)
        for layer in range(1, self.layers):
            tempered = np.empty(self.n)
            for sl in self._slices:
                c, v = self._within(carried, sl), ll[sl]
                size = sl.stop - sl.start
                beta = (
                    annealing_exponent(c, v, self.survival * size) if np.isfinite(v).any() else 1.0
                )
                tempered[sl] = c + beta * v
            pick = self._resample(tempered if self.islands > 1 else normalise_log(tempered))
            parents = parents[pick]
            scale = self.anneal_scale**layer
            moved = self.prior.perturb(moved[pick], scale, self.rng)
            carried = self._uniform()
            ll = self._evaluate(log_likelihood, moved, layer)
        final = np.empty(self.n)
        for sl in self._slices:
            c, v = self._within(carried, sl), ll[sl]
            final[sl] = normalise_log(c + self.final_exponent(c, v) * v)
        if self.islands > 1:
            final -= np.log(self.islands)
        self.log_weights = final
        self.previous, self.states = parents, moved
        est = self.estimate(top_k)
        self.prior.observe(est.mean)  # the adaptive noise and the stance foot follow it
        return est

    def _needs_resampling(self) -> bool:
        """Whether the weights are resampled before this step (``ess_threshold``).

        With islands, where any island's effective sample size is below the threshold
        (all are resampled then, each within itself).
        """
        if self.islands == 1:
            return effective_sample_size(self.weights) < self.ess_threshold * self.n + 1e-9
        return any(
            effective_sample_size(np.exp(normalise_log(self.log_weights[sl])))
            < self.ess_threshold * (sl.stop - sl.start) + 1e-9
            for sl in self._slices
        )

    def final_exponent(self, carried: np.ndarray, ll: np.ndarray) -> float:
        """Return the exponent of the likelihood in the final weights.

        The power of the likelihood in the final weights: ``temper``, lowered further
        where needed to keep an effective sample size of ``target_ess`` * N.
        """
        beta = self.temper
        if self.target_ess > 0 and np.isfinite(ll).any():
            beta *= annealing_exponent(carried, beta * ll, self.target_ess * carried.size)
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
