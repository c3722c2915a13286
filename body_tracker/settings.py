# SPDX-License-Identifier: BSD-3-Clause
"""Every tracker setting, declared once.

Each :class:`Setting` holds a setting's name, type, default, range or choices,
description, ``body-tracker track`` flag and tracker node parameter.  Everything else
is made from this table:

- :class:`~body_tracker.tracker.TrackerConfig` and its sub-configs
  (:class:`~body_tracker.prior.PriorConfig`, :class:`~body_tracker.recovery.RecoveryConfig`)
  take their defaults from it (:func:`default`) and are built by
  :func:`body_tracker.tracker.config_from`;
- ``body-tracker track``'s options (:func:`body_tracker.cli.add_tracker_options`);
- the tracker node's parameter declarations (:mod:`body_tracker.nodes.tracker`);
- validation (:meth:`Setting.check`: one line naming the setting);
- ``config/tracker.yaml`` and the README's parameter table, written by
  ``python -m body_tracker.settings --yaml`` / ``--markdown`` and compared with the
  committed files by ``test/test_settings.py``.

The settings of group ``tracker`` are the filter's: each is a ``track`` option, a node
parameter and a ``config/tracker.yaml`` entry.  Those of group ``node`` are the node's
own (its inputs, outputs, queues and time handling; the offline command gets the same
from its job options such as ``--init`` and ``--out``), so they have no flag; ``reason``
says why.  The calibration's parameters (``cameras``, ``world_frame``, ``<camera>.*``)
come from the calibration file (formats.md §2) and are not settings.

Not settings (code-only, with the reason): the sample densities
(:class:`~body_tracker.projection.Sampling`: part of the measurements' definitions) and
per-degree-of-freedom prior sigmas (``PriorConfig.sigmas``: named by a model's degrees of
freedom, so they have no model-independent default).
"""

from __future__ import annotations

import argparse
from collections.abc import Mapping
from dataclasses import dataclass
import math
import os
import sys
from typing import Any

import numpy as np

from .body import JOINT_LIMITS, MODEL_NAMES
from .errors import InputError
from .likelihood import DEFAULT_LAMBDAS
from .resampling import SCHEMES
from .topics import SYNCHRONIZED

# Choices and defaults that the image modules define, written out so that the schema (and the
# filter, the prior and the nodes' parameter checks with it) loads no image code;
# test/test_settings.py holds each to its module's own.
MEASUREMENTS = ("edge", "ridge", "background", "template", "coverage")  # measurements.py
THESIS_MEASUREMENTS = MEASUREMENTS[:4]  # measurements.py: the thesis's four
EXPOSURES = ("gain", "thesis")  # measurements.py
SHAPES = ("stature", "fit")  # shape.py
FOREGROUND_THRESHOLD = 0.08  # background.py


GROUPS = ("tracker", "node")
BOOL_STYLES = ("flag", "negated", "onoff")
ESTIMATES = ("mean", "best")
SEED_MAX = 2**31 - 1


