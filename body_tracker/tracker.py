# SPDX-License-Identifier: BSD-3-Clause
"""The multi-camera tracker: body model, cameras, measurements, likelihoods and filter.

One :class:`Tracker` follows one person.  Give it the cameras, the initial joint
positions and (for background subtraction) a background image per camera; then feed
it one set of synchronised images per frame.  The first set is frame t0: the pose is
known there (§1.5), the template appearance of every limb is captured from it
(§2.2.4), and the estimate is the initial pose.  Every later set runs one
CONDENSATION step:

1. resample and propagate the particles through the temporal prior;
2. for each camera, project every limb of every particle and take the selected
   measurements (§2.2) on the frame's image pyramids;
3. map each measurement to a log-likelihood with its dynamic Gaussian (§3.1),
   weigh the limbs per camera (§3.2.1) and sum over limbs and cameras;
4. normalise per measurement and merge (§3.2.2) into the particle weights, and add
   the log-priors a person obeys beyond the joint ranges (:class:`GroundContact`,
   :class:`ArmPosture`; beyond the thesis);
5. watch for a lost person and search again (:mod:`body_tracker.recovery`).

The ROS tracker node and the offline ``body-tracker track`` command both drive this
class; it imports nothing from ROS.
"""

from __future__ import annotations

from collections.abc import Mapping
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from itertools import zip_longest
import time
from typing import Any

import cv2
import numpy as np

from .background import ColourGhost, colour_ghost, differs, person_masks
from .body import ANKLE_HEIGHT
from .camera import Camera
from .diagnostics import eccentricity_area, effective_sample_size
from .errors import InputError
from .filter import ParticleFilter
from .fitting import fit_body
from .kernels import set_threads
from .likelihood import DEFAULT_LAMBDAS, DynamicGaussian, merge
from .measurements import (
    MEASUREMENTS,
    NEEDS_BACKGROUND,
    TABLE,
    CameraFrame,
    Template,
    map_tasks,
    measure,
    warm_up,
)
from .prior import PriorConfig, TemporalPrior
from .projection import Sampling, project_limbs
from .pyramid import Pyramid
from .recovery import (
    LossMonitor,
    RecoveryConfig,
    find_lost_chains,
    foreground_support,
    move_to_chains,
    respread,
    search_chains,
    triangulate_foreground,
)
from .settings import (
    BY_NAME,
    SECTIONS,
    check_config,
    default,
    default_islands,
    default_limb_search,
    default_measurements,
    default_particles,
    default_temper,
    section_defaults,
)
from .shape import ShapeFit, fit_shape, with_radius_scale
from .timing import PhaseTimes
from .weights import view_weights


