# SPDX-License-Identifier: BSD-3-Clause
"""The temporal prior p(phi_t | phi_t-1) (thesis §1.4, §1.5 step 2).

The thesis's prior is Gaussian diffusion with separate variances for the angular and
the positional parameters (§4.1, footnote 1).  Optionally each particle also keeps
moving with a fraction ``velocity`` of its own last step (a damped constant-velocity
model: the particle's state one frame ago travels with it through resampling), which
helps a walking person whose root moves steadily.  Joint limits are enforced by
reflection (body.BodyModel.clip).

Beyond the thesis, two parts follow the published estimate (the filter hands each
frame's estimate to :meth:`TemporalPrior.observe`):

- Adaptive noise (``adapt_gain`` > 0).  Each degree of freedom's sigma follows how much
  of the estimate's motion the drift does not predict: the innovation
  e_t = step_t - velocity * step_t-1 of the estimate, whose running RMS r (an
  exponential mean of e^2 over about ``adapt_frames`` frames) is what the diffusion has
  to cover.  sigma_t = clip(adapt_gain * r, adapt_floor * sigma, adapt_ceiling * sigma),
  with sigma the configured one (where r starts, so the first frames diffuse as without
  adaptation).  A joint that moves gets wider noise, one that keeps still narrower, so
  the same particles search where the motion is; the floor keeps a still joint that
  starts moving reachable, and the ceiling bounds the feedback of a noisy estimate
  (wide noise, a jittery estimate, wider noise).
- A planted stance foot (``stance_share`` > 0, models with both ankles and a root
  position).  A foot on the floor does not move: the stance foot is the lower ankle of
  the last estimate, planted unless it moved more than ``stance_speed`` between the
  last two estimates (a foot sliding on a treadmill, a shuffle).  For a random
  ``stance_share`` of the particles the root position is shifted after each diffusion
  (every annealing layer's too) so that the stance ankle stays where it was in that
  particle before the diffusion: the noise of the leg's joints then moves the body
  about the foot, as a person standing on it moves, instead of moving the foot.  The
  other particles diffuse freely, so a wrong stance foot or a step is not ruled out.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .body import BodyModel, wrap_angle
from .errors import InputError
from .settings import check_config, default

ANKLES = ("right_ankle", "left_ankle")


@dataclass
class PriorConfig:
    """The prior's settings; defaults and ranges in :mod:`body_tracker.settings`."""

    position_sigma: float = default("position_sigma")  # metres per frame, world position
    angle_sigma: float = default("angle_sigma")  # radians per frame, joint angles
    root_angle_sigma: float = default("root_angle_sigma")  # radians per frame, world rotation
    neck_sigma: float = default("neck_sigma")  # radians per frame, the neck's joints
    velocity: float = default(
        "velocity"
    )  # 0: pure diffusion (the thesis); 1: full constant velocity
    adapt_gain: float = default("adapt_gain")  # sigma per RMS of the estimate's innovation
    adapt_frames: float = default("adapt_frames")  # frames of the running RMS
    adapt_floor: float = default("adapt_floor")  # least sigma, times the configured sigma
    adapt_ceiling: float = default("adapt_ceiling")  # largest sigma, times the configured
    stance_share: float = default("stance_share")  # particles whose stance foot is planted
    stance_speed: float = default("stance_speed")  # metres per frame a planted foot moves at most
    sigmas: dict = field(
        default_factory=dict
    )  # per-DOF overrides by name (code-only: settings.py)

    def validate(self) -> None:
        try:
            check_config(self, "prior")
        except InputError as e:
            raise ValueError(str(e)) from None