@dataclass(frozen=True)
class Setting:
    """One setting: what it is, where it lives and how it is spelled everywhere."""

    name: str  # the node parameter and the config file key
    kind: type  # bool, int, float, str or list (of str or float, see ``item``)
    default: Any
    description: str
    target: str = (
        ""  # attribute of TrackerConfig, "prior.x" / "recovery.x" / "lambdas.x"; "": node only
    )
    low: float | None = None
    high: float | None = None
    open_low: bool = False  # the range excludes ``low``
    open_high: bool = False  # the range excludes ``high``
    choices: tuple = ()  # allowed values (of each item for a list)
    item: type = str  # a list's item type
    group: str = "tracker"
    cli: str | None = ""  # "": derived from the name; None: no flag (then ``reason`` says why)
    cli_aliases: tuple = ()
    bool_style: str = (
        "flag"  # bools on the command line: --x (flag), --no-x (negated), --x on|off (onoff)
    )
    reason: str = ""  # why the setting is node-only

    @property
    def flag(self) -> str | None:
        """The ``body-tracker track`` option, or None for a node-only setting."""
        if self.cli is None:
            return None
        if self.cli:
            return self.cli
        base = "--" + self.name.replace("_", "-")
        return "--no-" + base[2:] if self.kind is bool and self.bool_style == "negated" else base

    def range_text(self) -> str:
        """The range as an interval, e.g. ``(0, 1]``."""
        lo = "-inf" if self.low is None else _number(self.low)
        hi = "inf" if self.high is None else _number(self.high)
        return (
            f"{'(' if self.open_low or self.low is None else '['}{lo}, "
            f"{hi}{')' if self.open_high else ']'}"
        )

    @property
    def has_range(self) -> bool:
        return self.low is not None or self.high is not None

    def closed_finite_range(self) -> tuple[float, float] | None:
        """(low, high) when a ROS descriptor can state the range exactly, else None."""
        if self.low is None or self.high is None or self.open_low or self.open_high:
            return None
        if not (math.isfinite(self.low) and math.isfinite(self.high)):
            return None
        return self.low, self.high

    def check(self, value: Any, where: str | None = None) -> Any:
        """Return ``value`` if this setting accepts it, else raise InputError naming ``where``."""
        where = where or self.name
        if self.kind is list:
            if not isinstance(value, (list, tuple)):
                raise InputError(f"{where}: must be a list, not {value!r}")
            items = [self._check_scalar(self.item, v, where) for v in value]
            if self.choices:
                bad = [v for v in items if v not in self.choices]
                if bad:
                    raise InputError(
                        f"{where}: unknown {', '.join(map(str, bad))} "
                        f"(expected {', '.join(self.choices)})"
                    )
                if len(set(items)) != len(items):
                    raise InputError(f"{where}: each item may be named once")
            return tuple(items)
        value = self._check_scalar(self.kind, value, where)
        if self.choices and value not in self.choices:
            raise InputError(
                f"{where}: {value!r} is not one of {', '.join(map(str, self.choices))}"
            )
        return value

    def _check_scalar(self, kind: type, value: Any, where: str) -> Any:
        if kind is bool:
            if not isinstance(value, bool):
                raise InputError(f"{where}: must be true or false, not {value!r}")
            return value
        if kind is int:
            if isinstance(value, np.integer):
                value = int(value)
            if isinstance(value, bool) or not isinstance(value, int):
                raise InputError(f"{where}: must be an integer, not {value!r}")
        elif kind is float:
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise InputError(f"{where}: must be a number, not {value!r}")
            value = float(value)
            if math.isnan(value):
                raise InputError(f"{where}: must be a number, not NaN")
        elif kind is str:
            if not isinstance(value, str):
                raise InputError(f"{where}: must be a string, not {value!r}")
            return value
        if self.has_range and not self._in_range(value):
            raise InputError(f"{where}: must lie in {self.range_text()}, not {_number(value)}")
        return value

    def _in_range(self, v: float) -> bool:
        if self.low is not None and (v < self.low or (self.open_low and v == self.low)):
            return False
        return not (
            self.high is not None and (v > self.high or (self.open_high and v == self.high))
        )

    def parse(self, text: str) -> Any:
        """A command-line value of this setting (argparse's ``type``), checked."""
        try:
            if self.kind is list:
                items = [t.strip() for t in text.split(",") if t.strip()]
                if not items:
                    raise argparse.ArgumentTypeError("expected a comma-separated list")
                value: Any = [self.item(t) for t in items]
            elif self.kind is int:
                value = int(text)
            elif self.kind is float:
                value = float(text)
            else:
                value = text
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"{text!r} is not {_A[self.kind if self.kind is not list else self.item]}"
            ) from None
        try:
            return self.check(value, self.flag)
        except InputError as e:
            # argparse prefixes "argument --flag:"; drop our own copy of the name
            raise argparse.ArgumentTypeError(str(e).split(": ", 1)[1]) from None


_A = {int: "an integer", float: "a number", str: "a string", bool: "a boolean"}


def _number(v: float) -> str:
    if isinstance(v, float) and math.isinf(v):
        return "inf" if v > 0 else "-inf"
    return f"{v:g}" if isinstance(v, float) else str(v)


def default_measurements(model: str) -> tuple[str, ...]:
    """The measurements used when none are named.

    walking and full: the thesis's four and coverage (the two-sided silhouette holds the
    arms and survives a light drop behind a pole on the synthetic stress suite,
    docs/experiments/coverage.md, *Coverage for the walking model*; on the real capture,
    with the full model's islands and the backward pass, it keeps stacked legs and an arm
    inside the torso from costing nothing, docs/experiments/coverage.md, *Coverage for the
    full model*); the others edge and background (coverage would nearly
    double their cost per particle for little gain).
    """
    if model in ("walking", "full"):
        return tuple(THESIS_MEASUREMENTS) + ("coverage",)
    return ("edge", "background")


# The final weights' power by body model where ``temper`` is 0: the full model (arms that
# reach and wave, poses the temporal prior knows little of) keeps more particles in play;
# the walking models are better with plain weighting (docs/experiments/capture.md,
# *Tempered weights*).
TEMPER = {"full": 0.3}

# The particles by body model where ``particles`` is 0: the full model's 26 degrees of
# freedom (a person balancing, reaching, waving) lose a limb for good on fewer runs with
# twice the walking models' count, at twice the time per frame (docs/experiments/capture.md,
# *Eighteen seeds, and the full model's particles*);
# the walking models keep the count the synthetic suite was measured with.
PARTICLES = {"full": 2000}
DEFAULT_PARTICLES = 1000