@dataclass
class TrackerConfig:
    """The tracker's settings.

    Each default and range is declared once, in :mod:`body_tracker.settings`.
    """

    model: str = default("model")
    legs_only: bool = default("legs_only")  # lower_body without torso and head (§4.5.1)
    spine: bool = default("spine")  # the full model's spine (body.build_model)
    particles: int = default("particles")  # 0: by model (settings.default_particles)
    measurements: tuple = default(
        "measurements"
    )  # empty: the model's default set (settings.default_measurements)
    lambdas: dict = field(default_factory=lambda: section_defaults("lambdas"))
    window: int = default("window")
    refit_every: int = default("refit_every")
    outlier_z: float = default("outlier_z")
    background_threshold: float = default("background_threshold")
    exposure: str = default("exposure")
    ghost: str = default("ghost")
    sampling: Sampling = field(default_factory=Sampling)  # code-only (settings.py says why)
    sample_spacing: float = default("sample_spacing")  # the samples this much farther apart
    prior: PriorConfig = field(default_factory=PriorConfig)
    resampling: str = default("resampling")
    ess_threshold: float = default("ess_threshold")
    layers: int = default("layers")
    survival: float = default("survival")
    anneal_scale: float = default("anneal_scale")
    static_weights: bool = default("static_weights")
    joint_limits: str = default("joint_limits")
    ground_sigma: float = default("ground_sigma")
    arm_sigma: float = default("arm_sigma")
    recovery: RecoveryConfig = field(default_factory=RecoveryConfig)
    view_weights: bool = default("view_weights")
    occlusion: bool = default("occlusion")
    estimate: str = default("estimate")
    top_k: int = default("top_k")
    seed: int = default("seed")
    threads: int = default("threads")
    temper: float = default("temper")  # 0: by model (settings.default_temper)
    target_ess: float = default("target_ess")
    islands: int = default("islands")  # 0: by model and passes (settings.default_islands)
    shape: str = default("shape")
    torso_scale: float = default("torso_scale")

    def __post_init__(self) -> None:
        self.measurements = tuple(self.measurements) or default_measurements(self.model)

    @property
    def effective_sampling(self) -> Sampling:
        """The sample densities measured with: ``sampling`` spaced by ``sample_spacing``."""
        return self.sampling.spaced(self.sample_spacing)

    @property
    def effective_particles(self) -> int:
        """The number of particles of the filter."""
        return int(self.particles) if self.particles > 0 else default_particles(self.model)

    @property
    def effective_temper(self) -> float:
        """The power of the likelihood in the final weights (filter.py)."""
        return float(self.temper) if self.temper > 0 else default_temper(self.model)

    @property
    def effective_islands(self) -> int:
        """The number of islands of the filter (filter.py) tracking one way."""
        return self.islands_for(both_ways=False)

    def islands_for(self, both_ways: bool) -> int:
        """The islands of a run tracked one way or both (by model; at most one a particle)."""
        if self.islands > 0:
            return int(self.islands)
        return min(default_islands(self.model, both_ways), self.effective_particles)

    def validate(self) -> None:
        """Refuse bad values with a message naming the setting."""
        check_config(self)
        if self.effective_islands > self.effective_particles:
            raise InputError(
                f"islands: {self.effective_islands} is more than the particles "
                f"({self.effective_particles}); each island needs one at least"
            )
        unknown = [m for m in self.lambdas if m not in MEASUREMENTS]
        if unknown:
            raise InputError(
                f"lambdas: unknown measurement {', '.join(map(repr, unknown))} "
                f"(expected {', '.join(MEASUREMENTS)})"
            )



def config_from(values: Mapping[str, Any]) -> TrackerConfig:
    """A TrackerConfig from setting name -> value; settings not given keep their defaults."""
    unknown = [k for k in values if k not in BY_NAME or BY_NAME[k].group != "tracker"]
    if unknown:
        raise InputError(f"unknown tracker setting {', '.join(unknown)}")
    top: dict[str, Any] = {}
    parts: dict[str, dict[str, Any]] = {s: section_defaults(s) for s in SECTIONS}
    for name, value in values.items():
        head, _, tail = BY_NAME[name].target.partition(".")
        if tail:
            parts[head][tail] = value
        else:
            top[head] = tuple(value) if isinstance(value, list) else value
    return TrackerConfig(
        **top,
        prior=PriorConfig(**parts["prior"]),
        recovery=RecoveryConfig(**parts["recovery"]),
        lambdas=parts["lambdas"],
    )


@dataclass
class FrameEstimate:
    """What the tracker knows after one frame."""

    index: int  # frames seen so far, minus one (0 is the initial frame)
    state: np.ndarray  # (D,) the published state (mean or best)
    joints: np.ndarray  # (15, 3) of that state, NaN where the model has no such joint
    mean: np.ndarray
    best: np.ndarray
    top_states: np.ndarray  # (K, D), heaviest first
    top_weights: np.ndarray  # (K,)
    weights: np.ndarray  # (N,) all normalised weights
    ess: float
    eccentricity: float  # area under the sorted cumulative weight curve (0.5 = even)
    seconds: float  # wall time of the step
    mappings: dict  # measurement -> (mu, sigma)
    status: str = "tracking"  # "tracking" or "lost" (recovery.py)
    event: str = ""  # "lost" when the person was lost at this frame, "recovered" when found again
    support: np.ndarray = field(
        default_factory=lambda: np.zeros(0)
    )  # (C,) foreground support per camera
    respread: bool = False  # particles were re-spread around the foreground at this frame
    searched: tuple = ()  # chains moved to foreground their estimate left (recovery.py)


