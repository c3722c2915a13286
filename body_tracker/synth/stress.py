# SPDX-License-Identifier: BSD-3-Clause
"""The stress suite: scenes the tracker was not tuned for, each one ``body-tracker synth`` option.

A :class:`Stress` changes one aspect of a sequence per field and leaves the rest as
the seed draws it:

- ``light_step`` (FRAME, GAIN): from FRAME on, the whole image is GAIN times as bright
  (auto exposure after a cloud or a lamp); the background images keep the old exposure.
- ``light_ramp`` (START, END, GAIN): the gain goes linearly from 1 at frame START to GAIN
  at frame END and stays there (auto exposure settling slowly).
- ``colour_drift`` AMOUNT: the white balance drifts linearly over the sequence, red
  gain 1 -> 1 + AMOUNT, blue 1 -> 1 - AMOUNT (negative: towards blue).
- ``occluder`` CAMERA: a floor-to-ceiling pole between that camera and the walk, drawn in
  that camera's frames only and in none of the background images (furniture moved in
  after the backgrounds were taken, out of the other cameras' sight).
- ``same_colour`` {"legs", "arms"}: one plain fabric over thigh, knee and calf (no side
  seams, no cuff) / long sleeves of the shirt's colour over shoulder, upper arm, elbow
  and forearm.
- ``stature`` metres, ``build`` "slim" | "heavy" (girths well outside the drawn
  0.92-1.12), ``elliptical_torso`` (trunk depth half its width, 0.7 by default, at the
  same cross-section area): the rendered body, whose joints stay the ground truth.
- ``room`` 2: other wall and floor textures (brick, wallpaper, carpet or a chequered
  floor), colours and lighting (lower, harder key light of another colour).

Light changes are applied where the sensor sees the image, before its noise.  Every
random draw an option needs comes from a stream of its own,
``SeedSequence(seed, spawn_key=(2, k))``, never from the plan's or the sensor's: the
default sequence stays byte-identical, an option that only restyles (same colour,
room 2, occluder, light) keeps the person, path and cameras of the plain sequence, and
options combine without changing one another's draws.  The shape options change the
body, so path and cameras are re-drawn to fit it.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..errors import InputError

STATURE_RANGE = (1.40, 2.10)  # metres accepted by ``stature``
BUILDS = ("slim", "heavy")
LIMB_GROUPS = ("legs", "arms")
ROOMS = (1, 2)
GAIN_RANGE = (0.05, 4.0)
_STREAMS = {"same_colour": 0, "room": 1, "occluder": 2}


@dataclass(frozen=True)
class Stress:
    """Stress options of one sequence; the default instance changes nothing."""

    light_step: tuple | None = None  # (frame, gain)
    light_ramp: tuple | None = None  # (start frame, end frame, gain)
    colour_drift: float = 0.0
    occluder: str | None = None  # camera name
    same_colour: frozenset = field(default_factory=frozenset)  # subset of LIMB_GROUPS
    stature: float | None = None
    build: str | None = None  # one of BUILDS
    elliptical_torso: bool = False
    room: int = 1

    @property
    def lighting(self) -> bool:
        """Whether the exposure changes during the sequence."""
        return (
            self.light_step is not None or self.light_ramp is not None or self.colour_drift != 0.0
        )

    def rng(self, seed: int, option: str) -> np.random.Generator:
        """The random stream of one option (see the module docstring)."""
        return np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(2, _STREAMS[option])))

    def exposure(self, frame: int, frames: int) -> np.ndarray:
        """Per-channel (RGB) gain of frame ``frame`` of ``frames``."""
        gain = 1.0
        if self.light_step is not None and frame >= self.light_step[0]:
            gain *= self.light_step[1]
        if self.light_ramp is not None:
            start, end, target = self.light_ramp
            gain *= 1.0 + (target - 1.0) * float(
                np.clip((frame - start) / (end - start), 0.0, 1.0)
            )
        t = frame / max(frames - 1, 1)
        drift = np.array([1.0 + self.colour_drift * t, 1.0, 1.0 - self.colour_drift * t])
        return (gain * drift).astype(np.float32)

    def check(self, frames: int, cameras) -> None:
        """Raise InputError naming the option if it does not fit ``frames`` frames."""
        if self.light_step is not None:
            frame, gain = self.light_step
            if not 0 <= frame < frames:
                raise InputError(
                    f"--light-step: frame {frame} is not in the sequence's frames 0-{frames - 1}"
                )
            _check_gain("--light-step", gain)
        if self.light_ramp is not None:
            start, end, gain = self.light_ramp
            if not 0 <= start < end:
                raise InputError(f"--light-ramp: expected 0 <= START < END, not {start}:{end}")
            if start >= frames:
                raise InputError(
                    f"--light-ramp: START {start} is not in the sequence's frames 0-{frames - 1}"
                )
            _check_gain("--light-ramp", gain)
        if not -0.5 <= self.colour_drift <= 0.5:
            raise InputError(f"--colour-drift: {self.colour_drift} is outside -0.5..0.5")
        if self.occluder is not None and self.occluder not in list(cameras):
            raise InputError(
                f"--occluder: no camera {self.occluder!r} (the cameras are {', '.join(cameras)})"
            )
        unknown = set(self.same_colour) - set(LIMB_GROUPS)
        if unknown:
            raise InputError(
                f"--same-colour: expected a subset of {','.join(LIMB_GROUPS)}, not "
                f"{','.join(sorted(unknown))}"
            )
        if self.stature is not None and not STATURE_RANGE[0] <= self.stature <= STATURE_RANGE[1]:
            raise InputError(
                f"--stature: {self.stature} m is outside {STATURE_RANGE[0]}-{STATURE_RANGE[1]} m"
            )
        if self.build is not None and self.build not in BUILDS:
            raise InputError(f"--build: expected one of {', '.join(BUILDS)}, not {self.build!r}")
        if self.room not in ROOMS:
            raise InputError(
                f"--room: expected one of {', '.join(map(str, ROOMS))}, not {self.room}"
            )

    def describe(self) -> str:
        """The options as ``body-tracker synth`` arguments ('' for the default)."""
        out = []
        if self.light_step is not None:
            out.append(f"--light-step {self.light_step[0]}:{self.light_step[1]:g}")
        if self.light_ramp is not None:
            out.append("--light-ramp {}:{}:{:g}".format(*self.light_ramp))
        if self.colour_drift:
            out.append(f"--colour-drift {self.colour_drift:g}")
        if self.occluder is not None:
            out.append(f"--occluder {self.occluder}")
        if self.same_colour:
            out.append(
                "--same-colour " + ",".join(g for g in LIMB_GROUPS if g in self.same_colour)
            )
        if self.stature is not None:
            out.append(f"--stature {self.stature:g}")
        if self.build is not None:
            out.append(f"--build {self.build}")
        if self.elliptical_torso:
            out.append("--elliptical-torso")
        if self.room != 1:
            out.append(f"--room {self.room}")
        return " ".join(out)


NO_STRESS = Stress()


def _check_gain(option: str, gain: float) -> None:
    if not GAIN_RANGE[0] <= gain <= GAIN_RANGE[1]:
        raise InputError(f"{option}: gain {gain:g} is outside {GAIN_RANGE[0]:g}-{GAIN_RANGE[1]:g}")


def _number(option: str, text: str, kind=float):
    try:
        value = kind(text)
    except ValueError:
        raise InputError(
            f"{option}: {text!r} is not {'an integer' if kind is int else 'a number'}"
        ) from None
    if kind is float and not np.isfinite(value):
        raise InputError(f"{option}: {text!r} is not a finite number")
    return value


def _fields(option: str, text: str, form: str, kinds) -> tuple:
    parts = text.split(":")
    if len(parts) != len(kinds):
        raise InputError(f"{option}: expected {form}, not {text!r}")
    return tuple(_number(option, p, k) for p, k in zip(parts, kinds))


def parse_stress(
    light_step: str | None = None,
    light_ramp: str | None = None,
    colour_drift: str | None = None,
    occluder: str | None = None,
    same_colour: str | None = None,
    stature: str | None = None,
    build: str | None = None,
    elliptical_torso: bool = False,
    room: str | None = None,
) -> Stress:
    """A :class:`Stress` from the command line's texts; InputError names a malformed option.

    Whether the values fit the sequence (frame numbers, camera names) is
    :meth:`Stress.check`'s business.
    """
    groups: frozenset[str] = frozenset()
    if same_colour is not None:
        items = [t.strip() for t in same_colour.split(",") if t.strip()]
        if not items:
            raise InputError(
                f"--same-colour: expected a comma-separated subset of {','.join(LIMB_GROUPS)}"
            )
        groups = frozenset(items)
    return Stress(
        light_step=None
        if light_step is None
        else _fields("--light-step", light_step, "FRAME:GAIN", (int, float)),
        light_ramp=None
        if light_ramp is None
        else _fields("--light-ramp", light_ramp, "START:END:GAIN", (int, int, float)),
        colour_drift=0.0 if colour_drift is None else _number("--colour-drift", colour_drift),
        occluder=occluder,
        same_colour=groups,
        stature=None if stature is None else _number("--stature", stature),
        build=build,
        elliptical_torso=elliptical_torso,
        room=1 if room is None else _number("--room", room, int),
    )