def node_threads() -> int:
    """What ``threads`` 0 means in the tracker node: a core fewer than the machine has.

    The node shares the cores with the synchronizer and the camera drivers or a replay;
    starved, the synchronizer's best-effort image subscriptions lose images, and with
    them whole sets (docs/experiments/ros-graph.md, *Image subscriptions and buffers*).
    """
    return max(1, (os.cpu_count() or 1) - 1)


def default_particles(model: str) -> int:
    """The number of particles when none is set."""
    return PARTICLES.get(model, DEFAULT_PARTICLES)


def default_temper(model: str) -> float:
    """The likelihood's power in the final weights when none is set."""
    return TEMPER.get(model, 1.0)


# The prior's adaptive noise gain by body model where ``adapt_gain`` is negative: the full
# model (a person balancing and moving the arms, 60 frames/s) is better with the noise of
# still joints narrowed (docs/experiments/capture.md, *Adaptive noise and feet*); the
# walking models keep the configured sigmas, with which the synthetic suite was measured.
ADAPT_GAIN = {"full": 2.0}


def default_adapt_gain(model: str) -> float:
    """The prior's adaptive noise gain when none is set (0: off)."""
    return ADAPT_GAIN.get(model, 0.0)


# The prior's damped constant velocity by body model where ``velocity`` is negative: a
# particle's own last step, carried on, follows a person who walks steadily, but
# overshoots one who balances and sways (the full model on the capture is better and
# steadier from run to run with a quarter of it; docs/experiments/prior.md, *A quarter of
# the velocity for the full model*); the walking models keep the half with which the
# synthetic suite was measured.
VELOCITY = {"full": 0.25}
DEFAULT_VELOCITY = 0.5


def default_velocity(model: str) -> float:
    """The prior's velocity when none is set."""
    return VELOCITY.get(model, DEFAULT_VELOCITY)


# The limb search by body model where ``limb_search`` is auto: the full model's arms reach
# and wave (the capture: an arm raised while the estimate's hangs, a forearm pointing the
# wrong way), and are searched again (docs/experiments/limb-search.md, *The limb search*);
# the walking models' arms swing about their initial pose (the arm posture prior), and the
# synthetic suite was measured without it.
LIMB_SEARCH = {"full": "arms"}


# The islands where ``islands`` is 0, by body model, for a run tracked both ways (`track`
# with its backward pass, smoothing.two_way): the full model's likelihood has near-equal
# modes on real footage (the capture's runs of different seeds take different paths, and
# the mean of two runs beats either).  Islands of its particles, each pass's estimate
# their mean, make the two passes combine better at the same particles and time, while
# each pass on its own tracks worse (an island holds fewer particles): the forward pass
# alone, which is what the node publishes and ``track --backward off`` writes, keeps one
# filter (docs/experiments/islands.md, *Three islands where both passes run*).  The
# walking models keep one filter, with which the synthetic suite was measured.
ISLANDS_BOTH_WAYS = {"full": 3}


# ``track --runs`` where it is 0, by body model: independent runs, each with a seed of its
# own, their joints averaged (smoothing.ensemble_mean).  The full model's runs take
# different paths through its near-equal modes on real footage, and their mean beats
# either (docs/experiments/runs.md, *Runs averaged*); the walking models run once, as the
# synthetic suite was measured.
RUNS = {"full": 2}


def default_runs(model: str) -> int:
    """The independent runs ``track`` averages where ``--runs`` is 0."""
    return RUNS.get(model, 1)


def default_islands(model: str, both_ways: bool = False) -> int:
    """The number of islands where ``islands`` is 0 (``both_ways``: with a backward pass)."""
    return ISLANDS_BOTH_WAYS.get(model, 1) if both_ways else 1


def default_limb_search(model: str) -> str:
    """The limb search's chains (recovery.LIMB_SEARCHES) where ``limb_search`` is auto."""
    return LIMB_SEARCH.get(model, "off")


_NODE = "the node's own input, output or timing (offline: the job's options)"