class Tracker:
    def __init__(
        self,
        config: TrackerConfig,
        cameras: list[Camera],
        initial_joints: np.ndarray,
        backgrounds: list[np.ndarray | None] | None = None,
        *,
        init_source: str = "initial pose",
        estimated: list[bool] | None = None,
        ground_height: float | None = None,
    ):
        """A tracker of the person in ``initial_joints`` (the first frame's pose).

        ``ground_height``: the lower ankle's height for the ground contact prior
        (:class:`GroundContact`; another pass over the same sequence keeps the first
        pass's floor, the automatic start gives its hull's); by default from the
        initial pose (:meth:`GroundContact.of`).
        """
        config.validate()
        if not cameras:
            raise InputError("no cameras given")
        threads = set_threads(config.threads)
        # the frame's pyramids and maps are built side by side, one task per camera and map
        # (numpy, OpenCV and the map loops release the GIL); the sample loops run one at a
        # time, each over all threads
        self._pool = (
            ThreadPoolExecutor(threads, thread_name_prefix="body-tracker-maps")
            if threads > 1
            else None
        )
        self.config = config
        self.cameras = list(cameras)
        self.model, self.initial_state = fit_body(
            config.model,
            initial_joints,
            torso=not config.legs_only,
            where=init_source,
            limits=config.joint_limits,
            spine=config.spine,
        )
        if config.torso_scale != 1.0:
            self.model = with_radius_scale(
                self.model,
                [config.torso_scale if lb.kind == "torso" else 1.0 for lb in self.model.limbs],
                torso=not config.legs_only,
                limits=config.joint_limits,
            )
        self.ground = GroundContact.of(
            self.model, config.ground_sigma, self.initial_state, ground_height
        )
        # the arm posture prior assumes walking arms: the walking model's (the full model is
        # for other motion, where arms reach and wave)
        self.arms = (
            ArmPosture.of(self.model, self.initial_state, config.arm_sigma)
            if self.model.name == "walking"
            else None
        )
        self.rng = np.random.default_rng(config.seed)
        # the limb search draws from its own stream: where it finds nothing, the filter's
        # draws are those of a run without it
        self.search_rng = np.random.default_rng([config.seed, 1])
        self.filter = ParticleFilter(
            TemporalPrior(self.model, config.prior),
            config.effective_particles,
            self.rng,
            resampling=config.resampling,
            ess_threshold=config.ess_threshold,
            layers=config.layers,
            survival=config.survival,
            anneal_scale=config.anneal_scale,
            temper=config.effective_temper,
            target_ess=config.target_ess,
            islands=config.effective_islands,
        )
        self.mappings = {
            m: DynamicGaussian(
                config.lambdas.get(m, DEFAULT_LAMBDAS[m]),
                config.window,
                config.refit_every,
                config.outlier_z,
            )
            for m in config.measurements
        }
        self.background_pyramids: list[Pyramid] | None = None
        if any(m in NEEDS_BACKGROUND for m in config.measurements):
            if (
                backgrounds is None
                or len(backgrounds) != len(self.cameras)
                or any(b is None for b in backgrounds)
            ):
                raise InputError(
                    "the background and coverage measurements need a background image "
                    "for every camera"
                )
            self.background_images = [
                self._checked(b, cam, "background") for b, cam in zip(backgrounds, self.cameras)
            ]
            self.background_pyramids = [Pyramid(b) for b in self.background_images]
        elif (
            config.shape == "fit"
            and backgrounds is not None
            and len(backgrounds) == len(self.cameras)
            and all(b is not None for b in backgrounds)
        ):  # the silhouettes of the shape fit only
            self.background_images = [
                self._checked(b, cam, "background") for b, cam in zip(backgrounds, self.cameras)
            ]
        # per camera: its background was estimated from the sequence with the person in it
        # (a temporal median), so it may hold a ghost of the person (GHOSTS)
        self.estimated = list(estimated) if estimated is not None else [False] * len(cameras)
        self.held: list[np.ndarray | None] = [None] * len(self.cameras)  # set at the first frame
        self.held_share: list[float | None] = [None] * len(self.cameras)
        # per camera: where the background shows the person, told by colour (GHOSTS)
        self.colour_ghosts: list[ColourGhost | None] = [None] * len(self.cameras)
        self.shape_fit: ShapeFit | None = None  # once the radii were fitted to the first frame
        self.monitor = (
            LossMonitor(config.recovery)
            if (config.recovery.enabled and self.background_pyramids is not None)
            else None
        )
        self._learn = True
        self.templates: list[Template] | None = None
        self.references: list[Pyramid] | None = (
            None  # per camera: the image whose exposure frames are brought to
        )
        self.frames_seen = 0
        self.last_state: np.ndarray | None = None  # the last published state
        # where the steps' seconds went, per phase (timing.py; body-tracker bench --capture)
        self.times = PhaseTimes()
        self._warm_up()

    def _warm_up(self) -> None:
        """Load the compiled sample loops now, so that the first frame is not slow."""
        cfg = self.config
        warm_up(
            self.cameras[0],
            self.model.limb_geometry(self.initial_state[None]),
            cfg.measurements,
            cfg.effective_sampling,
            cfg.occlusion,
            cfg.background_threshold,
        )

    @property
    def dof_names(self) -> tuple[str, ...]:
        return self.model.dof_names

    # -- input ------------------------------------------------------------------
    def _checked(self, image, cam: Camera, what: str) -> np.ndarray:
        img = np.asarray(image)
        if img.ndim == 2:
            img = cv2.cvtColor(img, cv2.COLOR_GRAY2BGR)
        if img.ndim != 3 or img.shape[2] != 3:
            raise InputError(
                f"camera {cam.name}: {what} image has shape {img.shape}, expected HxWx3",
                camera=cam.name,
            )
        if img.shape[:2] != (cam.height, cam.width):
            raise InputError(
                f"camera {cam.name}: {what} image is {img.shape[1]}x{img.shape[0]}, "
                f"calibration says {cam.width}x{cam.height}",
                camera=cam.name,
            )
        return img

    # -- tracking ---------------------------------------------------------------
    def step(self, images) -> FrameEstimate:
        """Consume one synchronised set of images (one per camera, in camera order)."""
        t0 = time.perf_counter()
        with self.times.phase("step"):
            est, watch = self._step_phases(images)
        self.frames_seen += 1
        state = self._published(est)
        self.last_state = state
        with self.times.phase("ghosts"):
            self._release_ghosts(state)
        w = self.filter.weights
        return FrameEstimate(
            index=self.frames_seen - 1,
            state=state,
            joints=self.model.joint_positions(state[None])[0],
            mean=est.mean,
            best=est.best,
            top_states=est.top_states,
            top_weights=est.top_weights,
            weights=w,
            ess=effective_sample_size(w),
            eccentricity=eccentricity_area(w),
            seconds=time.perf_counter() - t0,
            mappings={m: (g.mu, g.sigma) for m, g in self.mappings.items()},
            **watch,
        )

    def _step_phases(self, images) -> tuple:
        """:meth:`step`'s work, each part timed: (the filter's estimate, the watch's fields)."""
        phase = self.times.phase
        with phase("start"):
            if self.frames_seen == 0 and self.config.shape == "fit":
                self._fit_shape(images)
            if self.frames_seen == 0 and self.config.ghost == "person":
                self._hold_ghosts(images)
        with phase("pyramids"):
            frames = self.frames(images)
        watch: dict[str, Any] = {}  # the loss watch's fields of FrameEstimate
        if self.frames_seen == 0:
            with phase("start"):
                self._start(frames)
                est = self.filter.estimate(self.config.top_k)
                if self.monitor is not None:  # the known pose's support: the first reference
                    support = foreground_support(
                        self.model,
                        self.cameras,
                        frames,
                        self.initial_state,
                        self.config.effective_sampling,
                    )
                    self.monitor.remember(support)
                    watch = dict(support=support)
            return est, watch
        with phase("limb search"):
            searched = self._search_limbs(frames)
        est = self._step(frames)
        if self.monitor is not None:
            with phase("loss watch"):
                est, watch = self._watch(frames, est)
        watch["searched"] = searched
        return est, watch

    def joint_spread(self) -> np.ndarray:
        """(15,) how widely the particles place each joint now.

        The weighted mean squared distance (m^2) of the particles' joint from their
        weighted mean joint; NaN where the model has no such joint.
        """
        w = self.filter.weights
        joints = self.model.joint_positions(self.filter.states)  # (N, 15, 3)
        centre = np.einsum("n,njk->jk", w, joints)
        return np.einsum("n,nj->j", w, np.sum((joints - centre) ** 2, axis=-1))

    def _published(self, est):
        return est.mean if self.config.estimate == "mean" else est.best

    def _step(self, frames):
        with self.times.phase("filter"):  # resampling, the prior, the weights, the estimate
            return self.filter.step(
                lambda states, layer: self.log_likelihood(states, frames, layer),
                self.config.top_k,
            )

    def _search_limbs(self, frames) -> tuple:
        """Arms or legs the last estimate left, searched again on this frame (recovery.py)."""
        kind = self.config.recovery.limb_search
        chains = search_chains(default_limb_search(self.config.model) if kind == "auto" else kind)
        if not chains or self.background_pyramids is None or self.last_state is None:
            return ()
        found = find_lost_chains(
            self.model, self.cameras, frames, self.last_state, chains, self.search_rng
        )
        move_to_chains(self.filter, self.model, found, self.search_rng)
        return tuple(c.name for c in found)

    def _watch(self, frames, est):
        """Loss detection and recovery after a frame's step (recovery.py)."""
        mon, rc, prior = self.monitor, self.config.recovery, self.filter.prior
        assert mon is not None  # called with a monitor only
        if mon.boost_left > 0:
            mon.boost_left -= 1
            if mon.boost_left == 0:
                prior.scale = 1.0
        support = foreground_support(
            self.model, self.cameras, frames, self._published(est), self.config.effective_sampling
        )
        event = mon.update(self.frames_seen, support)
        spread = False
        if mon.due():
            target = triangulate_foreground(self.cameras, frames)
            if target is not None:
                state = self._published(est).copy()
                if "z" in self.dof_names:  # the height the person stands at, not the lost one
                    state[self.model.dof_index("z")] = self.initial_state[
                        self.model.dof_index("z")
                    ]
                respread(self.filter, self.model, state, target, rc, self.rng)
                prior.scale, mon.boost_left = rc.noise, rc.frames
                self._learn = (
                    False  # search the same frame again; its measurements are in the windows
                )
                try:
                    est = self._step(frames)
                finally:
                    self._learn = True
                spread = True
        if mon.status == "lost":
            mon.since_spread += 1
        return est, dict(status=mon.status, event=event, support=support, respread=spread)

    def frames(self, images) -> list[CameraFrame]:
        """One :class:`CameraFrame` per camera for a synchronised set of images."""
        if len(images) != len(self.cameras):
            raise InputError(f"got {len(images)} images for {len(self.cameras)} cameras")
        bgs: list[Pyramid | None] = (
            list(self.background_pyramids)
            if self.background_pyramids is not None
            else [None] * len(self.cameras)
        )
        checked = [self._checked(img, cam, "frame") for img, cam in zip(images, self.cameras)]
        pyramids = self._each(Pyramid, checked)
        if self.references is None:
            # the background where there is one, else the first frame: its exposure is the
            # reference
            self.references = [bg if bg is not None else p for bg, p in zip(bgs, pyramids)]
        return [
            CameraFrame(
                p, bg, self.config.background_threshold, self.config.exposure, ref, held, ghost
            )
            for p, bg, ref, held, ghost in zip(
                pyramids, bgs, self.references, self.held, self.colour_ghosts
            )
        ]

    def _hold_ghosts(self, images) -> None:
        """Where an estimated background shows the person of the first frame: held as foreground.

        See GHOSTS.  Sets :attr:`held` (per camera, a level-0 mask or None),
        :attr:`held_share` (the share of the model's silhouette held) and
        :attr:`colour_ghosts` (where the background shows the person, by colour).
        """
        if self.background_pyramids is None:
            return
        for ci, (cam, img) in enumerate(zip(self.cameras, images)):
            if not self.estimated[ci]:
                continue
            person = person_masks(
                self.model,
                self.initial_state[None],
                cam,
                radius_scale=1.0,
                margin_px=0.0,
                extremities=False,
            )[0]
            frame = self._checked(img, cam, "frame")
            held = person & ~differs(
                frame, self.background_images[ci], self.config.background_threshold
            )
            self.held[ci] = held
            self.held_share[ci] = float(held.sum() / max(person.sum(), 1))
            self.colour_ghosts[ci] = colour_ghost(
                frame.astype(np.uint8),
                self.background_images[ci],
                person,
                person_masks(self.model, self.initial_state[None], cam)[0],
            )

    def _release_ghosts(self, state: np.ndarray) -> None:
        """Held pixels the estimate has left are the scene's again (see GHOSTS), for good."""
        for ci, held in enumerate(self.held):
            if held is None or not held.any():
                continue
            near = person_masks(self.model, state[None], self.cameras[ci])[0]  # widened
            self.held[ci] = held & near

    def _fit_shape(self, images) -> None:
        """Limb radii from the first frame's silhouettes (shape.py); needs backgrounds."""
        if getattr(self, "background_images", None) is None:
            raise InputError(
                "shape: fit needs a background image for every camera (the silhouettes)"
            )
        fit = fit_shape(
            self.model,
            self.initial_state,
            self.cameras,
            [self._checked(img, cam, "frame") for img, cam in zip(images, self.cameras)],
            self.background_images,
            self.config.background_threshold,
        )
        self.model = with_radius_scale(
            self.model, fit.scale, torso=not self.config.legs_only, limits=self.config.joint_limits
        )
        self.filter.model = self.filter.prior.model = self.model
        self.shape_fit = fit

    def _each(self, fn, *args) -> list:
        """[fn(a, ...) for each camera's arguments], in the map threads where there are some."""
        if self._pool is None:
            return [fn(*a) for a in zip(*args)]
        return list(self._pool.map(fn, *args))

    def _run(self, tasks) -> None:
        """Run the tasks (callables without arguments), in the map threads where there are some."""
        if self._pool is None:
            for task in tasks:
                task()
        else:
            list(self._pool.map(lambda task: task(), tasks))

    def _start(self, frames) -> None:
        self.filter.initialise(self.initial_state)
        if "template" in self.config.measurements:
            geom = self.model.limb_geometry(self.initial_state[None])
            self.templates = [
                Template.capture(f, project_limbs(cam, geom))
                for f, cam in zip(frames, self.cameras)
            ]

    def measure(self, states: np.ndarray, frames, geom=None) -> dict:
        """Raw measurements: name -> (values (C, N, L), visible (C, N, L), weights (C, N, L))."""
        cfg = self.config
        geom = self.model.limb_geometry(states) if geom is None else geom
        n_limbs = len(self.model.limbs)
        static = self.model.static_weights if cfg.static_weights else self.model.shares
        out: dict[str, tuple[list, list, list]] = {m: ([], [], []) for m in cfg.measurements}
        phase = self.times.phase
        with phase("projection"):  # the limbs in every view, and who may hide whom
            projs = [project_limbs(cam, geom) for cam in self.cameras]
        with phase("maps"):
            # every camera's maps, the largest first: the first task of each camera, then the
            # second
            per_camera = [map_tasks(f, p, cfg.measurements) for f, p in zip(frames, projs)]
            self._run([t for group in zip_longest(*per_camera) for t in group if t is not None])
        for c, (proj, frame) in enumerate(zip(projs, frames)):
            with phase("view weights"):
                if cfg.view_weights:
                    e = view_weights(static, proj.view_cosine)
                else:
                    e = np.broadcast_to(
                        n_limbs * static / static.sum(), (states.shape[0], n_limbs)
                    )
            got = measure(
                frame,
                proj,
                cfg.measurements,
                cfg.effective_sampling,
                cfg.occlusion,
                self.templates[c] if self.templates else None,
                times=self.times,
            )
            for m, (v, vis) in got.items():
                out[m][0].append(v)
                out[m][1].append(vis)
                # a per-particle measurement weighs as much as all limbs together
                out[m][2].append(e if TABLE[m].per_limb else np.full(v.shape, float(n_limbs)))
        return {m: tuple(np.stack(x) for x in parts) for m, parts in out.items()}

    def log_likelihood(self, states: np.ndarray, frames, layer: int = 0) -> np.ndarray:
        """Merged, normalised log weights (N,) of ``states`` on one frame.

        Annealing layers after the first (``layer`` > 0) re-use the frame's first mapping.
        """
        parts = self.log_likelihood_parts(states, frames, layer)
        merged = merge([parts[m] for m in self.config.measurements])
        for prior in PRIORS:
            if prior in parts:
                merged = merged + parts[prior]
        return merged

    def log_likelihood_parts(self, states: np.ndarray, frames, layer: int = 0) -> dict:
        """What :meth:`log_likelihood` merges: name -> (N,) log-likelihood.

        Each measurement's weighted sum over cameras and limbs (not yet normalised),
        and the ground and arm priors where they are on.
        """
        return {
            name: np.sum(t, axis=(0, 2)) if t.ndim == 3 else t
            for name, t in self.log_likelihood_terms(states, frames, layer).items()
        }

    def log_likelihood_terms(self, states: np.ndarray, frames, layer: int = 0) -> dict:
        """:meth:`log_likelihood_parts` before the sums: per camera and limb.

        Measurement name -> (C, N, L) weighted log-likelihood of each limb in each
        camera; ``ground`` and ``arms`` -> (N,), where they are on.
        """
        with self.times.phase("projection"):
            geom = self.model.limb_geometry(states)
        terms = {}
        for m, (values, visible, e) in self.measure(states, frames, geom).items():
            with self.times.phase("likelihood mapping"):
                ll = self.mappings[m].observe(
                    values, visible, learn=self._learn and layer == 0
                )  # (C, N, L)
                terms[m] = e * ll
        if self.ground is not None:
            terms["ground"] = self.ground.log_prior(geom)
        if self.arms is not None:
            terms["arms"] = self.arms.log_prior(states)
        return terms


