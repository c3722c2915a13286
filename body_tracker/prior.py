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

- Adaptive noise (``adapt_gain`` > 0; by default on for the full model only, see
  settings.default_adapt_gain).  Each degree of freedom's sigma follows the estimate's
  recent speed: v = |phi_t - phi_t-W| / W over the last W = ``adapt_frames``
  estimates, sigma_t = clip(adapt_gain * v, adapt_floor * sigma, adapt_ceiling *
  sigma) with sigma the configured one (until W estimates are seen, sigma itself).  A
  joint that keeps still gets narrower noise (down to the floor), one that moves fast
  wider (up to the ceiling), so the same particles search where the motion is.  The
  default ceiling 1 only narrows: widening measured worse on the capture.  The speed
  is the net travel over W frames, not the RMS of single steps: the estimate jitters
  from frame to frame by about half the diffusion's sigma whether the joint moves or
  not, so a per-step RMS feeds the noise back into itself (measured on the capture:
  every sigma at its ceiling within 15 frames), while the jitter's share of a W-frame
  travel is about 1/W of it.  The floor keeps a still joint that starts moving
  reachable; the ceiling bounds the noise.
- A planted stance foot (``stance_share`` > 0, models with both ankles and a root
  position).  A foot on the floor does not move: the stance foot is the lower ankle of
  the last estimate, planted only while the other ankle is at least ``stance_margin``
  higher (not in double support, where either foot may be taking the weight: planting
  the foot that is about to lift keeps it the lower one, and so planted, for good) and
  unless it moved more than ``stance_speed`` between the last two estimates (a foot
  sliding on a treadmill, a shuffle).  For a random
  ``stance_share`` of the particles, after each diffusion (every annealing layer's
  too), the stance ankle is put back where it is held: each particle's own ankle
  before the step (``stance_anchor: particle``) or the estimate's ankle when that foot
  became the stance foot (``landing``).  With ``stance_method: leg`` the stance leg's
  hip flexion, abduction and knee flexion are solved for it (:meth:`solve_leg`) and
  the root is shifted by what the leg cannot reach; with ``root`` the whole body is
  shifted.  Shifting the root alone turns the leg's angular noise into the body's
  (0.08 rad at the hip moves a 0.9 m leg's far end by 7 cm, three times the root's
  position sigma), so every planted particle's upper body diffuses far more than the
  free ones'.  The free particles keep a wrong stance foot or a step possible.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .body import BodyModel, wrap_angle
from .errors import InputError
from .settings import check_config, default, default_adapt_gain, default_velocity

ANKLES = ("right_ankle", "left_ankle")
IK_STEP = 1e-4  # radians: the finite difference of the leg's Jacobian
IK_DAMPING = 1e-3  # square metres per square radian: keeps a straight knee's step bounded
IK_MAX_STEP = 0.2  # radians per Gauss-Newton iteration and joint