SETTINGS: tuple[Setting, ...] = (
    # -- the body model ---------------------------------------------------------------
    Setting(
        "model",
        str,
        "walking",
        "body model: walking (16 DOF, Table 1.1), lower_body, full (26 DOF, 28 with the "
        "spine), single_limb",
        "model",
        choices=MODEL_NAMES,
    ),
    Setting(
        "legs_only",
        bool,
        False,
        "lower_body without torso and head (pelvis, thighs, calves)",
        "legs_only",
    ),
    Setting(
        "spine",
        bool,
        True,
        "full model: a 2-DOF spine halfway up the torso (the chest bends over its lower "
        "half); off: the thesis's rigid torso",
        "spine",
        bool_style="onoff",
    ),
    Setting(
        "joint_limits",
        str,
        "anatomical",
        "anatomical: ranges a person obeys (a walking knee to 1.6 rad); thesis: the thesis's",
        "joint_limits",
        choices=JOINT_LIMITS,
    ),
    # -- the filter -------------------------------------------------------------------
    Setting(
        "particles",
        int,
        0,
        "number of particles (0: by model, full 2000, the others 1000)",
        "particles",
        low=0,
        high=1_000_000,
    ),
    Setting(
        "layers",
        int,
        3,
        "annealing layers per frame (1: plain CONDENSATION, as in the thesis)",
        "layers",
        low=1,
        high=20,
    ),
    Setting(
        "survival",
        float,
        0.5,
        "annealing: fraction of particles effectively kept per layer",
        "survival",
        low=0.0,
        high=1.0,
        open_low=True,
    ),
    Setting(
        "anneal_scale",
        float,
        0.5,
        "annealing: prior noise scale per layer",
        "anneal_scale",
        low=0.0,
        high=1.0,
        open_low=True,
    ),
    Setting("resampling", str, "systematic", "resampling scheme", "resampling", choices=SCHEMES),
    Setting(
        "ess_threshold",
        float,
        1.0,
        "resample when the effective sample size is below this fraction of "
        "the particles (1: always)",
        "ess_threshold",
        low=0.0,
        high=1.0,
    ),
    Setting(
        "estimate",
        str,
        "mean",
        "published state: weighted mean or best particle",
        "estimate",
        choices=ESTIMATES,
    ),
    Setting(
        "top_k",
        int,
        10,
        "particles in top_particles (and the estimate's top states)",
        "top_k",
        low=1,
        high=10_000,
    ),
    Setting("seed", int, 0, "random seed of the filter", "seed", low=0, high=SEED_MAX),
    Setting(
        "threads",
        int,
        0,
        "threads of the compiled loops and the map threads (0: one per core; in the tracker "
        "node one fewer, for the nodes that share the cores); numba's setting is per process",
        "threads",
        low=0,
        high=1024,
    ),
    # -- the temporal prior -------------------------------------------------------------
    Setting(
        "position_sigma",
        float,
        0.02,
        "prior: metres per frame, world position",
        "prior.position_sigma",
        low=0.0,
        high=10.0,
    ),
    Setting(
        "angle_sigma",
        float,
        0.08,
        "prior: radians per frame, joint angles",
        "prior.angle_sigma",
        low=0.0,
        high=3.2,
    ),
    Setting(
        "root_angle_sigma",
        float,
        0.03,
        "prior: radians per frame, world rotation (and the full model's spine)",
        "prior.root_angle_sigma",
        low=0.0,
        high=3.2,
    ),
    Setting(
        "neck_sigma",
        float,
        0.03,
        "prior: radians per frame, the neck's joints (the head rides the torso)",
        "prior.neck_sigma",
        low=0.0,
        high=3.2,
    ),
    Setting(
        "velocity",
        float,
        -1.0,
        "prior: damped constant velocity (0: pure diffusion, the thesis; 1: full "
        "constant velocity; negative: by model, "
        + ", ".join(f"{m} {v}" for m, v in VELOCITY.items())
        + f", the others {DEFAULT_VELOCITY})",
        "prior.velocity",
        low=-1.0,
        high=1.0,
    ),
    Setting(
        "adapt_gain",
        float,
        -1.0,
        "prior: adaptive noise, each DOF's sigma this many times the estimate's recent "
        "speed per frame (0: off, the configured sigmas; negative: by model, "
        + ", ".join(f"{m} {v}" for m, v in ADAPT_GAIN.items())
        + ", the others 0)",
        "prior.adapt_gain",
        low=-1.0,
        high=100.0,
    ),
    Setting(
        "adapt_frames",
        int,
        10,
        "prior: frames over which the adaptive noise measures the estimate's speed",
        "prior.adapt_frames",
        low=1,
        high=1000,
    ),
    Setting(
        "adapt_floor",
        float,
        0.5,
        "prior: adaptive noise at least this times the configured sigma",
        "prior.adapt_floor",
        low=0.0,
        high=1.0,
    ),
    Setting(
        "adapt_ceiling",
        float,
        1.0,
        "prior: adaptive noise at most this times the configured sigma",
        "prior.adapt_ceiling",
        low=1.0,
        high=100.0,
    ),
    Setting(
        "stance_share",
        float,
        0.0,
        "prior: share of the particles whose stance foot (the estimate's lower ankle) "
        "stays planted through the diffusion (0: off)",
        "prior.stance_share",
        low=0.0,
        high=1.0,
    ),
    Setting(
        "stance_speed",
        float,
        0.03,
        "prior: metres per frame the estimate's stance ankle may move and still be planted",
        "prior.stance_speed",
        low=0.0,
        high=math.inf,
    ),
    Setting(
        "stance_margin",
        float,
        0.05,
        "prior: metres the other ankle must be higher than the stance ankle for it to be "
        "planted (not in double support)",
        "prior.stance_margin",
        low=0.0,
        high=math.inf,
    ),
    Setting(
        "stance_anchor",
        str,
        "particle",
        "prior: where a planted foot is held: particle (each particle's ankle before the "
        "step) or landing (the estimate's ankle when it became the stance foot)",
        "prior.stance_anchor",
        choices=("particle", "landing"),
    ),
    Setting(
        "stance_method",
        str,
        "leg",
        "prior: how a planted foot is held: leg (the stance leg's hip and knee angles "
        "solved for it) or root (the whole body shifted)",
        "prior.stance_method",
        choices=("leg", "root"),
    ),
    # -- measurements and likelihoods ----------------------------------------------------
    Setting(
        "measurements",
        list,
        (),
        "subset of " + ", ".join(MEASUREMENTS) + " (empty: the thesis's four and "
        "coverage for walking and full, else edge and background; the node "
        "leaves out background and coverage while 'backgrounds' is empty)",
        "measurements",
        choices=MEASUREMENTS,
    ),
    *(
        Setting(
            f"lambda_{m}",
            float,
            DEFAULT_LAMBDAS[m],
            f"lambda of the {m} likelihood (§3.1.3)",
            f"lambdas.{m}",
            low=0.0,
            high=1.0,
            open_low=True,
            open_high=True,
        )
        for m in MEASUREMENTS
    ),
    Setting(
        "window",
        int,
        3,
        "frames of measurements behind each likelihood mapping",
        "window",
        low=1,
        high=1000,
    ),
    Setting(
        "refit_every",
        int,
        1,
        "frames between refits of each likelihood's mu and sigma",
        "refit_every",
        low=1,
        high=1000,
    ),
    Setting(
        "outlier_z",
        float,
        2.0,
        "robust likelihood: no limb costs more than this many sigmas (inf: the thesis's mapping)",
        "outlier_z",
        low=0.0,
        high=math.inf,
        open_low=True,
    ),
    Setting(
        "background_threshold",
        float,
        FOREGROUND_THRESHOLD,
        "background subtraction threshold (nu of §2.2.3) on intensities in [0, 1]",
        "background_threshold",
        low=0.0,
        high=1.0,
        open_low=True,
        open_high=True,
        cli_aliases=("--threshold",),
    ),
    Setting(
        "exposure",
        str,
        "gain",
        "gain: frames brought to the background's (or first frame's) exposure "
        "before measuring; thesis: measured as they are",
        "exposure",
        choices=EXPOSURES,
    ),
    Setting(
        "ghost",
        str,
        "auto",
        "a background estimated from the sequence (offline track): background: taken as "
        "it is (the thesis); person: its pixels that still show the person at the initial "
        "pose count as foreground until the estimate leaves them, and where it shows the "
        "person in the first frame's colours, foreground is told by colour (a person who "
        "stays in place: treadmill, balance); auto: person where the person stays in place "
        "and the initial pose is given or found on the still-pixel mode, else background "
        "(offline track, and the node with background_sets: its "
        "backgrounds are otherwise images of the empty scene)",
        "ghost",
        choices=("auto", "person", "background"),
    ),
    Setting(
        "static_weights",
        bool,
        False,
        "the thesis's static limb weights (Tables 3.2, 3.3); false: every limb alike",
        "static_weights",
    ),
    Setting(
        "view_weights",
        bool,
        True,
        "weigh each limb per camera by how well it is seen (§3.2.1); false: "
        "static limb weights only",
        "view_weights",
        bool_style="negated",
    ),
    Setting(
        "occlusion",
        bool,
        True,
        "test samples for self-occlusion; false: ignore it",
        "occlusion",
        bool_style="negated",
    ),
    Setting(
        "sample_spacing",
        float,
        1.0,
        "the measurements' samples this many times farther apart than their defined "
        "densities (1: as defined; 2: about a quarter of a large limb's interior samples and "
        "half its silhouette samples, for live cameras that need the speed)",
        "sample_spacing",
        low=1.0,
        high=4.0,
    ),
    # -- priors a person obeys --------------------------------------------------------------
    Setting(
        "ground_sigma",
        float,
        0.05,
        "metres: the lower ankle stays near its height over the floor: z = 0, or where the "
        "initial pose stands where its lower ankle is over 3 cm off that height (0 or inf: off)",
        "ground_sigma",
        low=0.0,
        high=math.inf,
    ),
    Setting(
        "arm_sigma",
        float,
        0.3,
        "radians: the arms swing in opposition about their initial pose "
        "(walking model; 0 or inf: off)",
        "arm_sigma",
        low=0.0,
        high=math.inf,
    ),
    Setting(
        "temper",
        float,
        0.0,
        "final weights: the likelihood to this power (1: plain weighting; 0: by "
        "model, " + ", ".join(f"{m} {v}" for m, v in TEMPER.items()) + ", the others 1)",
        "temper",
        low=0.0,
        high=1.0,
    ),
    Setting(
        "target_ess",
        float,
        0.0,
        "final weights tempered further to keep this fraction of the particles effective (0: off)",
        "target_ess",
        low=0.0,
        high=1.0,
    ),
    Setting(
        "islands",
        int,
        0,
        "particles in this many groups that never mix, each resampled and weighed as a "
        "filter of its own; the estimate is their mean (1: one filter; 0: 1, but tracked "
        "both ways (track's backward pass) "
        + ", ".join(f"the {m} model {v}" for m, v in ISLANDS_BOTH_WAYS.items())
        + ")",
        "islands",
        low=0,
        high=64,
    ),
    Setting(
        "shape",
        str,
        "stature",
        "limb radii: stature proportions, or fit to the first frame's silhouettes "
        "(needs backgrounds)",
        "shape",
        choices=SHAPES,
    ),
    Setting(
        "torso_scale",
        float,
        1.0,
        "the torso's radii (width and depth) times this over the stature proportions "
        "(1: the proportions; more for a person whose trunk is wider)",
        "torso_scale",
        low=0.5,
        high=2.0,
    ),
    # -- loss detection and recovery (recovery.py) ------------------------------------------
    Setting(
        "recovery",
        bool,
        True,
        "detect a lost person (body off the foreground in most views) and search "
        "again around the foreground",
        "recovery.enabled",
        bool_style="onoff",
    ),
    Setting(
        "loss_support",
        float,
        0.4,
        "a view has lost the body below this fraction of its recent median foreground support",
        "recovery.loss_support",
        low=0.0,
        high=1.0,
        open_low=True,
        open_high=True,
    ),
    Setting(
        "recovery_history",
        int,
        30,
        "frames tracked behind each view's reference (median) support",
        "recovery.history",
        low=1,
        high=100_000,
    ),
    Setting(
        "recovery_frames",
        int,
        5,
        "frames of widened prior noise after a re-spread; the re-spread period while lost",
        "recovery.frames",
        low=1,
        high=100_000,
    ),
    Setting(
        "recovery_noise",
        float,
        2.0,
        "prior noise factor during those frames",
        "recovery.noise",
        low=1.0,
        high=10.0,
    ),
    Setting(
        "spread_fraction",
        float,
        0.5,
        "fraction of the particles re-spread around the foreground",
        "recovery.spread_fraction",
        low=0.0,
        high=1.0,
        open_low=True,
    ),
    Setting(
        "spread_position",
        float,
        0.15,
        "metres: the re-spread's noise on the root's x and y",
        "recovery.spread_position",
        low=0.0,
        high=math.inf,
    ),
    Setting(
        "limb_search",
        str,
        "auto",
        "search again for an arm or leg the estimate left: each frame, poses of each arm "
        "(and forearm) drawn within the joint limits are scored by the foreground the rest "
        "of the body leaves unexplained; where one explains much more than the estimate's, "
        "part of the particles take it (arms; limbs: the legs too; off; auto: by model, "
        "full arms, the others off)",
        "recovery.limb_search",
        choices=("auto", "off", "arms", "limbs"),
    ),
    Setting(
        "spread_angle",
        float,
        0.2,
        "radians: the re-spread's noise on the joints and yaw",
        "recovery.spread_angle",
        low=0.0,
        high=math.inf,
    ),
    # -- the node's own ---------------------------------------------------------------------
    Setting(
        "initial_pose",
        str,
        "",
        "joints CSV holding the initial pose (or give initial_joints), or 'auto': found from "
        "the foreground of the first sets (needs backgrounds or background_sets; "
        "initialisation.py)",
        group="node",
        cli=None,
        reason=_NODE,
    ),
    Setting(
        "initial_frame",
        int,
        0,
        "row (frame) of initial_pose to start from",
        low=0,
        high=10**9,
        group="node",
        cli=None,
        reason=_NODE,
    ),
    Setting(
        "initial_joints",
        list,
        (),
        "45 doubles: the 15 joints x, y, z (alternative to initial_pose)",
        item=float,
        group="node",
        cli=None,
        reason=_NODE,
    ),
    Setting(
        "backgrounds",
        list,
        (),
        "one background image file per camera, in the calibration's camera "
        "order (an empty scene); needed by the background and coverage measurements "
        "(or background_sets)",
        group="node",
        cli=None,
        reason=_NODE,
    ),
    Setting(
        "background_sets",
        int,
        0,
        "without backgrounds: hold this many of the first sets and estimate each camera's "
        "background from them (the temporal median, with initial_pose auto the still-pixel "
        "mode; the person must uncover the scene behind them while they are held), then "
        "track from the first (0: no background, background and coverage left out)",
        low=0,
        high=100_000,
        group="node",
        cli=None,
        reason="offline: the whole sequence gives the background (--background-estimate)",
    ),
    Setting(
        "output_csv",
        str,
        "",
        "also append the estimated joints to this CSV (a new file gets the "
        "header; an existing joints CSV is appended to; any other file is refused)",
        group="node",
        cli=None,
        reason=_NODE,
    ),
    Setting(
        "overlay_dir",
        str,
        "",
        "also write overlay PNGs into this existing directory",
        group="node",
        cli=None,
        reason=_NODE,
    ),
    Setting(
        "publish_overlays",
        bool,
        False,
        "publish overlay/<camera>/image_raw",
        group="node",
        cli=None,
        reason="a topic",
    ),
    Setting(
        "overlay_particles",
        int,
        10,
        "particles drawn on overlays",
        low=0,
        high=1000,
        group="node",
        cli=None,
        reason=_NODE,
    ),
    Setting(
        "input_prefix",
        str,
        SYNCHRONIZED,
        "namespace of the synchronized image topics",
        group="node",
        cli=None,
        reason="a topic",
    ),
    Setting(
        "silent_after",
        float,
        3.0,
        "seconds without images from matched publishers before the image topics are "
        "warned about and subscribed again (a killed or restarted synchronizer)",
        low=0.1,
        high=1e6,
        group="node",
        cli=None,
        reason="live topics",
    ),
    Setting(
        "body_frame",
        str,
        "base_link",
        "frame of the body root (pelvis) in body_pose, TF and the URDF",
        group="node",
        cli=None,
        reason="a TF frame",
    ),
    Setting(
        "joint_state_layout",
        str,
        "angles",
        "joint_states holds the joint angles only (the URDF's "
        "joints; the root pose is body_pose), or 'full': every degree of freedom, "
        "root position and Euler angles first",
        choices=("angles", "full"),
        group="node",
        cli=None,
        reason="a topic's layout",
    ),
    Setting(
        "process_every_set",
        bool,
        False,
        "queue every set (replay) instead of keeping only the newest",
        group="node",
        cli=None,
        reason="the node's queueing (offline reads every frame)",
    ),
    Setting(
        "max_queued_sets",
        int,
        200,
        "complete sets waiting for a step kept at most with "
        "process_every_set (the oldest is dropped first)",
        low=1,
        high=100_000,
        group="node",
        cli=None,
        reason="the node's queueing",
    ),
    # two seconds at 30 frames/s: the executor takes one topic's backlog before another's, so
    # while a step runs one camera's images may lead the others' by many sets
    Setting(
        "max_waiting_sets",
        int,
        60,
        "stamps whose sets are still incomplete kept at most (the oldest is dropped first)",
        low=1,
        high=10_000,
        group="node",
        cli=None,
        reason="the node's queueing",
    ),
    Setting(
        "time_jump_images",
        int,
        2,
        "this many images in a row on one topic, each older than the topic's "
        "last but newer than the one before, mean time went back "
        "(one old image alone is a stray and is dropped)",
        low=1,
        high=1000,
        group="node",
        cli=None,
        reason="stamps of live topics",
    ),
    Setting(
        "on_time_jump",
        str,
        "initial_pose",
        "when time goes back (a looping replay, a restarted bag or "
        "camera): re-initialise from the initial pose, or keep tracking from the last estimate",
        choices=("initial_pose", "keep"),
        group="node",
        cli=None,
        reason="stamps of live topics",
    ),
    Setting(
        "fps",
        float,
        30.0,
        "frame rate for CSV frame numbers (0: count sets)",
        low=0.0,
        high=10_000.0,
        group="node",
        cli=None,
        reason="stamps of live topics (offline: frame numbers)",
    ),
    Setting(
        "exit_after",
        int,
        0,
        "stop after this many sets (0: never)",
        low=0,
        high=10**9,
        group="node",
        cli=None,
        reason=_NODE,
    ),
    Setting(
        "progress_period",
        float,
        10.0,
        "seconds between progress lines in the log (0: none)",
        low=0.0,
        high=1e6,
        group="node",
        cli=None,
        reason="the node's log",
    ),
)