GHOSTS = ("auto", "person", "background")
"""What an estimated background's ghost of the person counts as (``ghost``).

A background estimated from the sequence itself (the temporal median, when no image of
the empty scene exists) shows the person wherever the person stood for more than half
the frames (the still-pixel mode, background.stable_background, shows less of them): on
the shared treadmill capture the torso, shorts and the leg the person stands on.
Background subtraction then calls the person's pixels there background, and the
background measurement pushes the limbs off them: the standing leg lifts and flies off
(docs/experiments/ghosts.md, *The ghost held as the person*). With ``ghost: person`` the
pixels of the first frame that
lie inside the body model's silhouette at the initial pose (a pose known to a fraction
of a limb's width: unwidened, the model is narrower than the person) and that the
background does not tell from the frame (no channel differs by more than the background
threshold) are held as the person's: foreground in every later frame, in the background
and coverage measurements, until the estimate leaves them: a held pixel outside the
estimate's widened silhouette (background.person_masks: the radii x1.6, discs for hands,
feet and hair) is the scene's again, for good. The median also holds the person where
they stood most of the time, which need not be the first frame's pose (on the capture:
leaning, a leg stretched back), and where the person stands on that ghost later, the
frame matches it: the person's skin against the ghost's skin. So ``person`` also finds
the ghost by colour (background.colour_ghost: the background's pixels near the person
whose colour the first frame says is the person's, in the parts that touch the person's
widened silhouette) and there tells foreground by the frame's colour alone, P(person |
colour) from the first frame's colours inside the model's silhouette against the scene's
around it (held pixels still read 1). ``background`` takes the estimate as it is (the
thesis). It changes nothing for a background image of the empty scene (a sequence's
bgImage, the node's ``backgrounds``).

Assumed: a person who stays in place (a treadmill, a balance test), colours of the
person that the scene around them does not share (by colour, a shirt the colour of the
wall is scene), the light of the first frame, and an estimate that stays on the person
(an estimate that loses a limb releases the ghost under it, and that limb's pixels read
as before). Where the person walks off, the pixels held at the start (also the person's
colours that match the scene there, which the median cannot tell from a ghost;
docs/experiments/ghosts.md, *The ghost held as the person*) pull a weak estimate back to
them, and an estimate that stays there
does not release them. So ``auto`` (the default) is decided by the offline ``track``
before its first frame: ``person`` where the person stays in place
(:func:`initialisation.stays_in_place` over frames sampled from the whole sequence, the
median's own frames) and the initial pose is given or found by the automatic start on
the still-pixel mode (an automatic start on the median is drawn onto its ghost: its
silhouette would hold the wrong pixels), else ``background``. A tracker
told ``auto`` and nothing more (the node) takes it as ``background``.
"""