@dataclass
class PriorConfig:
    """The prior's settings; defaults and ranges in :mod:`body_tracker.settings`."""

    position_sigma: float = default("position_sigma")  # metres per frame, world position
    angle_sigma: float = default("angle_sigma")  # radians per frame, joint angles
    # radians per frame, world rotation and the full model's spine
    root_angle_sigma: float = default("root_angle_sigma")
    neck_sigma: float = default("neck_sigma")  # radians per frame, the neck's joints
    velocity: float = default(
        "velocity"
    )  # 0: pure diffusion (the thesis); 1: full constant velocity; negative: by model
    adapt_gain: float = default("adapt_gain")  # sigma per speed of the estimate (per frame)
    adapt_frames: int = default("adapt_frames")  # frames the speed is measured over
    adapt_floor: float = default("adapt_floor")  # least sigma, times the configured sigma
    adapt_ceiling: float = default("adapt_ceiling")  # largest sigma, times the configured
    stance_share: float = default("stance_share")  # particles whose stance foot is planted
    stance_speed: float = default("stance_speed")  # metres per frame a planted foot moves at most
    stance_margin: float = default("stance_margin")  # metres the other ankle is higher at least
    stance_anchor: str = default("stance_anchor")  # where the foot is held: particle, landing
    stance_method: str = default("stance_method")  # how: leg (its angles) or root (shifted)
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
            if name in ("yaw", "pitch", "roll") or name.startswith("spine_"):
                sig[i] = c.root_angle_sigma
            elif name.startswith("neck_"):
                sig[i] = c.neck_sigma
        for name, value in c.sigmas.items():
            if name not in model.dof_names:
                raise ValueError(f"prior sigma for unknown DOF {name!r}")
            sig[model.dof_index(name)] = float(value)
        self.sigma = sig
        self.scale = 1.0  # widens the noise for a while after a loss (recovery.py)
        # negative: the model's (settings.default_adapt_gain)
        self.adapt_gain = c.adapt_gain if c.adapt_gain >= 0 else default_adapt_gain(model.name)
        # negative: the model's (settings.default_velocity)
        self.velocity = c.velocity if c.velocity >= 0 else default_velocity(model.name)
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
        self._leg_dofs = [
            np.array(
                [
                    names.index(f"{side}_{j}")
                    for j in ("hip_flexion", "hip_abduction", "knee_flexion")
                    if f"{side}_{j}" in names
                ]
            )
            for side in ("right", "left")
        ]

    # -- what the prior remembers of the estimates -------------------------------------
    def reset(self, state: np.ndarray | None = None) -> None:
        """Forget the estimates seen; ``state`` (if given) is the first (filter.initialise)."""
        self.last: np.ndarray | None = None
        self.history: list[np.ndarray] = []  # the last adapt_frames + 1 estimates
        self.speed: np.ndarray | None = None  # (D,) per frame, once the history is full
        self.stance: int | None = None  # index into ANKLES of the planted foot
        self._feet: np.ndarray | None = None  # (2, 3) ankles of the last estimate
        self.anchor: np.ndarray | None = None  # (3,) the stance ankle where it landed
        if state is not None:
            self.observe(state)

    def observe(self, state: np.ndarray) -> None:
        """Take the frame's published estimate (D,): adapt the noise and pick the stance foot."""
        c = self.config
        state = np.asarray(state, dtype=float)
        self.last = state.copy()
        if self.adapt_gain > 0:
            self.history = [*self.history[-c.adapt_frames :], self.last]
            if len(self.history) > c.adapt_frames:
                travel = self.step_of(self.history[-1], self.history[0])
                self.speed = np.abs(travel) / c.adapt_frames
        if c.stance_share > 0 and self._ankles is not None and self._root is not None:
            feet = self.feet(state[None], 0)[0], self.feet(state[None], 1)[0]
            low = int(np.argmin([f[2] for f in feet]))
            moved = np.linalg.norm(feet[low] - self._feet[low]) if self._feet is not None else 0.0
            clear = feet[1 - low][2] - feet[low][2] >= c.stance_margin
            stance = low if clear and moved <= c.stance_speed else None
            if stance is None or stance != self.stance:
                self.anchor = None if stance is None else feet[stance].copy()
            self.stance = stance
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
        if self.adapt_gain <= 0 or self.speed is None:
            return self.sigma
        return np.clip(
            self.adapt_gain * self.speed,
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
        drift = self.velocity * self.step_of(states, previous) if self.velocity else 0.0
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
            held = (
                self.anchor[None]
                if self.config.stance_anchor == "landing" and self.anchor is not None
                else self.feet(before[pick], self.stance)
            )
            moved = after[pick]
            if self.config.stance_method == "leg":
                moved = self.solve_leg(moved, held, self.stance)
            # the root takes what the leg cannot reach (all of it with the root method)
            moved[:, self._root] += held - self.feet(moved, self.stance)
            after[pick] = moved
        return after

    def solve_leg(
        self, states: np.ndarray, target: np.ndarray, which: int, iterations: int = 4
    ) -> np.ndarray:
        """``states`` with leg ``which``'s hip and knee angles set to put its ankle at ``target``.

        Damped Gauss-Newton over the particles at once on the hip's flexion (and
        abduction, where the model has it) and the knee's flexion, kept within their
        limits (the hip's rotation and the rest of the body stay as they are); a target out
        of the leg's reach is approached as closely as the limits let.
        """
        dofs = self._leg_dofs[which]
        x = np.array(states, dtype=float, copy=True)
        lo, hi = self.model.low[dofs], self.model.high[dofs]
        eye = IK_DAMPING * np.eye(len(dofs))
        best, best_miss = x.copy(), np.full(len(x), np.inf)
        for k in range(iterations + 1):
            foot = self.feet(x, which)
            miss = np.linalg.norm(target - foot, axis=-1)
            better = miss < best_miss  # keep each particle's closest iterate
            best[better], best_miss[better] = x[better], miss[better]
            if k == iterations:
                break
            jac = np.empty((len(x), 3, len(dofs)))
            for a, d in enumerate(dofs):
                moved = x.copy()
                moved[:, d] += IK_STEP
                jac[:, :, a] = (self.feet(moved, which) - foot) / IK_STEP
            jt = jac.transpose(0, 2, 1)
            dq = np.linalg.solve(jt @ jac + eye, jt @ (target - foot)[..., None])[..., 0]
            dq = np.clip(dq, -IK_MAX_STEP, IK_MAX_STEP)  # a linearisation holds that far
            x[:, dofs] = np.clip(x[:, dofs] + dq, lo, hi)
        return best
