# SPDX-License-Identifier: BSD-3-Clause
"""The temporal prior p(phi_t | phi_t-1) (thesis §1.4, §1.5 step 2).

The thesis's prior is Gaussian diffusion with separate variances for the angular and
the positional parameters (§4.1, footnote 1).  Optionally each particle also keeps
moving with a fraction ``velocity`` of its own last step (a damped constant-velocity
model: the particle's state one frame ago travels with it through resampling), which
helps a walking person whose root moves steadily.  Joint limits are enforced by
reflection (body.BodyModel.clip).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .body import BodyModel, wrap_angle
from .errors import InputError
from .settings import check_config, default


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
        self.model = model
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

    @property
    def noise_sigma(self) -> np.ndarray:
        """Per-DOF noise of one step: sigma times the current scale."""
        return self.sigma * self.scale if self.scale != 1.0 else self.sigma

    def step_of(self, states: np.ndarray, previous: np.ndarray) -> np.ndarray:
        d = states - previous
        if self.model.wraps.any():
            d[..., self.model.wraps] = wrap_angle(d[..., self.model.wraps])
        return d

    def propagate(
        self, states: np.ndarray, previous: np.ndarray, rng: np.random.Generator
    ) -> np.ndarray:
        drift = (
            self.config.velocity * self.step_of(states, previous) if self.config.velocity else 0.0
        )
        noise = rng.standard_normal(states.shape) * self.noise_sigma
        return self.model.clip(states + drift + noise)