# metres: an initial pose's lower ankle this far from its height over z = 0 stands on
# another floor (GroundContact)
FLOOR_TOLERANCE = 0.03
PRIORS = ("ground", "arms")  # the priors log_likelihood adds to the merged measurements


@dataclass(frozen=True)
class GroundContact:
    """The ground contact prior.

    A walking person stands on the floor: the lower ankle stays at a height h over it.
    The log-prior of a state is -(z_ankle - h)^2 / (2 sigma^2) for the lower of the two
    ankles (the calves' far ends).  h is ``ANKLE_HEIGHT`` of stature (0.039, Winter's
    anthropometry: the ankle joint's height over the sole) over the calibration's z = 0,
    unless the initial pose's lower ankle stands more than ``FLOOR_TOLERANCE`` off that
    height: then the floor is where the initial pose stands, and h is that ankle's
    height.  A treadmill's belt, a stage or a calibration board laid on the floor put
    the sole centimetres above or below z = 0, and a prior that pulls the stance ankle
    down to z = 0 straightens its knee; within the tolerance, the initial pose's own
    error (a keypoint's, a hand-made pose's) and the ankle's anatomical spread say
    nothing about the floor.  The automatic start gives its hull's floor instead
    (:attr:`~body_tracker.initialisation.AutoInit.ground_height`).

    Assumed: one foot is on the floor in the initial pose and every later frame (walking,
    standing; not a jump, stairs or a person lying down), and the floor is level.
    """

    calves: tuple  # limb indices of the two calves
    height: float  # metres: the lower ankle's z
    sigma: float

    @classmethod
    def of(cls, model, sigma: float, state: np.ndarray | None = None, height=None):
        """The prior of ``model``, its height from ``state`` (the initial pose) or given.

        ``height``: the lower ankle's z (another pass of the same person on the same
        floor); else the lower ankle of ``state`` where it is more than
        ``FLOOR_TOLERANCE`` off the height over z = 0.
        """
        calves = tuple(i for i, n in enumerate(model.limb_names) if n.endswith("_calf"))
        if not (0 < sigma < np.inf) or len(calves) != 2 or "z" not in model.dof_names:
            return None
        if height is None:
            height = ANKLE_HEIGHT * model.shape.stature
            if state is not None:
                geom = model.limb_geometry(np.asarray(state, dtype=float)[None])
                ankle = float(np.min(geom.end[0, list(calves), 2]))
                if abs(ankle - height) > FLOOR_TOLERANCE:
                    height = ankle
        return cls(calves, float(height), float(sigma))

    def log_prior(self, geom) -> np.ndarray:
        low = np.min(geom.end[:, list(self.calves), 2], axis=1)
        z = (low - self.height) / self.sigma
        return -0.5 * z * z