BY_NAME: dict[str, Setting] = {s.name: s for s in SETTINGS}
TRACKER_SETTINGS = tuple(s for s in SETTINGS if s.group == "tracker")
NODE_SETTINGS = tuple(s for s in SETTINGS if s.group == "node")
SECTIONS = (
    "prior",
    "recovery",
    "lambdas",
)  # TrackerConfig attributes that hold settings of their own


def setting(name: str) -> Setting:
    return BY_NAME[name]


def default(name: str) -> Any:
    """The default of setting ``name`` (lists as tuples)."""
    d = BY_NAME[name].default
    return tuple(d) if isinstance(d, list) else d


def section_defaults(section: str) -> dict[str, Any]:
    """Attribute -> default of the settings whose target is ``section.<attribute>``."""
    return {
        s.target.split(".", 1)[1]: default(s.name)
        for s in TRACKER_SETTINGS
        if s.target.startswith(section + ".")
    }


_MISSING = object()


def _get(config: Any, target: str) -> Any:
    head, _, tail = target.partition(".")
    if not tail:
        return getattr(config, head)
    part = getattr(config, head)
    return part.get(tail, _MISSING) if isinstance(part, Mapping) else getattr(part, tail)


def check_config(config: Any, section: str = "") -> None:
    """Check every setting held by ``config`` (TrackerConfig, or its ``section``'s sub-config).

    Raises InputError naming the setting by its place in TrackerConfig (``prior.velocity``).
    """
    for s in TRACKER_SETTINGS:
        if section:
            if not s.target.startswith(section + "."):
                continue
            value = _get(config, s.target.split(".", 1)[1])
        else:
            value = _get(config, s.target)
        if value is not _MISSING:  # a lambdas dict may name some measurements only
            s.check(value, s.target)