class TemporalPrior:
    def __init__(self, model: BodyModel, config: PriorConfig | None = None):
        self.config = config or PriorConfig()
        self.config.validate()
        c = self.config
        sig = np.where(model.is_angle, c.angle_sigma, c.position_sigma).astype(float)
        for i, name in enumerate(model.dof_names):
            if name in ("yaw", "pitch", "roll"):
                sig[i] = c.root_angle_sigma
            elif name.startswith("neck_"):
                sig[i] = c.neck_sigma
        for name, value in c.sigmas.items():
            if name not in model.dof_names:
                raise ValueError(f"prior sigma for unknown DOF {name!r}")
            sig[model.dof_index(name)] = float(value)
        self.sigma = sig
        self.scale = 1.0  # widens the noise for a while after a loss (recovery.py)
        self.model = model
        self.reset()

    @property
    def model(self) -> BodyModel:
        return self._model

    @model.setter
    def model(self, model: BodyModel) -> None:
        # the shape fit swaps in a model of the same degrees of freedom (tracker.py)
        self._model = model
        names = model.dof_names
        self._root = (
            np.array([names.index(n) for n in ("x", "y", "z")])
            if all(n in names for n in ("x", "y", "z"))
            else None
        )
        self._ankles = (
            [model.keypoints[n] for n in ANKLES]
            if all(n in model.keypoints for n in ANKLES)
            else None
        )

    # -- what the prior remembers of the estimates -------------------------------------
    def reset(self, state: np.ndarray | None = None) -> None:
        """Forget the estimates seen; ``state`` (if given) is the first (filter.initialise)."""
        self.last: np.ndarray | None = None
        self.last_step = np.zeros(self.model.dim)
        # mean square innovation; starts where adapt_gain * RMS is the configured sigma
        gain = self.config.adapt_gain
        self.mean_square = (self.sigma / gain) ** 2 if gain > 0 else np.zeros(self.model.dim)
        self.stance: int | None = None  # index into ANKLES of the planted foot
        self._feet: np.ndarray | None = None  # (2, 3) ankles of the last estimate
        if state is not None:
            self.observe(state)

    def observe(self, state: np.ndarray) -> None:
        """Take the frame's published estimate (D,): adapt the noise and pick the stance foot."""
        c = self.config
        state = np.asarray(state, dtype=float)
        if self.last is not None:
            step = self.step_of(state, self.last)
            if c.adapt_gain > 0:
                e = step - c.velocity * self.last_step
                a = 1.0 / c.adapt_frames
                self.mean_square = (1.0 - a) * self.mean_square + a * e * e
            self.last_step = step
        self.last = state.copy()
        if c.stance_share > 0 and self._ankles is not None and self._root is not None:
            feet = self.feet(state[None], 0)[0], self.feet(state[None], 1)[0]
            low = int(np.argmin([f[2] for f in feet]))
            moved = np.linalg.norm(feet[low] - self._feet[low]) if self._feet is not None else 0.0
            self.stance = low if moved <= c.stance_speed else None
            self._feet = np.array(feet)

    def feet(self, states: np.ndarray, which: int) -> np.ndarray:
        """World position (N, 3) of ankle ``which`` (index into ANKLES) of each state."""
        assert self._ankles is not None
        joint, local = self._ankles[which]
        rot, pos = self.model.forward(states)
        return pos[:, joint] + rot[:, joint] @ local

    # -- the noise -------------------------------------------------------------------------
    @property
    def adapted_sigma(self) -> np.ndarray:
        """Per-DOF sigma of one step before the recovery scale (configured, if not adapting)."""
        c = self.config
        if c.adapt_gain <= 0:
            return self.sigma
        return np.clip(
            c.adapt_gain * np.sqrt(self.mean_square),
            c.adapt_floor * self.sigma,
            c.adapt_ceiling * self.sigma,
        )

    @property
    def noise_sigma(self) -> np.ndarray:
        """Per-DOF noise of one step: the (adapted) sigma times the current scale."""
        sig = self.adapted_sigma
        return sig * self.scale if self.scale != 1.0 else sig

    def step_of(self, states: np.ndarray, previous: np.ndarray) -> np.ndarray:
        d = states - previous
        if self.model.wraps.any():
            d[..., self.model.wraps] = wrap_angle(d[..., self.model.wraps])
        return d

    def propagate(
        self, states: np.ndarray, previous: np.ndarray, rng: np.random.Generator
    ) -> np.ndarray:
        """One frame's step of every particle: drift, diffusion, joint limits, stance foot."""
        drift = (
            self.config.velocity * self.step_of(states, previous) if self.config.velocity else 0.0
        )
        noise = rng.standard_normal(states.shape) * self.noise_sigma
        return self.plant(states, self.model.clip(states + drift + noise), rng)

    def perturb(self, states: np.ndarray, scale: float, rng: np.random.Generator) -> np.ndarray:
        """An annealing layer's diffusion: the noise times ``scale``, limits, stance foot."""
        noise = rng.standard_normal(states.shape) * self.noise_sigma * scale
        return self.plant(states, self.model.clip(states + noise), rng)

    def plant(self, before: np.ndarray, after: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """Shift the roots of a ``stance_share`` of ``after``: stance ankles stay as in ``before``.

        Draws nothing while no foot is planted (the random stream stays the prior's).
        """
        share = self.config.stance_share
        if self.stance is None or share <= 0 or self._root is None:
            return after
        pick = (
            np.flatnonzero(rng.random(len(after)) < share) if share < 1 else np.arange(len(after))
        )
        if len(pick):
            shift = self.feet(before[pick], self.stance) - self.feet(after[pick], self.stance)
            after[pick[:, None], self._root[None]] += shift
        return after