@dataclass(frozen=True)
class ArmPosture:
    """A walking person's arms swing in opposition about the pose they hang in.

    The log-prior of a state is -sum_k (w_k . phi - c_k)^2 / (2 sigma_k^2) over terms k:
    each arm angle about its initial value (the two shoulders' flexions about their
    initial mean, the arms' common swing centre), sigma = ``arm_sigma``; and the sum of
    the two shoulders' flexions about its initial value, sigma = ``arm_sigma`` / 2 (as
    one arm swings forward the other swings back).  Without it an arm that the images
    barely constrain (one seen against the torso or towards an occluder, one fabric over
    upper arm and forearm) drifts as the prior's random walk takes it, swings forward
    where it swings back, or folds its forearm up to the elbow's limit
    (docs/experiments/stress.md, *The robust settings on the stress suite*, has the figures).

    Assumed: walking, arms hanging and swinging (not reaching, waving or carrying).
    """

    weights: np.ndarray  # (K, D)
    centre: np.ndarray  # (K,)
    sigma: np.ndarray  # (K,)

    @classmethod
    def of(cls, model, initial_state: np.ndarray, sigma: float):
        names = model.dof_names
        arm = [
            i
            for i, n in enumerate(names)
            if n.startswith(("right_shoulder", "left_shoulder", "right_elbow", "left_elbow"))
        ]
        if not (0 < sigma < np.inf) or not arm:
            return None
        s0 = np.asarray(initial_state, float)
        flex = [names.index(f"{side}_shoulder_flexion") for side in ("right", "left")]
        rows, centre, sig = [], [], []
        for i in arm:
            w = np.zeros(model.dim)
            w[i] = 1.0
            rows.append(w)
            centre.append(s0[flex].mean() if i in flex else s0[i])
            sig.append(sigma)
        w = np.zeros(model.dim)
        w[flex] = 1.0
        rows.append(w)
        centre.append(s0[flex].sum())
        sig.append(sigma / 2)
        return cls(np.array(rows), np.array(centre), np.array(sig))

    def log_prior(self, states: np.ndarray) -> np.ndarray:
        z = (states @ self.weights.T - self.centre) / self.sigma
        return -0.5 * np.sum(z * z, axis=1)