# -- the generated files ----------------------------------------------------------------------


def _yaml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return ".inf" if v == math.inf else repr(v)
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_yaml_value(x) for x in v) + "]"
    if isinstance(v, str):
        return '""' if v == "" else v
    return str(v)


def _wrap(text: str, width: int) -> list[str]:
    import textwrap

    return textwrap.wrap(text, width) or [""]


def yaml_text() -> str:
    """config/tracker.yaml: every setting at its default, with its description."""
    lines = [
        "# Parameters of the tracker node, every one at its default.  Generated from",
        (
            "# body_tracker/settings.py by "
            "`python -m body_tracker.settings --yaml > config/tracker.yaml`;"
        ),
        "# test/test_settings.py fails when this file and the schema differ.  Load it after the",
        "# calibration file:",
        "#   ros2 run body_tracker tracker --ros-args --params-file calibration.yaml \\",
        "#       --params-file config/tracker.yaml -p initial_pose:=/path/to/init.csv",
        "/**:",
        "  ros__parameters:",
    ]
    for group in GROUPS:
        lines.append("")
        lines.append(
            "    # the filter (also body-tracker track's options)"
            if group == "tracker"
            else "    # the node's own"
        )
        for s in SETTINGS:
            if s.group != group:
                continue
            extra = f" {s.range_text()}" if s.has_range else ""
            extra += (
                f" (one of {', '.join(s.choices)})" if s.choices and s.kind is not list else ""
            )
            for k, text in enumerate(_wrap(s.description + extra, 88)):
                lines.append(f"    # {text}" if k else f"    # {s.name}: {text}")
            lines.append(f"    {s.name}: {_yaml_value(default(s.name))}")
    return "\n".join(lines) + "\n"


def _md_default(s: Setting) -> str:
    v = default(s.name)
    if s.kind is list:
        return "[]" if not v else "[" + ", ".join(map(str, v)) + "]"
    if s.kind is str:
        return f'"{v}"' if v == "" else str(v)
    return _yaml_value(v)


def markdown_table() -> str:
    """The README's parameter table of the tracker node."""
    rows = [
        "| parameter | `track` option | default | range or choices | meaning |",
        "|---|---|---|---|---|",
    ]
    for s in SETTINGS:
        option = (
            f"`{s.flag}`" + (" on\\|off" if s.kind is bool and s.bool_style == "onoff" else "")
            if s.flag
            else f"- ({s.reason})"
        )
        allowed = s.range_text() if s.has_range else ", ".join(s.choices)
        meaning = s.description.replace("|", "\\|")
        rows.append(f"| `{s.name}` | {option} | {_md_default(s)} | {allowed} | {meaning} |")
    return "\n".join(rows) + "\n"


README_BEGIN = (
    "<!-- tracker parameters: generated by python -m body_tracker.settings --markdown -->"
)
README_END = "<!-- end of tracker parameters -->"


def readme_section(text: str) -> str:
    """The generated table as it stands in README.md (between the two markers), or "" if absent."""
    start, end = text.find(README_BEGIN), text.find(README_END)
    if start < 0 or end < start:
        return ""
    return text[start + len(README_BEGIN) : end].strip("\n") + "\n"


def replace_readme_section(text: str) -> str:
    start, end = text.find(README_BEGIN), text.find(README_END)
    if start < 0 or end < start:
        raise InputError(f"README: the markers {README_BEGIN!r} and {README_END!r} are missing")
    return text[: start + len(README_BEGIN)] + "\n" + markdown_table() + text[end:]


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        prog="python -m body_tracker.settings",
        description="Write the files made from the settings schema.",
    )
    g = p.add_mutually_exclusive_group(required=True)
    g.add_argument("--yaml", action="store_true", help="config/tracker.yaml, on stdout")
    g.add_argument(
        "--markdown", action="store_true", help="the README's parameter table, on stdout"
    )
    g.add_argument(
        "--readme", metavar="README.md", help="rewrite the table in this README in place"
    )
    args = p.parse_args(argv)
    if args.yaml:
        sys.stdout.write(yaml_text())
    elif args.markdown:
        sys.stdout.write(markdown_table())
    else:
        from pathlib import Path

        path = Path(args.readme)
        path.write_text(replace_readme_section(path.read_text()))
    return 0


if __name__ == "__main__":
    sys.exit(main())
