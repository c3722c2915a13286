# SPDX-License-Identifier: BSD-3-Clause
"""Chapter 4 of the thesis rerun: ``body-tracker experiments thesis``.

Sigelman's Chapter 4 (sections 4.1-4.5, Figures 4.1-4.8) tracked one MoBo walk with the
filter of Chapters 1-3 and judged the results by eye.  :func:`run_thesis` repeats each
experiment on a sequence with a reference pose (the embedded synthetic walk that
:func:`body_tracker.synth.synthesize` renders, or a MoBo sequence or import given with
``--sequence``) twice: with the thesis's own settings where it states them
(:data:`THESIS_SETTINGS`: one layer, static limb weights, the thesis's mapping, joint
ranges and pure diffusion, each section's particles, cameras and measurements) and with
today's defaults (the schema's, :mod:`body_tracker.settings`, with only what the
experiment varies set).  Each run is the forward pass of a
:class:`~body_tracker.tracker.Tracker` (the filter that ``body-tracker track`` and the
tracker node drive) started at the reference's first frame, and is scored against the
reference with :func:`body_tracker.evaluation.evaluate` (frames after the first) and by
the particle distribution's health (:mod:`body_tracker.diagnostics`: the sorted
cumulative weight curve of §4.2.1, its area and the effective sample size).

The experiments (:data:`SECTIONS`):

- 4.1: one calf (``single_limb``) in one camera, the top particles drawn over frames;
- 4.2: lambda swept per measurement, one measurement at a time (Figures 4.1-4.4), and
  the lambda the thesis's own rule picks (:func:`pick_lambda`);
- 4.3: each camera alone against all of them (Figures 4.5-4.7);
- 4.4: every combination of one to four measurements (Figure 4.8);
- 4.5: the lower body with and without the torso and head (4.5.1, "modulo arms"), the
  thesis's full body (the 16-DOF ``walking`` model of Table 1.1) and the project's
  ``full`` model (4.5.2).

Three checks say why the thesis settings differ where they do: the prior check (with
4.4: the thesis's diffusion at today's positional sigma, :data:`PRIOR_CHECK`), the ground
check (with 4.2: background and template alone with today's ground contact prior,
:data:`GROUND_CHECK`) and the weights check (with 4.5: the torso and head with equal
static limb weights, :data:`WEIGHTS_CHECK`).

It writes to ``--out``: ``report.md`` (a table per figure, the thesis's claim beside
ours and one line on where they agree or differ), ``runs.csv`` (one row per run),
``frames.csv`` (per frame), ``curves.csv`` (the cumulative weight curves),
``image_errors.csv`` (per camera, pixels), ``picks.csv`` (the lambda picks),
``run.json`` (the setup) and the pictures under ``thesis/`` (OpenCV only).
:func:`rewrite_report` writes ``report.md`` again from those files.
"""

from __future__ import annotations

import csv
from dataclasses import dataclass, field
import datetime
from itertools import combinations
import json
import math
import os
from pathlib import Path
import platform
import subprocess
import sys
import time
from typing import Any

import cv2
import numpy as np

from .body import JOINT_NAMES
from .calibration import load_calibration
from .camera import Camera
from .diagnostics import eccentricity_area, eccentricity_curve, effective_sample_size
from .errors import InputError
from .evaluation import evaluate
from .joints import JointTrack, check_pose, read_joints
from .measurements import THESIS_MEASUREMENTS
from .mobo import MoboSequence, read_image
from .projection import project_limbs
from .tracker import Tracker, TrackerConfig, config_from

SECTIONS = ("4.1", "4.2", "4.3", "4.4", "4.5")
SETTINGS_SETS = ("thesis", "defaults")
# The thesis's own settings where it states them (Chapters 1-4); every other setting
# keeps today's default.  The thesis's filter is plain CONDENSATION (§1.5: one layer,
# multinomial resampling every frame, pure Gaussian diffusion with the angular and the
# positional variances apart, §4.1 footnote 1), its mapping the plain Gaussian (§3.1),
# its limb weights Tables 3.2/3.3 merged with the view weights (§3.2.1), its images as
# they are, its "best" particle the estimate shown (§3.2.3), and nothing it lacks: no
# ground contact, arm posture, loss recovery, limb search, tempering, islands, adaptive
# noise or spine.
THESIS_SETTINGS: dict[str, Any] = {
    "layers": 1,
    "resampling": "multinomial",
    "ess_threshold": 1.0,
    "static_weights": True,
    "view_weights": True,
    "outlier_z": math.inf,
    "joint_limits": "thesis",
    "velocity": 0.0,
    "neck_sigma": 0.08,
    "adapt_gain": 0.0,
    "exposure": "thesis",
    "ghost": "background",
    "ground_sigma": 0.0,
    "arm_sigma": 0.0,
    "recovery": False,
    "limb_search": "off",
    "temper": 1.0,
    "target_ess": 0.0,
    "islands": 1,
    "spine": False,
    "estimate": "best",
}
# The thesis states no positional variance for its diffusion.  Its MoBo subject walks on
# a treadmill, the pelvis nearly still; the embedded walker crosses the room at about
# 33 mm a frame, which pure diffusion at today's 0.02 m per frame cannot follow (the
# prior check, PRIOR_CHECK, measures it): the thesis settings diffuse the position by
# twice that, the speed's order
THESIS_POSITION_SIGMA = 0.04
# §4.1: "the prior had to be adjusted slightly for this test, as there was insufficient
# variance in the prior for the positional velocity" (the knee, the single limb's root,
# moves faster than the pelvis); the thesis gives no figure: 1.5 times the thesis
# settings' own
POSITION_SIGMA_4_1 = 0.06
# the prior check (run with 4.4): the thesis settings' edge + background run again with
# today's positional sigma, and with it and today's damped constant velocity
PRIOR_CHECK = {
    "sigma 0.02": (("position_sigma", 0.02),),
    "sigma 0.02, velocity 0.5": (("position_sigma", 0.02), ("velocity", 0.5)),
}
# the ground check (run with 4.2): background and template alone with the thesis settings
# and, added, today's ground contact prior (the lower ankle held near the floor), each at
# the thesis's lambda
GROUND_CHECK = (("ground_sigma", 0.05),)
# the weights check (run with 4.5): the lower body with torso and head, the thesis settings
# with today's equal static limb weights instead of Tables 3.2/3.3's (the head 19)
WEIGHTS_CHECK = (("static_weights", False),)
# the lambdas each thesis section swept (§4.2.2-4.2.5) and the one it chose
LAMBDAS = {
    "edge": (0.6, 0.7, 0.8, 0.9, 0.95),
    "ridge": (0.6, 0.7, 0.8, 0.9, 0.95),
    "background": (0.3, 0.4, 0.5, 0.6, 0.8),
    "template": (0.3, 0.4, 0.5, 0.6, 0.7),
}
THESIS_LAMBDA = {"edge": 0.9, "ridge": 0.9, "background": 0.45, "template": 0.45}
# particles per experiment: the thesis's counts (§4.1 150, §4.2 and §4.3 1000, §4.4 500;
# §4.5.1 states none: §4.4's; §4.5.2 12000, "5000 worked nearly as well": 2000 here, to
# fit the run's time), for both settings sets
PARTICLES = {"4.1": 150, "4.2": 1000, "4.3": 1000, "4.4": 500, "4.5.1": 500, "4.5.2": 2000}
SEEDS = (0, 1)  # tracker seeds of a run (each experiment once per seed)
QUICK_SEEDS = (0,)
QUICK_FRAMES = 5  # --quick: frames of the sequence (the first is the given pose)
QUICK_PARTICLES = 60  # --quick: at most this many particles per run
EMBEDDED_SEED = 1  # the embedded default sequence (body-tracker synth's and demo's seed)
EMBEDDED_FRAMES = 60
SUBJECT, WALK = "04002", "slowWalk"  # the embedded sequence's names
FIGURES_DIR = "thesis"  # the pictures' folder inside --out (and beside docs/experiments/thesis.md)
LEGS = ("pelvis", "right_hip", "right_knee", "right_ankle", "left_hip", "left_knee", "left_ankle")
TORSO_HEAD = ("thorax", "head")
ARMS = tuple(n for n in JOINT_NAMES if n.split("_")[-1] in ("shoulder", "elbow", "wrist"))
LOST_MM = 100.0  # a frame this far off (legs) is off the person; a run off to its end is lost
PICK_SHARE, PICK_MM = 0.10, 5.0  # pick_lambda's tolerance: 10 % of the best, at least 5 mm
# where the stored cumulative weight curves are sampled: every 2 % of the particles, and
# every 0.2 % over the top tenth, where eccentric curves rise (the magnified plot)
CURVE_X = np.unique(np.concatenate([np.linspace(0.0, 0.9, 46), np.linspace(0.9, 1.0, 51)]))
CURVE_POINTS = len(CURVE_X)
FRAME_CACHE_BYTES = 700 * 2**20  # decoded frames kept in memory up to this size
SHORT = {"edge": "E", "ridge": "R", "background": "B", "template": "T", "coverage": "C"}

RUN_COLUMNS = (
    "key",
    "section",
    "figure",
    "settings",
    "label",
    "model",
    "legs_only",
    "measurements",
    "cameras",
    "particles",
    "layers",
    "lambda_measurement",
    "lambda",
    "seed",
    "frames",
    "error_mm",
    "median_mm",
    "max_frame_mm",
    "legs_mm",
    "torso_head_mm",
    "arms_mm",
    "mean_state_mm",
    "best_state_mm",
    "pelvis_height_bias_mm",
    "frames_over_100mm",
    "lost_at",
    "eccentricity_area",
    "ess_fraction",
    "other_leg_share",
    "seconds",
    "cpu_seconds",
)
FRAME_COLUMNS = (
    "key",
    "seed",
    "frame",
    "error_mm",
    "legs_mm",
    "ess_fraction",
    "eccentricity_area",
    "other_leg_share",
)
CURVE_COLUMNS = ("key", "seed", "curve", "x", "y")
IMAGE_COLUMNS = ("key", "seed", "camera", "image_error_px")
PICK_COLUMNS = (
    "settings",
    "measurement",
    "lambdas",
    "errors_mm",
    "picked",
    "picked_mm",
    "best_lambda",
    "best_mm",
    "thesis_choice",
    "agrees",
)
SERIES = FRAME_COLUMNS[3:]  # the per-frame series of a run


# -- the sequence ---------------------------------------------------------------------------


@dataclass
class SequenceData:
    """A sequence with its calibration, reference joints and backgrounds, ready to track."""

    name: str
    root: Path
    subject: str
    walk: str
    cameras: list[Camera]
    truth: JointTrack
    frames: int  # frames used (0 .. frames-1; frame 0 is the given pose)
    backgrounds: list[np.ndarray]
    estimated: list[bool]  # per camera: background estimated from the frames
    ghost: str  # today's default ``ghost: auto`` decided for this sequence
    synthetic: bool
    notes: list[str] = field(default_factory=list)
    _seq: MoboSequence | None = None
    _cache: dict[int, list[np.ndarray]] = field(default_factory=dict)
    _cache_all: bool = True

    def frame(self, k: int) -> list[np.ndarray]:
        """Frame ``k`` of every camera (BGR), decoded once where memory allows."""
        if k in self._cache:
            return self._cache[k]
        assert self._seq is not None
        images = self._seq.frame(k)
        if self._cache_all:
            self._cache[k] = images
        return images

    def initial(self) -> np.ndarray:
        """The reference's pose at frame 0: the given initial pose of every run."""
        try:
            row = self.truth.row(0)
        except KeyError:
            raise InputError(
                f"{self.root}: the reference joints have no row for frame 0"
            ) from None
        return check_pose(row, f"{self.root} reference frame 0")


def embedded_sequence(out: Path, frames: int, progress: bool = True) -> Path:
    """The embedded synthetic walk rendered into ``out/sequence`` (reused when current)."""
    from .mobo import remove_sequence
    from .synth import RENDERER_VERSION, synthesize

    data = out / "sequence"
    stamp = data / "synth.json"
    wanted = {"frames": frames, "seed": EMBEDDED_SEED, "renderer": RENDERER_VERSION}
    if stamp.is_file() and json.loads(stamp.read_text()) == wanted:
        return data
    if data.is_dir():
        remove_sequence(data)
    if progress:
        print(f"rendering the embedded sequence ({frames} frames) into {data}", file=sys.stderr)
    synthesize(data, frames=frames, seed=EMBEDDED_SEED, subject=SUBJECT, walk=WALK)
    stamp.write_text(json.dumps(wanted))
    return data


def _only_dir(parent: Path, what: str, skip: tuple = ()) -> str:
    names = sorted(p.name for p in parent.iterdir() if p.is_dir() and p.name not in skip)
    if len(names) != 1:
        found = ", ".join(names) if names else "none"
        raise InputError(f"{parent}: expected one {what} directory, found {found} (give --{what})")
    return names[0]


def open_sequence(
    root: Path,
    frames: int | None,
    subject: str | None = None,
    walk: str | None = None,
    synthetic: bool = False,
    progress: bool = True,
) -> SequenceData:
    """A MoBo sequence or import: ``calibration.yaml``, the frames, the reference joints.

    The reference is ``ground_truth.csv`` (a synthetic sequence) or ``joints.csv`` (an
    import's keypoints).  A camera without a bgImage gets the temporal median of its
    frames (as ``body-tracker track`` does where the initial pose is given).
    """
    from .background import estimate_from_frames

    root = Path(root)
    if not root.is_dir():
        raise InputError(f"--sequence {root}: not a directory")
    calib_path = root / "calibration.yaml"
    if not calib_path.is_file():
        raise InputError(f"--sequence {root}: has no calibration.yaml")
    truth_path = next(
        (root / n for n in ("ground_truth.csv", "joints.csv") if (root / n).is_file()), None
    )
    if truth_path is None:
        raise InputError(
            f"--sequence {root}: has no ground_truth.csv or joints.csv (the reference)"
        )
    jpg = root / "moboJpg"
    if not jpg.is_dir():
        raise InputError(f"--sequence {root}: has no moboJpg directory (a MoBo sequence)")
    subject = subject or _only_dir(jpg, "subject")
    if not (jpg / subject).is_dir():
        raise InputError(f"--subject {subject}: {jpg / subject} does not exist")
    walk = walk or _only_dir(jpg / subject, "walk", skip=("bgImage",))
    calib = load_calibration(calib_path)
    names = list(calib.cameras)
    cameras = calib.select(names)
    seq = MoboSequence(root, subject, walk, names)
    used = len(seq) if frames is None else min(frames, len(seq))
    if used < 2:
        raise InputError(f"--sequence {root}: needs at least 2 frames, has {len(seq)}")
    truth = read_joints(truth_path)
    data = SequenceData(
        name=root.name,
        root=root,
        subject=subject,
        walk=walk,
        cameras=cameras,
        truth=truth,
        frames=used,
        backgrounds=[],
        estimated=[],
        ghost="background",
        synthetic=synthetic,
        _seq=seq,
    )
    h, w = cameras[0].height, cameras[0].width
    data._cache_all = used * len(cameras) * h * w * 3 <= FRAME_CACHE_BYTES
    data.initial()  # refuse a reference without frame 0 before any work
    for ci, cam in enumerate(names):
        bg = seq.background(cam)
        if bg is None:
            bg = estimate_from_frames(_CameraFrames(seq, ci), "median")
            data.notes.append(f"{cam}: no bgImage, the temporal median of its frames")
        data.backgrounds.append(bg)
        data.estimated.append(seq.background(cam) is None)
    if any(data.estimated):
        data.ghost = _decided_ghost(data)
        data.notes.append(f"today's ghost: auto decided as {data.ghost} (offline track's rule)")
    if progress:
        print(
            f"sequence {root}: {len(names)} cameras, {used} of {len(seq)} frames, "
            f"reference {truth_path.name}",
            file=sys.stderr,
        )
    return data


class _CameraFrames:
    """One camera's frames as a lazy sequence (for the temporal median)."""

    def __init__(self, seq: MoboSequence, ci: int):
        self.seq, self.ci = seq, ci

    def __len__(self) -> int:
        return len(self.seq)

    def __getitem__(self, k: int) -> np.ndarray:
        return read_image(self.seq.frame_files(k)[self.ci])


def _decided_ghost(data: SequenceData) -> str:
    """``ghost: auto`` as ``body-tracker track`` decides it for a given initial pose."""
    from .background import sample_frames
    from .initialisation import STAY_FRAMES, person_stays
    from .settings import default

    assert data._seq is not None
    later = [k for k in sample_frames(len(data._seq), STAY_FRAMES) if k != 0]
    stays, _ = person_stays(
        data.cameras,
        data._seq.frame(0),
        [data._seq.frame(k) for k in later],
        data.backgrounds,
        default("background_threshold"),
    )
    return "person" if stays else "background"


# -- one run ------------------------------------------------------------------------------


@dataclass(frozen=True)
class Spec:
    """One experiment's run, before its seed: what is tracked and with which settings."""

    key: str
    section: str
    figure: str
    settings: str  # "thesis" or "defaults"
    label: str
    model: str
    measurements: tuple
    cameras: tuple  # indices into the sequence's cameras
    particles: int
    legs_only: bool = False
    lam: tuple = ()  # (measurement, lambda) swept, or ()
    values: tuple = ()  # further (setting, value) pairs
    top_k: int = 10
    keep: tuple = ()  # frames whose top particles are kept for a picture
    short: str = ""  # the label in pictures (default: label)

    def config(self, seed: int, data: SequenceData) -> TrackerConfig:
        values: dict[str, Any] = {}
        if self.settings == "thesis":
            values.update(THESIS_SETTINGS, position_sigma=THESIS_POSITION_SIGMA)
        if self.settings == "defaults" and any(data.estimated[i] for i in self.cameras):
            values["ghost"] = data.ghost
        values.update(
            model=self.model,
            measurements=list(self.measurements),
            particles=self.particles,
            seed=seed,
            top_k=self.top_k,
        )
        if self.legs_only:
            values["legs_only"] = True
        if self.lam:
            values[f"lambda_{self.lam[0]}"] = float(self.lam[1])
        values.update(dict(self.values))
        return config_from(values)


@dataclass
class Result:
    """One run's scores: the runs.csv row, the per-frame series, the curves, the views."""

    summary: dict
    series: dict  # name -> (F,) over the frames tracked, frame 0 first
    curves: dict  # "first" (frame 1) and "mean" (frames 1..) -> (CURVE_POINTS,)
    image_px: dict  # camera name -> mean image error of the estimate's joints, pixels
    extras: dict = field(default_factory=dict)  # pictures' material (not written)


def _masked(joints: np.ndarray, names) -> np.ndarray:
    keep = np.array([n in names for n in JOINT_NAMES])
    out = joints.copy()
    out[:, ~keep] = np.nan
    return out


def _mm(result: np.ndarray, truth: np.ndarray, frames: np.ndarray) -> tuple[float, np.ndarray]:
    """HumanEva mean (mm) and per-frame errors of joints (F, 15, 3) against truth rows."""
    ev = evaluate(JointTrack(frames, result), JointTrack(frames, truth))
    per = np.array([ev.per_frame_mm.get(int(f), np.nan) for f in frames])
    return ev.mean_mm, per


def _image_error(cam: Camera, est: np.ndarray, truth: np.ndarray) -> float:
    """Mean pixel distance of the joints known in both and in front of ``cam``."""
    e, t = est.reshape(-1, 3), truth.reshape(-1, 3)
    ok = np.all(np.isfinite(e), axis=1) & np.all(np.isfinite(t), axis=1)
    if not ok.any():
        return float("nan")
    e, t = e[ok], t[ok]
    front = (cam.depth(e) > 0) & (cam.depth(t) > 0)
    if not front.any():
        return float("nan")
    return float(np.mean(np.linalg.norm(cam.project(e[front]) - cam.project(t[front]), axis=1)))


def _other_leg_share(cam: Camera, model, states: np.ndarray, truth: np.ndarray) -> float:
    """Share of ``states`` (single limb) whose calf lies nearer the left calf in the image.

    The calf's two ends (knee, ankle) against the reference's right and left calf, mean
    pixel distance, in camera ``cam`` (the one the limb is tracked in).
    """
    ji = [JOINT_NAMES.index(n) for n in ("right_knee", "right_ankle")]
    jl = [JOINT_NAMES.index(n) for n in ("left_knee", "left_ankle")]
    ends = model.joint_positions(states)[:, ji]  # (K, 2, 3)
    px = cam.project(ends.reshape(-1, 3)).reshape(len(states), 2, 2)
    right = cam.project(truth[ji])
    left = cam.project(truth[jl])
    d_right = np.linalg.norm(px - right[None], axis=2).mean(axis=1)
    d_left = np.linalg.norm(px - left[None], axis=2).mean(axis=1)
    return float(np.mean(d_left < d_right))


def _lost_at(frames: np.ndarray, errors: np.ndarray) -> int | None:
    """First frame from which every later frame is over LOST_MM (None: not lost at the end)."""
    over = errors > LOST_MM
    if not over.size or not over[-1]:
        return None
    k = len(over) - 1
    while k > 0 and over[k - 1]:
        k -= 1
    return int(frames[k])


def track_run(spec: Spec, seed: int, data: SequenceData) -> Result:
    """Track ``data`` with ``spec`` and ``seed`` and score it (see the module docstring)."""
    cfg = spec.config(seed, data)
    cams = [data.cameras[i] for i in spec.cameras]
    needs = any(m in ("background", "coverage") for m in cfg.measurements)
    bgs = [data.backgrounds[i] for i in spec.cameras] if needs else None
    wall0, cpu0 = time.perf_counter(), time.process_time()
    tracker = Tracker(
        cfg,
        cams,
        data.initial(),
        bgs,
        estimated=[data.estimated[i] for i in spec.cameras],
    )
    n = data.frames
    frames = np.arange(n)
    published = np.full((n, len(JOINT_NAMES), 3), np.nan)
    means, bests = published.copy(), published.copy()
    ess, ecc = np.full(n, np.nan), np.full(n, np.nan)
    other = np.full(n, np.nan)
    first_curve = np.full(CURVE_POINTS, np.nan)
    curve_sum = np.zeros(CURVE_POINTS)
    kept: dict[int, tuple[np.ndarray, np.ndarray]] = {}
    for k in range(n):
        images = data.frame(k)
        est = tracker.step([images[i] for i in spec.cameras])
        published[k] = est.joints
        both = tracker.model.joint_positions(np.stack([est.mean, est.best]))
        means[k], bests[k] = both[0], both[1]
        if spec.model == "single_limb":
            other[k] = _other_leg_share(cams[0], tracker.model, est.top_states, data.truth.row(k))
        if k in spec.keep:
            kept[k] = (est.top_states.copy(), est.best.copy())
        if k == 0:
            continue
        w = est.weights
        ess[k] = effective_sample_size(w) / w.size
        ecc[k] = eccentricity_area(w)
        cx, cy = eccentricity_curve(w)
        y = np.interp(CURVE_X, cx, cy)
        curve_sum += y
        if k == 1:
            first_curve = y
    seconds = time.perf_counter() - wall0
    cpu = time.process_time() - cpu0
    truth = np.stack([data.truth.row(int(k)) for k in frames])
    scored = frames[1:]
    error, per = _mm(published[1:], truth[1:], scored)
    legs, legs_per = _mm(_masked(published[1:], LEGS), truth[1:], scored)
    mean_mm, _ = _mm(means[1:], truth[1:], scored)
    best_mm, _ = _mm(bests[1:], truth[1:], scored)
    ev = evaluate(JointTrack(scored, published[1:]), JointTrack(scored, truth[1:]))

    def part(names) -> float:
        v = [ev.per_joint_mm[j] for j in names if j in ev.per_joint_mm]
        return float(np.mean(v)) if v else float("nan")

    pelvis = JOINT_NAMES.index("pelvis")
    dz = published[1:, pelvis, 2] - truth[1:, pelvis, 2]
    bias = float(np.mean(dz[np.isfinite(dz)]) * 1000.0) if np.isfinite(dz).any() else math.nan
    lost = _lost_at(scored, legs_per)
    summary = {
        "key": spec.key,
        "section": spec.section,
        "figure": spec.figure,
        "settings": spec.settings,
        "label": spec.label,
        "model": spec.model + (" (legs only)" if spec.legs_only else ""),
        "legs_only": int(spec.legs_only),
        "measurements": "+".join(spec.measurements),
        "cameras": "+".join(data.cameras[i].name for i in spec.cameras),
        "particles": cfg.effective_particles,
        "layers": cfg.layers,
        "lambda_measurement": spec.lam[0] if spec.lam else "",
        "lambda": spec.lam[1] if spec.lam else "",
        "seed": seed,
        "frames": int(len(scored)),
        "error_mm": error,
        "median_mm": float(np.nanmedian(per)),
        "max_frame_mm": float(np.nanmax(per)),
        "legs_mm": legs,
        "torso_head_mm": part(TORSO_HEAD),
        "arms_mm": part(ARMS),
        "mean_state_mm": mean_mm,
        "best_state_mm": best_mm,
        "pelvis_height_bias_mm": bias,
        "frames_over_100mm": float(np.mean(legs_per > LOST_MM)),
        "lost_at": "" if lost is None else lost,
        "eccentricity_area": float(np.nanmean(ecc)),
        "ess_fraction": float(np.nanmean(ess)),
        "other_leg_share": float(np.nanmean(other)) if np.isfinite(other).any() else "",
        "seconds": seconds,
        "cpu_seconds": cpu,
    }
    image_px = {cam.name: _image_error(cam, published[1:], truth[1:]) for cam in data.cameras}
    return Result(
        summary=summary,
        series={
            "frame": frames.astype(float),
            "error_mm": np.concatenate([[np.nan], per]),
            "legs_mm": np.concatenate([[np.nan], legs_per]),
            "ess_fraction": ess,
            "eccentricity_area": ecc,
            "other_leg_share": other,
        },
        curves={"first": first_curve, "mean": curve_sum / max(n - 1, 1)},
        image_px=image_px,
        extras={"kept": kept, "model": tracker.model, "joints": published, "cameras": cams},
    )


# -- the experiments ----------------------------------------------------------------------


@dataclass
class Plan:
    """What a run of the chapter tracks: the sections, counts and seeds."""

    sections: tuple
    seeds: tuple
    frames: int
    model: str  # the body model of 4.2-4.4
    particles: int | None  # every run's particles (None: PARTICLES, capped by --quick)
    quick: bool

    def count(self, experiment: str) -> int:
        if self.particles is not None:
            return self.particles
        n = PARTICLES[experiment]
        return min(n, QUICK_PARTICLES) if self.quick else n


def _combo_label(ms) -> str:
    return "+".join(SHORT[m] for m in ms)


def specs(plan: Plan, data: SequenceData) -> list[Spec]:
    """Every run of the plan, section by section, thesis settings first."""
    out: list[Spec] = []
    all_cams = tuple(range(len(data.cameras)))
    model = plan.model
    for st in SETTINGS_SETS:
        legs = st == "thesis" and model == "lower_body"  # §4.2-4.4 track the legs alone
        if "4.1" in plan.sections:
            picks = tuple(int(v) for v in np.linspace(0, plan.frames - 1, 6).round())
            out.append(
                Spec(
                    key=f"4.1/{st}",
                    section="4.1",
                    figure="Section 4.1 image arrays",
                    settings=st,
                    label="one calf, camera 1, edge+background",
                    model="single_limb",
                    measurements=("edge", "background"),
                    cameras=(0,),
                    particles=plan.count("4.1"),
                    values=(("position_sigma", POSITION_SIGMA_4_1),) if st == "thesis" else (),
                    top_k=min(75, plan.count("4.1")),
                    keep=picks if st == "thesis" else (),
                )
            )
        if "4.2" in plan.sections:
            for fig, m in enumerate(THESIS_MEASUREMENTS, start=1):
                for lam in LAMBDAS[m]:
                    out.append(
                        Spec(
                            key=f"4.2/{st}/{m}/{lam:g}",
                            section="4.2",
                            figure=f"Figure 4.{fig}",
                            settings=st,
                            label=f"{m} lambda {lam:g}",
                            model=model,
                            measurements=(m,),
                            cameras=all_cams,
                            particles=plan.count("4.2"),
                            legs_only=legs,
                            lam=(m, lam),
                        )
                    )
        if "4.2" in plan.sections and st == "thesis":
            for m in ("background", "template"):
                out.append(
                    Spec(
                        key=f"ground/{st}/{m}",
                        section="4.2",
                        figure="(the ground check)",
                        settings=st,
                        label=f"{m} lambda {THESIS_LAMBDA[m]:g}, with ground contact",
                        model=model,
                        measurements=(m,),
                        cameras=all_cams,
                        particles=plan.count("4.2"),
                        legs_only=legs,
                        values=GROUND_CHECK,
                    )
                )
        if "4.3" in plan.sections:
            for ci in all_cams:
                figure = f"Figure 4.{5 + ci}" if ci < 3 else "(no figure)"
                out.append(
                    Spec(
                        key=f"4.3/{st}/camera{ci + 1}",
                        section="4.3",
                        figure=figure,
                        settings=st,
                        label=f"camera {ci + 1} ({data.cameras[ci].name}) alone",
                        short=f"camera {ci + 1} alone",
                        model=model,
                        measurements=("edge", "background"),
                        cameras=(ci,),
                        particles=plan.count("4.3"),
                        legs_only=legs,
                    )
                )
            out.append(
                Spec(
                    key=f"4.3/{st}/all",
                    section="4.3",
                    figure="Section 4.3 (against 4.4)",
                    settings=st,
                    label=f"all {len(all_cams)} cameras",
                    short="all cameras",
                    model=model,
                    measurements=("edge", "background"),
                    cameras=all_cams,
                    particles=plan.count("4.3"),
                    legs_only=legs,
                )
            )
        if "4.4" in plan.sections:
            for size in range(1, 5):
                for ms in combinations(THESIS_MEASUREMENTS, size):
                    out.append(
                        Spec(
                            key=f"4.4/{st}/{_combo_label(ms)}",
                            section="4.4",
                            figure="Figure 4.8",
                            settings=st,
                            label=_combo_label(ms),
                            model=model,
                            measurements=tuple(ms),
                            cameras=all_cams,
                            particles=plan.count("4.4"),
                            legs_only=legs,
                        )
                    )
            for name, vals in PRIOR_CHECK.items() if st == "thesis" else ():
                out.append(
                    Spec(
                        key=f"prior/{st}/{name}",
                        section="4.4",
                        figure="(the prior check)",
                        settings=st,
                        label=f"E+B, {name}",
                        model=model,
                        measurements=("edge", "background"),
                        cameras=all_cams,
                        particles=plan.count("4.4"),
                        legs_only=legs,
                        values=vals,
                    )
                )
        if "4.5" in plan.sections:
            for legs_alone in (True, False):
                out.append(
                    Spec(
                        key=f"4.5.1/{st}/{'legs' if legs_alone else 'torso'}",
                        section="4.5",
                        figure="Section 4.5.1 image arrays",
                        settings=st,
                        label="lower body, legs alone"
                        if legs_alone
                        else "lower body with torso and head (modulo arms)",
                        model="lower_body",
                        measurements=("edge", "background"),
                        cameras=all_cams,
                        particles=plan.count("4.5.1"),
                        short="legs alone" if legs_alone else "legs+torso+head",
                        legs_only=legs_alone,
                    )
                )
            if st == "thesis":
                out.append(
                    Spec(
                        key=f"weights/{st}/torso",
                        section="4.5",
                        figure="(the weights check)",
                        settings=st,
                        label="lower body with torso and head, equal static weights",
                        model="lower_body",
                        measurements=("edge", "background"),
                        cameras=all_cams,
                        particles=plan.count("4.5.1"),
                        values=WEIGHTS_CHECK,
                    )
                )
            for body in ("walking", "full"):
                ms = THESIS_MEASUREMENTS if st == "thesis" else ()
                out.append(
                    Spec(
                        key=f"4.5.2/{st}/{body}",
                        section="4.5",
                        figure="Section 4.5.2",
                        settings=st,
                        label="full body, Table 1.1's 16 DOF (walking)"
                        if body == "walking"
                        else "full model, 26 DOF (full)",
                        model=body,
                        short="walking, 16 DOF" if body == "walking" else "full, 26 DOF",
                        measurements=tuple(ms),
                        cameras=all_cams,
                        particles=plan.count("4.5.2"),
                    )
                )
    return out


# -- the command ---------------------------------------------------------------------------


@dataclass
class ThesisJob:
    out: Path
    sequence: Path | None = None  # a MoBo sequence or import; None: the embedded walk
    quick: bool = False
    seeds: tuple | None = None  # tracker seeds (default SEEDS; --quick QUICK_SEEDS)
    frames: int | None = None  # frames of the sequence used (default: all; --quick 5)
    particles: int | None = None  # every run's particles (default: per experiment)
    model: str = "lower_body"  # the body model of 4.2-4.4
    sections: tuple = SECTIONS
    subject: str | None = None
    walk: str | None = None
    progress: bool = True


@dataclass
class ThesisSummary:
    out: Path
    runs: int
    seconds: float
    cpu_seconds: float
    report: Path


def _check_job(job: ThesisJob) -> None:
    from .body import MODEL_NAMES
    from .paths import check_output_dir

    unknown = [s for s in job.sections if s not in SECTIONS]
    if unknown or not job.sections:
        raise InputError(
            f"--sections {','.join(job.sections)}: expected some of {', '.join(SECTIONS)}"
        )
    if job.seeds is not None and not job.seeds:
        raise InputError("--seeds: give at least one seed")
    seeds = _seeds(job)
    if any(not 0 <= s <= 2**31 - 1 for s in seeds):
        raise InputError(f"--seeds {' '.join(map(str, seeds))}: each in [0, 2147483647]")
    if len(set(seeds)) != len(seeds):
        raise InputError(f"--seeds {' '.join(map(str, seeds))}: a seed given twice")
    if job.model not in MODEL_NAMES or job.model == "single_limb":
        raise InputError(f"--model {job.model}: expected lower_body, walking or full")
    if job.frames is not None and job.frames < 2:
        raise InputError(f"--frames {job.frames}: at least 2 (the first is the given pose)")
    if job.particles is not None and job.particles < 1:
        raise InputError(f"--particles {job.particles}: at least 1")
    protected = {"--sequence": job.sequence} if job.sequence is not None else None
    check_output_dir(job.out, "--out", protected_dirs=protected)
    if job.sequence is not None and Path(job.out).resolve() == Path(job.sequence).resolve():
        raise InputError(f"--out {job.out}: is the --sequence directory")


def run_thesis(job: ThesisJob) -> ThesisSummary:
    """Rerun Chapter 4 (see the module docstring) and write the report into ``job.out``."""
    _check_job(job)
    wall0, cpu0 = time.perf_counter(), time.process_time()
    out = Path(job.out)
    out.mkdir(parents=True, exist_ok=True)
    if job.sequence is None:
        frames = job.frames or (QUICK_FRAMES if job.quick else EMBEDDED_FRAMES)
        root = embedded_sequence(out, frames, job.progress)
        data = open_sequence(root, frames, SUBJECT, WALK, synthetic=True, progress=job.progress)
        data.name = "embedded"
    else:
        frames = job.frames or (QUICK_FRAMES if job.quick else 0) or None  # type: ignore[assignment]
        data = open_sequence(
            Path(job.sequence), frames, job.subject, job.walk, progress=job.progress
        )
    plan = Plan(
        sections=tuple(s for s in SECTIONS if s in job.sections),
        seeds=_seeds(job),
        frames=data.frames,
        model=job.model,
        particles=job.particles,
        quick=job.quick,
    )
    todo = specs(plan, data)
    figures = out / FIGURES_DIR
    figures.mkdir(exist_ok=True)
    prefix = "" if data.synthetic else f"{_slug(data.name)}_"
    results: list[Result] = []
    total = len(todo) * len(plan.seeds)
    for spec in todo:
        for seed in plan.seeds:
            r = track_run(spec, seed, data)
            if seed == plan.seeds[0]:
                _keep_pictures(spec, r, data)
            r.extras = {k: v for k, v in r.extras.items() if k in ("kept", "views")}
            results.append(r)
            if job.progress:
                s = r.summary
                print(
                    f"[{len(results)}/{total}] {spec.key} seed {seed}: "
                    f"legs {s['legs_mm']:.1f} mm, eccentricity {s['eccentricity_area']:.3f}, "
                    f"{s['seconds']:.1f} s",
                    file=sys.stderr,
                )
    meta: dict[str, Any] = {
        "date": datetime.date.today().isoformat(),
        "commit": _commit(),
        "sequence": str(data.root) if not data.synthetic else "embedded",
        "sequence_name": data.name,
        "synthetic": data.synthetic,
        "cameras": [c.name for c in data.cameras],
        "frames": data.frames,
        "seeds": list(plan.seeds),
        "sections": list(plan.sections),
        "model": plan.model,
        "particles": {k: plan.count(k) for k in PARTICLES},
        "quick": plan.quick,
        "notes": data.notes,
        "ghost": data.ghost,
        "picture_prefix": prefix,
        "setup": _setup(),
        "command": "body-tracker experiments thesis " + " ".join(_argv(job)),
        "runs": len(results),
        "pelvis_mm_per_frame": _pelvis_speed(data),
        "walk_angles": _walk_angles(data),
    }
    _write_csvs(out, results)
    _write_pictures(out, prefix, results, plan)
    meta["seconds"] = time.perf_counter() - wall0
    meta["cpu_seconds"] = time.process_time() - cpu0
    (out / "run.json").write_text(json.dumps(meta, indent=2) + "\n")
    report = rewrite_report(out)
    return ThesisSummary(out, len(results), meta["seconds"], meta["cpu_seconds"], report)


def _pelvis_speed(data: SequenceData) -> float:
    """The reference's mean pelvis travel per frame over the frames used, mm."""
    i = JOINT_NAMES.index("pelvis")
    p = np.array([data.truth.row(k)[i] for k in range(data.frames) if k in data.truth.frames])
    d = np.linalg.norm(np.diff(p, axis=0), axis=1) if len(p) > 1 else np.zeros(0)
    return float(np.mean(d[np.isfinite(d)]) * 1000.0) if np.isfinite(d).any() else math.nan


def _walk_angles(data: SequenceData) -> dict[str, float]:
    """Per camera: degrees between the pelvis's travel and the camera's line of sight.

    0 is walking straight towards or away from the camera (the motion along its optical
    axis, the thesis's camera 3), 90 across its view.
    """
    i = JOINT_NAMES.index("pelvis")
    p = np.array([data.truth.row(k)[i] for k in range(data.frames) if k in data.truth.frames])
    if len(p) < 2 or not np.all(np.isfinite(p[[0, -1]])):
        return {}
    travel = p[-1] - p[0]
    if np.linalg.norm(travel) < WALK_M:  # no walk (a person who stays, balances, turns)
        return {}
    travel = travel / np.linalg.norm(travel)
    mid = p[len(p) // 2]
    return {
        cam.name: float(
            np.degrees(np.arccos(min(1.0, abs(float(cam.view_vectors(mid) @ travel)))))
        )
        for cam in data.cameras
    }


def _argv(job: ThesisJob) -> list[str]:
    args = ["--out", str(job.out)]
    if job.sequence is not None:
        args += ["--sequence", str(job.sequence)]
    if job.quick:
        args.append("--quick")
    if job.seeds is not None:
        args += ["--seeds", *map(str, job.seeds)]
    if job.frames is not None:
        args += ["--frames", str(job.frames)]
    if job.particles is not None:
        args += ["--particles", str(job.particles)]
    if job.model != "lower_body":
        args += ["--model", job.model]
    if tuple(job.sections) != SECTIONS:
        args += ["--sections", ",".join(job.sections)]
    return args


def _seeds(job: ThesisJob) -> tuple:
    if job.seeds is not None:
        return tuple(job.seeds)
    return QUICK_SEEDS if job.quick else SEEDS


def _slug(name: str) -> str:
    return "".join(c if c.isalnum() else "_" for c in name) or "sequence"


def _commit() -> str:
    here = Path(__file__).resolve().parent
    try:
        head = subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"],
            cwd=here,
            capture_output=True,
            text=True,
            timeout=10,
        )
        if head.returncode != 0:
            return "unknown (not a git checkout)"
        dirty = subprocess.run(
            ["git", "status", "--porcelain", "--untracked-files=no"],
            cwd=here,
            capture_output=True,
            text=True,
            timeout=10,
        )
        note = " with uncommitted changes" if dirty.stdout.strip() else ""
        return head.stdout.strip() + note
    except (OSError, subprocess.SubprocessError):
        return "unknown (git not available)"


def _setup() -> dict:
    import numba

    from .kernels import set_threads

    return {
        "cores": os.cpu_count(),
        "threads": set_threads(0),
        "python": platform.python_version(),
        "numpy": np.__version__,
        "opencv": cv2.__version__,
        "numba": numba.__version__,
        "platform": platform.platform(terse=True),
        "nice": os.nice(0),
    }


# -- files -------------------------------------------------------------------------------


def _fmt(v: Any) -> str:
    if isinstance(v, float):
        if not math.isfinite(v):
            return "" if math.isnan(v) else str(v)
        return f"{v:.6g}"
    return str(v)


def _write_table(path: Path, columns, rows) -> None:
    with path.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(columns)
        for row in rows:
            w.writerow([_fmt(row.get(c, "")) for c in columns])


def _write_csvs(out: Path, results: list[Result]) -> None:
    _write_table(out / "runs.csv", RUN_COLUMNS, [r.summary for r in results])
    frames, curves, images = [], [], []
    for r in results:
        key, seed = r.summary["key"], r.summary["seed"]
        for i in range(len(r.series["frame"])):
            row = {"key": key, "seed": seed, "frame": int(r.series["frame"][i])}
            row.update({s: float(r.series[s][i]) for s in SERIES})
            frames.append(row)
        xs = CURVE_X
        for name, ys in r.curves.items():
            curves += [
                {"key": key, "seed": seed, "curve": name, "x": float(x), "y": float(y)}
                for x, y in zip(xs, ys)
            ]
        images += [
            {"key": key, "seed": seed, "camera": c, "image_error_px": v}
            for c, v in r.image_px.items()
        ]
    _write_table(out / "frames.csv", FRAME_COLUMNS, frames)
    _write_table(out / "curves.csv", CURVE_COLUMNS, curves)
    _write_table(out / "image_errors.csv", IMAGE_COLUMNS, images)


def _number(text: str) -> float:
    try:
        return float(text)
    except ValueError:
        return float("nan")


@dataclass
class Row:
    """A run's scores averaged over its seeds (the report's unit)."""

    key: str
    info: dict  # the runs.csv fields of the first seed (text) ...
    values: dict  # ... and the numeric fields averaged over the seeds
    per_seed: dict  # numeric field -> [value per seed]
    series: dict  # name -> (F,) averaged over the seeds
    curves: dict  # name -> (CURVE_POINTS,)
    image_px: dict  # camera -> pixels

    def v(self, name: str) -> float:
        return float(self.values.get(name, float("nan")))


NUMERIC = (
    "particles",
    "layers",
    "lambda",
    "frames",
    "error_mm",
    "median_mm",
    "max_frame_mm",
    "legs_mm",
    "torso_head_mm",
    "arms_mm",
    "mean_state_mm",
    "best_state_mm",
    "pelvis_height_bias_mm",
    "frames_over_100mm",
    "eccentricity_area",
    "ess_fraction",
    "other_leg_share",
    "seconds",
    "cpu_seconds",
)


def load_rows(out: Path) -> dict[str, Row]:
    """The runs written into ``out`` (runs.csv, frames.csv, ...), seeds averaged, by key."""
    out = Path(out)

    def read(name: str) -> list[dict]:
        path = out / name
        if not path.is_file():
            raise InputError(f"{path}: missing (not the output of experiments thesis?)")
        with path.open(newline="") as fh:
            return list(csv.DictReader(fh))

    runs = read("runs.csv")
    by_key: dict[str, list[dict]] = {}
    for r in runs:
        by_key.setdefault(r["key"], []).append(r)
    series: dict[tuple, dict[str, list]] = {}
    for r in read("frames.csv"):
        d = series.setdefault((r["key"], r["seed"]), {s: [] for s in ("frame", *SERIES)})
        for s in ("frame", *SERIES):
            d[s].append(_number(r[s]))
    curves: dict[tuple, dict[str, list]] = {}
    for r in read("curves.csv"):
        curves.setdefault((r["key"], r["seed"]), {}).setdefault(r["curve"], []).append(
            _number(r["y"])
        )
    images: dict[str, dict[str, list]] = {}
    for r in read("image_errors.csv"):
        images.setdefault(r["key"], {}).setdefault(r["camera"], []).append(
            _number(r["image_error_px"])
        )
    rows = {}
    for key, seeds in by_key.items():
        per_seed = {f: [_number(s[f]) for s in seeds] for f in NUMERIC}
        lost = [s["lost_at"] for s in seeds]
        values = {f: _nanmean(v) for f, v in per_seed.items()}
        info = dict(seeds[0])
        info["lost_at"] = ",".join(x if x else "-" for x in lost)
        info["seeds"] = ",".join(s["seed"] for s in seeds)
        ss = [series[(key, s["seed"])] for s in seeds if (key, s["seed"]) in series]
        cs = [curves[(key, s["seed"])] for s in seeds if (key, s["seed"]) in curves]
        rows[key] = Row(
            key=key,
            info=info,
            values=values,
            per_seed=per_seed,
            series={
                n: _nanmean_arrays([np.array(x[n]) for x in ss]) for n in (ss[0] if ss else {})
            },
            curves={
                n: _nanmean_arrays([np.array(x[n]) for x in cs if n in x])
                for n in (cs[0] if cs else {})
            },
            image_px={c: _nanmean(v) for c, v in images.get(key, {}).items()},
        )
    return rows


def _nanmean(values) -> float:
    a = np.asarray(values, float)
    return float(np.mean(a[np.isfinite(a)])) if np.isfinite(a).any() else float("nan")


def _nanmean_arrays(arrays: list[np.ndarray]) -> np.ndarray:
    if not arrays:
        return np.zeros(0)
    n = min(len(a) for a in arrays)
    stack = np.stack([a[:n] for a in arrays])
    finite = np.isfinite(stack)
    total = np.where(finite, stack, 0.0).sum(axis=0)
    count = finite.sum(axis=0)
    return np.where(count > 0, total / np.maximum(count, 1), np.nan)


# -- lambda picks ---------------------------------------------------------------------------


def pick_lambda(lambdas, errors) -> tuple[float, float]:
    """The thesis's rule (§4.2): the smallest lambda that tracks about as well as the best.

    "We require that lambda be large enough for roughly optimal tracking results ...
    given the above precondition, we require that lambda be as small as possible."
    Roughly optimal: within PICK_SHARE of the best error, and at least PICK_MM.
    Returns (picked lambda, the best lambda); NaN errors never qualify.
    """
    lam = np.asarray(lambdas, float)
    err = np.asarray(errors, float)
    ok = np.isfinite(err)
    if not ok.any():
        return float("nan"), float("nan")
    best = float(np.min(err[ok]))
    tolerance = max(PICK_SHARE * best, PICK_MM)
    good = ok & (err <= best + tolerance)
    return float(np.min(lam[good])), float(lam[ok][np.argmin(err[ok])])


def _agrees(measurement: str, picked: float) -> bool:
    """Whether a pick from the swept grid agrees with the thesis's choice.

    The thesis chose 0.45 for background and template, between its grid's 0.4 and
    0.5: either neighbour agrees.
    """
    choice = THESIS_LAMBDA[measurement]
    grid = np.array(LAMBDAS[measurement])
    if choice in grid:
        return bool(np.isclose(picked, choice))
    lower, upper = grid[grid < choice].max(), grid[grid > choice].min()
    return bool(np.isclose(picked, lower) or np.isclose(picked, upper))


def lambda_picks(rows: dict[str, Row]) -> list[dict]:
    """One pick per settings set and measurement swept (the legs' mean error)."""
    picks = []
    for st in SETTINGS_SETS:
        for m in THESIS_MEASUREMENTS:
            found = [(lam, rows.get(f"4.2/{st}/{m}/{lam:g}")) for lam in LAMBDAS[m]]
            have = [(lam, r) for lam, r in found if r is not None]
            if not have:
                continue
            lams = [lam for lam, _ in have]
            errs = [r.v("legs_mm") for _, r in have]
            picked, best = pick_lambda(lams, errs)
            by = dict(zip(lams, errs))
            picks.append(
                {
                    "settings": st,
                    "measurement": m,
                    "lambdas": ";".join(f"{v:g}" for v in lams),
                    "errors_mm": ";".join(f"{e:.1f}" for e in errs),
                    "picked": picked,
                    "picked_mm": by.get(picked, float("nan")),
                    "best_lambda": best,
                    "best_mm": by.get(best, float("nan")),
                    "thesis_choice": THESIS_LAMBDA[m],
                    "agrees": int(_agrees(m, picked)) if math.isfinite(picked) else "",
                }
            )
    return picks


# -- pictures ------------------------------------------------------------------------------

# BGR, each channel on the 8-level grid the charts are saved on (_snapped)
PALETTE = (
    (219, 109, 0),
    (0, 146, 255),
    (36, 146, 36),
    (36, 36, 219),
    (146, 73, 146),
    (109, 109, 109),
    (182, 146, 0),
    (0, 73, 146),
)
_FONT = cv2.FONT_HERSHEY_SIMPLEX


def _nice_step(span: float, ticks: int = 5) -> float:
    raw = max(span, 1e-9) / ticks
    mag = 10 ** math.floor(math.log10(raw))
    for m in (1, 2, 5, 10):
        if raw <= m * mag:
            return float(m * mag)
    return float(10 * mag)


def line_chart(
    series: list[tuple[str, np.ndarray, np.ndarray]],
    title: str,
    xlabel: str,
    ylabel: str,
    xlim: tuple[float, float] | None = None,
    ylim: tuple[float, float] | None = None,
    size: tuple[int, int] = (380, 250),
    diagonal: bool = False,
) -> np.ndarray:
    """A line chart (BGR image) of (label, x, y) series; values outside ``ylim`` clipped."""
    w, h = size
    img = np.full((h, w, 3), 255, np.uint8)
    left, right, top, bottom = 48, 10, 24, 34
    xs = [x[np.isfinite(y)] for _, x, y in series if np.isfinite(y).any()]
    ys = [y[np.isfinite(y)] for _, _, y in series if np.isfinite(y).any()]
    if xlim is None:
        xlim = (min(float(x.min()) for x in xs), max(float(x.max()) for x in xs)) if xs else (0, 1)
    if ylim is None:
        ylim = (0.0, max(float(y.max()) for y in ys) * 1.05 if ys else 1.0)
    x0, x1 = xlim
    y0, y1 = ylim
    if x1 <= x0:
        x1 = x0 + 1
    if y1 <= y0:
        y1 = y0 + 1

    def px(x, y):
        u = left + (np.asarray(x, float) - x0) / (x1 - x0) * (w - left - right)
        v = (
            h
            - bottom
            - (np.clip(np.asarray(y, float), y0, y1) - y0) / (y1 - y0) * (h - top - bottom)
        )
        return u, v

    cv2.rectangle(img, (left, top), (w - right, h - bottom), (0, 0, 0), 1)
    for axis, (a, b) in (("x", (x0, x1)), ("y", (y0, y1))):
        step = _nice_step(b - a)
        t = math.ceil(a / step - 1e-9) * step
        while t <= b + 1e-9:
            label = f"{t:g}" if abs(t) >= 1e-9 else "0"
            if axis == "x":
                u, _ = px(t, y0)
                cv2.line(img, (int(u), h - bottom), (int(u), h - bottom + 3), (0, 0, 0), 1)
                cv2.putText(img, label, (int(u) - 8, h - bottom + 14), _FONT, 0.33, (0, 0, 0), 1)
            else:
                _, v = px(x0, t)
                cv2.line(img, (left - 3, int(v)), (left, int(v)), (0, 0, 0), 1)
                cv2.line(img, (left + 1, int(v)), (w - right - 1, int(v)), (235, 235, 235), 1)
                cv2.putText(img, label, (4, int(v) + 4), _FONT, 0.33, (0, 0, 0), 1)
            t += step
    if diagonal:
        (ua, ub), (va, vb) = px([x0, x1], [y0, y1])
        cv2.line(img, (int(ua), int(va)), (int(ub), int(vb)), (190, 190, 190), 1)
    for i, (label, x, y) in enumerate(series):
        colour = PALETTE[i % len(PALETTE)]
        ok = np.isfinite(y) & (np.asarray(x) >= x0) & (np.asarray(x) <= x1)
        if ok.sum() >= 2:
            u, v = px(np.asarray(x)[ok], y[ok])
            pts = np.stack([u, v], axis=1).round().astype(np.int32)
            cv2.polylines(img, [pts], False, colour, 1)
        cv2.putText(img, label, (left + 6, top + 13 + 12 * i), _FONT, 0.36, colour, 1)
    cv2.putText(img, title, (left, 16), _FONT, 0.42, (0, 0, 0), 1)
    cv2.putText(img, xlabel, (w // 2 - 4 * len(xlabel), h - 6), _FONT, 0.35, (0, 0, 0), 1)
    cv2.putText(img, ylabel, (4, top - 6), _FONT, 0.33, (60, 60, 60), 1)
    return img


def bar_chart(
    labels: list[str],
    groups: dict[str, np.ndarray],
    title: str,
    ylabel: str,
    size: tuple[int, int] = (640, 240),
    ylim: tuple[float, float] | None = None,
) -> np.ndarray:
    """Grouped bars (BGR image): one bar per group and label, values clipped to ``ylim``."""
    w, h = size
    img = np.full((h, w, 3), 255, np.uint8)
    left, right, top, bottom = 48, 10, 24, 30
    allv = np.concatenate([v[np.isfinite(v)] for v in groups.values()] or [np.zeros(1)])
    y0, y1 = ylim if ylim is not None else (0.0, float(allv.max()) * 1.08 if allv.size else 1.0)
    if y1 <= y0:
        y1 = y0 + 1
    cv2.rectangle(img, (left, top), (w - right, h - bottom), (0, 0, 0), 1)
    step = _nice_step(y1 - y0)
    t = math.ceil(y0 / step) * step
    while t <= y1 + 1e-9:
        v = int(h - bottom - (t - y0) / (y1 - y0) * (h - top - bottom))
        cv2.line(img, (left + 1, v), (w - right - 1, v), (235, 235, 235), 1)
        cv2.putText(img, f"{t:g}", (4, v + 4), _FONT, 0.33, (0, 0, 0), 1)
        t += step
    n, g = len(labels), len(groups)
    slot = (w - left - right) / max(n, 1)
    bw = max(2, int(slot * 0.8 / max(g, 1)))
    for gi, (name, vals) in enumerate(groups.items()):
        colour = PALETTE[gi % len(PALETTE)]
        for i, val in enumerate(vals):
            if not math.isfinite(val):
                continue
            u = int(left + i * slot + slot * 0.1 + gi * bw)
            v = int(h - bottom - (min(max(val, y0), y1) - y0) / (y1 - y0) * (h - top - bottom))
            cv2.rectangle(img, (u, v), (u + bw - 1, h - bottom - 1), colour, -1)
        cv2.putText(img, name, (w - right - 150, top + 13 + 12 * gi), _FONT, 0.36, colour, 1)
    for i, label in enumerate(labels):
        u = int(left + i * slot + slot / 2 - 3.5 * len(label))
        cv2.putText(img, label, (u, h - bottom + 13), _FONT, 0.32, (0, 0, 0), 1)
    cv2.putText(img, title, (left, 16), _FONT, 0.42, (0, 0, 0), 1)
    cv2.putText(img, ylabel, (4, top - 6), _FONT, 0.33, (60, 60, 60), 1)
    return img


def _grid(rows: list[list[np.ndarray]], pad: int = 4) -> np.ndarray:
    """Pictures in rows, each row laid out on its own, left-aligned on white."""
    lines = []
    for r in rows:
        h = max(p.shape[0] for p in r)
        w = sum(p.shape[1] for p in r) + pad * (len(r) - 1)
        line = np.full((h, w, 3), 255, np.uint8)
        x = 0
        for p in r:
            line[: p.shape[0], x : x + p.shape[1]] = p
            x += p.shape[1] + pad
        lines.append(line)
    width = max(line.shape[1] for line in lines)
    height = sum(line.shape[0] for line in lines) + pad * (len(lines) - 1)
    out = np.full((height, width, 3), 255, np.uint8)
    y = 0
    for line in lines:
        out[y : y + line.shape[0], : line.shape[1]] = line
        y += line.shape[0] + pad
    return out


def _snapped(img: np.ndarray, levels: int = 8) -> np.ndarray:
    """A chart's colours snapped to ``levels`` per channel, white and black kept (small PNGs)."""
    unit = 255.0 / (levels - 1)
    return np.clip(np.round(img / unit) * unit, 0, 255).astype(np.uint8)


def _snapped_grid(rows: list[list[np.ndarray]]) -> np.ndarray:
    return _snapped(_grid(rows))


def _save(path: Path, img: np.ndarray) -> None:
    if not cv2.imwrite(str(path), img, [cv2.IMWRITE_PNG_COMPRESSION, 9]):
        raise InputError(f"{path}: cannot write the picture")


def _posterised(img: np.ndarray, levels: int = 16) -> np.ndarray:
    """A picture with fewer levels per channel (the PNGs stay small)."""
    step = 256 // levels
    return (img // step * step + step // 2).astype(np.uint8)


def _grey(img: np.ndarray) -> np.ndarray:
    """A camera image in grey, lightly blurred: the drawings on it keep their colour."""
    g = cv2.GaussianBlur(cv2.cvtColor(img, cv2.COLOR_BGR2GRAY), (3, 3), 0)
    return cv2.cvtColor(g, cv2.COLOR_GRAY2BGR)


def _rank_colour(f: float) -> tuple[int, int, int]:
    """Green (most likely) through orange to red (least), as in the thesis's §4.1."""
    return (0, int(220 * (1 - f) + 60 * f), int(60 + 195 * f))


def _cloud_tile(image, model, cam: Camera, states, best, box, height: int) -> np.ndarray:
    """The top particles' limbs (ranked, best last) and the best one drawn on ``image``."""
    out = _grey(image)
    proj = project_limbs(cam, model.limb_geometry(np.concatenate([states, best[None]])))
    n = proj.normal
    a, b = proj.start_px, proj.end_px
    h0, h1 = proj.half0[..., None], proj.half1[..., None]
    quads = np.stack([a + h0 * n, b + h1 * n, b - h1 * n, a - h0 * n], axis=2)  # (K+1, L, 4, 2)
    finite = np.all(np.isfinite(quads), axis=(1, 2, 3))
    quads = np.where(finite[:, None, None, None], quads, 0.0).round().astype(np.int32)
    k = len(states)
    bands = 6
    rank_band = np.minimum((np.arange(k) * bands) // max(k, 1), bands - 1)
    for band in range(bands - 1, -1, -1):  # worst first, so the likely ones are on top
        chosen = (rank_band == band) & finite[:k]
        if chosen.any():
            polys = list(quads[:k][chosen].reshape(-1, 4, 2))
            cv2.polylines(out, polys, True, _rank_colour(band / max(bands - 1, 1)), 1)
    if finite[k]:
        fill = out.copy()
        for quad in quads[k]:
            cv2.fillConvexPoly(fill, quad, (200, 90, 20))
        out = cv2.addWeighted(fill, 0.5, out, 0.5, 0.0)
        cv2.polylines(out, list(quads[k]), True, (0, 140, 255), 2)
    x0, y0, x1, y1 = box
    tile = out[y0:y1, x0:x1]
    width = max(1, int(round(tile.shape[1] * height / max(tile.shape[0], 1))))
    return _posterised(cv2.resize(tile, (width, height), interpolation=cv2.INTER_AREA))


def _legs_box(cam: Camera, joints: np.ndarray, shape) -> tuple[int, int, int, int]:
    """A box round the projected legs of every given pose (K, 15, 3), inside the image."""
    names = ("pelvis", "right_knee", "right_ankle", "left_knee", "left_ankle")
    pts = joints[:, [JOINT_NAMES.index(n) for n in names]].reshape(-1, 3)
    pts = pts[np.all(np.isfinite(pts), axis=1)]
    p = cam.project(pts)
    (u0, v0), (u1, v1) = p.min(axis=0), p.max(axis=0)
    side = max(u1 - u0, v1 - v0) * 1.15 + 20
    cu, cv_ = (u0 + u1) / 2, (v0 + v1) / 2
    hgt, wid = shape[:2]
    x0 = int(np.clip(cu - side * 0.4, 0, wid - 2))
    x1 = int(np.clip(cu + side * 0.4, x0 + 2, wid))
    y0 = int(np.clip(cv_ - side / 2, 0, hgt - 2))
    y1 = int(np.clip(cv_ + side / 2, y0 + 2, hgt))
    return x0, y0, x1, y1


def _label(img: np.ndarray, text: str) -> np.ndarray:
    out = np.ascontiguousarray(img.copy())
    cv2.putText(out, text, (4, 14), _FONT, 0.4, (0, 0, 0), 3, cv2.LINE_AA)
    cv2.putText(out, text, (4, 14), _FONT, 0.4, (255, 255, 255), 1, cv2.LINE_AA)
    return out


def _strip(text: str, width: int, height: int = 18) -> np.ndarray:
    img = np.full((height, width, 3), 255, np.uint8)
    cv2.putText(img, text, (4, height - 5), _FONT, 0.4, (0, 0, 0), 1)
    return img


def _keep_pictures(spec: Spec, r: Result, data: SequenceData) -> None:
    """Turn a run's kept states into the pictures' material (first seed only)."""
    kept = r.extras.get("kept") or {}
    model = r.extras["model"]
    if kept:
        cam = data.cameras[spec.cameras[0]]
        truth = np.stack([data.truth.row(k) for k in kept])
        box = _legs_box(cam, truth, (cam.height, cam.width))
        tiles = {}
        for count in (75, 10):
            row = []
            for k, (states, best) in kept.items():
                img = data.frame(k)[spec.cameras[0]]
                tile = _cloud_tile(img, model, cam, states[:count], best, box, 150)
                row.append(_label(tile, f"frame {k}"))
            tiles[count] = row
        r.extras["kept"] = tiles
    if spec.section in ("4.3", "4.5"):
        k = data.frames - 1
        joints = r.extras["joints"][k]
        view = _views_row(data.frame(k), data.cameras, joints, data.truth.row(k), 150)
        short = "thesis" if spec.settings == "thesis" else "today"
        text = f"{short}: {spec.short or spec.label}, frame {k}"
        r.extras["views"] = (text, view)


def _by_key(results: list[Result], key: str) -> Result | None:
    return next((r for r in results if r.summary["key"] == key), None)


def _write_pictures(out: Path, prefix: str, results: list[Result], plan: Plan) -> None:
    rows = _rows_from_results(results)
    d = out / FIGURES_DIR
    if "4.1" in plan.sections:
        r = _by_key(results, "4.1/thesis")
        if r is not None and r.extras.get("kept"):
            tiles = r.extras["kept"]
            width = sum(t.shape[1] for t in tiles[75]) + 4 * (len(tiles[75]) - 1)
            _save(
                d / f"{prefix}section4_1_particles.png",
                _grid(
                    [
                        [_strip("n = 75 most probable particles (thesis settings)", width)],
                        tiles[75],
                        [_strip("n = 10 most probable particles", width)],
                        tiles[10],
                    ]
                ),
            )
        panels = []
        for st in SETTINGS_SETS:
            row = rows.get(f"4.1/{st}")
            if row is not None:
                panels.append(_error_chart([("calf", row)], f"4.1 {st}: knee+ankle error"))
        if panels:
            _save(d / f"{prefix}section4_1_error.png", _snapped(_grid([panels])))
    if "4.2" in plan.sections:
        for fig, m in enumerate(THESIS_MEASUREMENTS, start=1):
            grid = []
            for st in SETTINGS_SETS:
                runs = [
                    (f"{lam:g}", rows[f"4.2/{st}/{m}/{lam:g}"])
                    for lam in LAMBDAS[m]
                    if f"4.2/{st}/{m}/{lam:g}" in rows
                ]
                if runs:
                    grid.append(
                        [
                            _error_chart(runs, f"{st}: {m}, legs error by lambda"),
                            _curve_chart(runs, f"{st}: cumulative weight (mean over frames)"),
                        ]
                    )
            if grid:
                _save(d / f"{prefix}figure4_{fig}_{m}.png", _snapped(_grid(grid)))
    if "4.3" in plan.sections:
        grid = []
        for st in SETTINGS_SETS:
            runs = [
                (row.info["label"].split(" (")[0], row)
                for key, row in rows.items()
                if key.startswith(f"4.3/{st}/")
            ]
            if runs:
                grid.append([_error_chart(runs, f"{st}: legs error, one camera or all")])
        views = [
            (r.summary["label"], r.extras["views"])
            for r in results
            if r.summary["key"].startswith("4.3/thesis/") and "views" in r.extras
        ]
        if grid:
            _save(d / f"{prefix}figures4_5-4_7_cameras.png", _snapped(_grid([sum(grid, [])])))
        if views:
            _save(d / f"{prefix}figures4_5-4_7_views.png", _views_grid(views))
    if "4.4" in plan.sections:
        labels = [
            _combo_label(ms)
            for size in range(1, 5)
            for ms in combinations(THESIS_MEASUREMENTS, size)
        ]
        err = {
            st: np.array([rows[f"4.4/{st}/{lb}"].v("legs_mm") for lb in labels])
            for st in SETTINGS_SETS
            if all(f"4.4/{st}/{lb}" in rows for lb in labels)
        }
        ecc = {
            st: np.array([rows[f"4.4/{st}/{lb}"].v("eccentricity_area") for lb in labels])
            for st in err
        }
        if err:
            cap = float(np.nanmax(np.concatenate(list(err.values()))))
            _save(
                d / f"{prefix}figure4_8_combinations.png",
                _snapped_grid(
                    [
                        [
                            bar_chart(
                                labels,
                                err,
                                "legs error by measurement combination",
                                "mm",
                                ylim=(0.0, min(cap * 1.08, 400.0)),
                            )
                        ],
                        [
                            bar_chart(
                                labels,
                                ecc,
                                "eccentricity area (0.5 even, towards 0 eccentric)",
                                "area",
                                ylim=(0.0, 0.5),
                            )
                        ],
                    ]
                ),
            )
            grid = []
            for st in err:
                runs = []
                for size in range(1, 5):
                    group = [
                        rows[f"4.4/{st}/{_combo_label(ms)}"]
                        for ms in combinations(THESIS_MEASUREMENTS, size)
                    ]
                    runs.append((f"{size} measurement{'s' if size > 1 else ''}", _mean_row(group)))
                grid.append(
                    [
                        _curve_chart(runs, f"{st}: cumulative weight by count"),
                        _curve_chart(runs, f"{st}: magnified", zoom=True),
                    ]
                )
            _save(d / f"{prefix}figure4_8_curves.png", _snapped(_grid(grid)))
    if "4.5" in plan.sections:
        grid = []
        for st in SETTINGS_SETS:
            runs = [
                (row.info["label"].split(" (")[0].split(",")[0] + _short_model(row), row)
                for key, row in rows.items()
                if key.startswith(("4.5.1/" + st, "4.5.2/" + st))
            ]
            if runs:
                grid.append(
                    [_error_chart(runs, f"{st}: mean error over the model's joints", "error_mm")]
                )
        if grid:
            _save(d / f"{prefix}section4_5_error.png", _snapped(_grid([sum(grid, [])])))
        views = [
            (f"{WHO[r.summary['settings']]}, {r.summary['label']}", r.extras["views"])
            for r in results
            if r.summary["key"].startswith(("4.5.1/thesis/torso", "4.5.2/"))
            and "views" in r.extras
        ]
        if views:
            _save(d / f"{prefix}section4_5_views.png", _views_grid(views))


def _views_row(images, cameras, estimate, reference, height: int) -> np.ndarray:
    """Every camera's view of one frame, cut round the person, the skeletons drawn.

    The estimate in orange and the reference in green (:func:`plots.draw_skeletons`), on
    the image in grey; each tile ``height`` rows, 0.6 as wide, labelled with its camera.
    """
    from .plots import draw_skeletons

    tiles = []
    for i, (img, cam) in enumerate(zip(images, cameras)):
        drawn = draw_skeletons(_grey(img), cam, estimate, reference)
        pts = [
            cam.project(j[np.all(np.isfinite(j), axis=1) & (cam.depth(np.nan_to_num(j)) > 0)])
            for j in (np.asarray(estimate, float), np.asarray(reference, float))
        ]
        p = np.concatenate(
            [q for q in pts if len(q)] or [np.array([[cam.width / 2, cam.height / 2]])]
        )
        (u0, v0), (u1, v1) = p.min(axis=0), p.max(axis=0)
        h = float(np.clip(max(1.3 * (v1 - v0), 1.3 * (u1 - u0) / 0.6, 60.0), 1, cam.height))
        w = min(0.6 * h, cam.width)
        h = w / 0.6
        cu = float(np.clip((u0 + u1) / 2, w / 2, cam.width - w / 2))
        cv_ = float(np.clip((v0 + v1) / 2, h / 2, cam.height - h / 2))
        x0, y0 = max(int(cu - w / 2), 0), max(int(cv_ - h / 2), 0)
        tile = drawn[y0 : y0 + int(h), x0 : x0 + int(w)]
        tile = cv2.resize(tile, (int(0.6 * height), height), interpolation=cv2.INTER_AREA)
        tiles.append(_label(_posterised(tile, 12), f"cam {i + 1}"))
    return _grid([tiles], pad=2)


def _views_grid(views: list, per_row: int = 3) -> np.ndarray:
    """Runs' views (label, (text, picture)) in groups of ``per_row``, each titled."""
    groups = []
    for _, (text, pic) in views:
        groups.append(_grid([[_strip(text, pic.shape[1])], [pic]], pad=0))
    rows = [groups[i : i + per_row] for i in range(0, len(groups), per_row)]
    return _grid(rows, pad=6)


def _short_model(row: Row) -> str:
    legs = row.info.get("legs_only") == "1"
    return f" [{row.info['model'].split(' ')[0]}{', legs' if legs else ''}]"


def _mean_row(group: list[Row]) -> Row:
    """A row whose curves are the mean of ``group``'s (for the curves by count)."""
    curves = {n: _nanmean_arrays([r.curves[n] for r in group if n in r.curves]) for n in ("mean",)}
    return Row("mean", {}, {}, {}, {}, curves, {})


def _error_chart(runs: list[tuple[str, Row]], title: str, field_: str = "legs_mm") -> np.ndarray:
    series = [
        (label, row.series.get("frame", np.zeros(0)), row.series.get(field_, np.zeros(0)))
        for label, row in runs
    ]
    ys = np.concatenate([s[2][np.isfinite(s[2])] for s in series] or [np.zeros(1)])
    top = min(float(ys.max()) * 1.05 if ys.size else 100.0, 500.0)
    return line_chart(series, title, "frame", "mm", ylim=(0.0, max(top, 20.0)))


def _curve_chart(runs: list[tuple[str, Row]], title: str, zoom: bool = False) -> np.ndarray:
    xs = CURVE_X
    series = [
        (label, xs, row.curves.get("mean", np.full(CURVE_POINTS, np.nan))) for label, row in runs
    ]
    if zoom:
        return line_chart(
            series,
            title,
            "fraction of particles (sorted)",
            "weight",
            xlim=(0.9, 1.0),
            ylim=(0.0, 1.0),
            diagonal=False,
        )
    return line_chart(
        series,
        title,
        "fraction of particles (sorted)",
        "weight",
        xlim=(0.0, 1.0),
        ylim=(0.0, 1.0),
        diagonal=True,
    )


def _rows_from_results(results: list[Result]) -> dict[str, Row]:
    """The report's rows from results in memory (as :func:`load_rows` reads them)."""
    by_key: dict[str, list[Result]] = {}
    for r in results:
        by_key.setdefault(r.summary["key"], []).append(r)
    rows = {}
    for key, rs in by_key.items():
        per_seed = {f: [_number(_fmt(r.summary[f])) for r in rs] for f in NUMERIC}
        info = {k: _fmt(v) for k, v in rs[0].summary.items()}
        rows[key] = Row(
            key=key,
            info=info,
            values={f: _nanmean(v) for f, v in per_seed.items()},
            per_seed=per_seed,
            series={n: _nanmean_arrays([r.series[n] for r in rs]) for n in rs[0].series},
            curves={n: _nanmean_arrays([r.curves[n] for r in rs]) for n in rs[0].curves},
            image_px={c: _nanmean([r.image_px[c] for r in rs]) for c in rs[0].image_px},
        )
    return rows


# -- the report ------------------------------------------------------------------------------

THESIS_SAYS = {
    "4.1": (
        "150 particles, one camera, edge and background subtraction, a 90-frame sequence; "
        '"as the left leg occludes the right leg, the tracking breaks down ... By frame 10, '
        "there are highly probable particles on both legs ... the particle filter "
        'successfully track[s] both legs simultaneously"; "tracking a single calf is '
        'impractical without multiple cameras".'
    ),
    "edge": (
        '"Tracking was roughly comparable for lambda = 0.9 and 0.95, and was slightly worse '
        "when lambda = 0.8 [it] was unable to recover after frame 32 ... Tracking was "
        'ineffective for the lambda = 0.6 and 0.7 cases. Ultimately, we chose lambda = 0.9."'
    ),
    "ridge": (
        '"The tracking results are generally unimpressive for the ridge measurement, but '
        'they are more "precisely unimpressive" for lambda = {0.9, 0.95} ... the ridge '
        'response is prone to false positives ... Thus, we define lambda = 0.9."'
    ),
    "background": (
        '"For lambda > 0.5, we see an unacceptably eccentric particle set. Tracking is '
        "adequate for lambda = 0.4 and slightly more precise for lambda = 0.5. As such, we "
        'set lambda = 0.45"; Figure 4.3: "generally equivalent for lambda > 0.4".'
    ),
    "template": (
        '"The results are excellent across the board, though the posterior variance is '
        'smaller when lambda > 0.4. We thus set lambda = 0.45."'
    ),
    "4.3": (
        '1000 particles, edge and background subtraction: "the results that appear '
        "reasonable from the primary camera are less coherent from the other viewing "
        'angles"; Figure 4.6 (camera 2 alone): "by the end of the sequence, the model has '
        'veered off course with respect to cameras 1 and 3"; Figure 4.7 (camera 3 alone): '
        '"little chance of tracking the legs ... nearly all of the motion is perpendicular '
        'to the film plane. Tracking breaks down rapidly"; with all cameras (Section 4.4), '
        '"even though fewer particles were used ... there are substantial improvements".'
    ),
    "4.4": (
        '500 particles, all 3 cameras: the cumulative plots "become more eccentric as '
        'additional measurement criteria are considered", especially for dependent ones; '
        'background subtraction with template matching tracks "very good even though the '
        'posterior distribution is quite eccentric"; "the combination of all four '
        'measurement criteria performs notably worse than some of the 3-way combinations".'
    ),
    "4.5.1": (
        '"When tracking the lower body with the edge and background subtraction measurement '
        "criteria, the legs tend to creep up into the torso ... we can also stabilize the legs "
        "by adding the torso and head to the model ... increasing the parameter search space "
        'actually improves tracking results substantially."'
    ),
    "4.5.2": (
        '"we are unable to track the full-body through the entire input sequence. Tracking '
        "breaks down once the subject's left arm occludes his torso ... Even after the arms "
        "are lost, the legs, torso, and head maintain adequate tracking. These results were "
        'generated using 12000 particles, but 5000 particles worked nearly as well."'
    ),
}
WHO = {"thesis": "thesis settings", "defaults": "today's defaults"}


def _n(v: float, digits: int = 1) -> str:
    return "-" if not math.isfinite(v) else f"{v:.{digits}f}"


def _pct(v: float) -> str:
    return "-" if not math.isfinite(v) else f"{100 * v:.0f}%"


def _lost(row: Row) -> str:
    return row.info.get("lost_at", "-") or "-"


def _table(header: list[str], lines: list[list[str]]) -> list[str]:
    out = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    out += ["| " + " | ".join(cells) + " |" for cells in lines]
    return out + [""]


def _seeds_text(row: Row, name: str) -> str:
    vals = row.per_seed.get(name, [])
    if len(vals) < 2:
        return _n(row.v(name))
    return f"{_n(row.v(name))} ({' / '.join(_n(v, 0) for v in vals)})"


def rewrite_report(out: Path) -> Path:
    """Write ``out/report.md`` from the files a run left in ``out`` (run.json, the CSVs)."""
    out = Path(out)
    meta_path = out / "run.json"
    if not meta_path.is_file():
        raise InputError(f"{meta_path}: missing (not the output of experiments thesis?)")
    meta = json.loads(meta_path.read_text())
    rows = load_rows(out)
    picks = lambda_picks(rows)
    _write_table(out / "picks.csv", PICK_COLUMNS, picks)
    text = _report(meta, rows, picks, out)
    path = out / "report.md"
    path.write_text("\n".join(text).rstrip() + "\n")
    return path


def _picture(out: Path, meta: dict, name: str, alt: str) -> list[str]:
    rel = f"{FIGURES_DIR}/{meta.get('picture_prefix', '')}{name}"
    return [f"![{alt}]({rel})", ""] if (out / rel).is_file() else []


def _report(meta: dict, rows: dict[str, Row], picks: list[dict], out: Path) -> list[str]:
    cams = meta["cameras"]
    seeds = ", ".join(map(str, meta["seeds"]))
    setup = meta["setup"]
    where = (
        "the embedded synthetic walk (`body-tracker synth`, seed 1: a person walking through a "
        f"cluttered room, {len(cams)} Tsai cameras, 640x486, 30 frames/s, with ground truth)"
        if meta["synthetic"]
        else f"`{meta['sequence']}` ({len(cams)} cameras, reference joints from the sequence)"
    )
    t = [
        "# Chapter 4 of the thesis, rerun",
        "",
        "Sigelman, *Video-Based Tracking of 3D Human Motion Using Multiple Cameras* (Brown, "
        "2003), Chapter 4, sections 4.1-4.5 and Figures 4.1-4.8, repeated with this "
        "project's tracker, each experiment with the thesis's settings and with today's "
        "defaults, and scored against the reference pose (the thesis judged by eye).",
        "",
        f"- Date: {meta['date']}; commit `{meta['commit']}`.",
        f"- Command: `{meta['command']}` ({meta['runs']} runs; wall time "
        f"{meta['seconds'] / 60:.1f} min, CPU time {meta['cpu_seconds'] / 60:.1f} min).",
        f"- Machine: {setup['cores']} cores ({setup['threads']} tracker threads), "
        f"{setup['platform']}, Python {setup['python']}, numpy {setup['numpy']}, "
        f"OpenCV {setup['opencv']}, numba {setup['numba']}; niceness {setup['nice']}, "
        "the cores shared with other work (wall times are upper bounds).",
        f"- Sequence: {where}; frames 0-{meta['frames'] - 1} ({meta['frames']} frames; "
        "frame 0 is the given pose, every error is over the frames after it). Cameras in "
        "the thesis's order: "
        + ", ".join(f"camera {i + 1} = {c}" for i, c in enumerate(cams))
        + (
            " (camera 1 roughly side-on, camera 2 front-diagonal, camera 3 high and "
            "rear-diagonal, seeing the walk mostly along its optical axis as the thesis's "
            "camera 3 does)."
            if meta["synthetic"]
            else "."
        ),
        f"- Tracker seeds: {seeds}"
        + (
            " (tables give the mean over the seeds, each seed in brackets where it matters)"
            if len(meta["seeds"]) > 1
            else " (one run per row: differences of a few mm are within the spread between seeds)"
        )
        + ".",
        "- Particles per experiment (both settings sets): "
        + ", ".join(
            f"{k}: {v}"
            for k, v in meta["particles"].items()
            if k.rsplit(".", 1)[0] in meta["sections"] or k in meta["sections"]
        )
        + '. The thesis used 150 (4.1), 1000 (4.2, 4.3), 500 (4.4) and 12000 ("5000 '
        'worked nearly as well", 4.5.2).',
    ]
    if meta.get("quick"):
        t.append(
            "- **--quick**: a smoke run of a few frames and particles; the numbers mean nothing."
        )
    t += [f"- {note}." for note in _notes(meta.get("notes", []))]
    t += [
        "",
        "## The two settings sets",
        "",
        "**Thesis settings** (where the thesis states them; every other setting keeps "
        "today's default): "
        + ", ".join(f"`{k}: {_setting_text(v)}`" for k, v in THESIS_SETTINGS.items())
        + f"; `position_sigma: {THESIS_POSITION_SIGMA:g}` (the thesis states none; see the "
        f"prior check below), and for 4.1 `position_sigma: {POSITION_SIGMA_4_1:g}` (the "
        "thesis widened the positional prior for the single limb without a figure). The "
        "lower body of 4.2-4.4 is the legs alone (pelvis, thighs, calves: `legs_only`; the "
        "thesis adds the torso and head only in 4.5.1). The thesis's lambdas (edge 0.9, ridge "
        "0.9, background 0.45, template 0.45) are the defaults of both sets.",
        "",
        "**Today's defaults**: the settings schema's (`body_tracker/settings.py`: 3 "
        "annealing layers, systematic resampling, `outlier_z: 2`, equal static limb "
        "weights, anatomical joint ranges, velocity 0.5, ground contact, arm posture for "
        "the walking model, loss recovery, exposure compensation, the mean state as the "
        "estimate, and for the full model its spine, tempering and limb search), with only "
        "what the experiment varies set: the model, measurements, lambda, cameras and "
        "particles. `lower_body` keeps its torso and head. Where a row names no "
        "measurements (4.5.2) each model's default set is used.",
        "",
        "Both are the forward pass of the tracker (`body_tracker.tracker.Tracker`, as the "
        "node runs it); `body-tracker track` adds a backward pass and smoothing, not used "
        "here. Scores: **legs** = HumanEva mean error (mm) over pelvis, hips, knees and "
        "ankles (the joints every lower-body model has); **lost at** = the first frame "
        f"after which every frame's legs error stays over {LOST_MM:g} mm (- : not lost at "
        f"the end); **>{LOST_MM:g} mm** = share of frames that far off; **ecc.** = area under "
        "the sorted cumulative weight curve of §4.2.1, mean over frames (0.5 for equal "
        "weights, towards 0 as a few particles take all the weight); **ESS** = effective "
        "sample size over the particles, mean over frames. The curves drawn are the mean "
        "over frames of each frame's curve (frame 1's are in curves.csv).",
        "",
    ]
    t += _prior_check(rows, meta)
    secs = set(meta["sections"])
    if "4.1" in secs:
        t += _section_4_1(rows, meta, out)
    if "4.2" in secs:
        t += _section_4_2(rows, picks, meta, out)
    if "4.3" in secs:
        t += _section_4_3(rows, meta, out)
    if "4.4" in secs:
        t += _section_4_4(rows, meta, out)
    if "4.5" in secs:
        t += _section_4_5(rows, meta, out)
    t += [
        "## Files",
        "",
        "Beside this report the command writes `runs.csv` (one row per run and seed), "
        "`frames.csv` (per frame: errors, ESS, "
        "eccentricity), `curves.csv` (cumulative weight curves, frame 1 and the mean), "
        "`image_errors.csv` (the estimate's joints against the reference in every camera, "
        "pixels), `picks.csv` (the lambda picks), `run.json` (the setup), pictures in "
        f"`{FIGURES_DIR}/`.",
        "",
    ]
    return t


def _prior_check(rows: dict[str, Row], meta: dict) -> list[str]:
    """The table of the thesis settings' positional prior on this sequence (with 4.4)."""
    base = rows.get("4.4/thesis/E+B")
    if base is None:
        return []
    got = [(f"thesis settings (`position_sigma: {THESIS_POSITION_SIGMA:g}`)", base)]
    got += [
        (f"thesis settings, {name}", rows[f"prior/thesis/{name}"])
        for name in PRIOR_CHECK
        if f"prior/thesis/{name}" in rows
    ]
    if "4.4/defaults/E+B" in rows:
        got.append(("today's defaults", rows["4.4/defaults/E+B"]))
    lines = [
        [
            label,
            _seeds_text(r, "legs_mm"),
            _pct(r.v("frames_over_100mm")),
            _lost(r),
            _n(r.v("eccentricity_area"), 3),
            _pct(r.v("ess_fraction")),
        ]
        for label, r in got
    ]
    speed = meta.get("pelvis_mm_per_frame", float("nan"))
    t = [
        "### The prior check: the thesis's diffusion on this sequence",
        "",
        "The thesis's prior is pure Gaussian diffusion (§1.5, §4.1) with variances it does "
        "not give. The CMU MoBo subject it tracked walks on a treadmill, the pelvis nearly "
        f"still; here the reference's pelvis travels {_n(speed)} mm a frame. Edge and "
        f"background subtraction, all cameras, {meta['particles']['4.4']} particles (as "
        "4.4):",
        "",
    ]
    t += _table(["run", "legs mm", f">{LOST_MM:g} mm", "lost at", "ecc.", "ESS"], lines)
    narrow = rows.get("prior/thesis/sigma 0.02")
    if narrow is not None:
        fails = narrow.v("legs_mm") > 2 * base.v("legs_mm")
        t += [
            (
                f"With today's 0.02 m a frame the thesis's filter falls behind the walker "
                f"({_n(narrow.v('legs_mm'))} mm against {_n(base.v('legs_mm'))}): a random "
                "walk that spreads by 0.02 m a frame cannot keep up with a root that moves "
                "further than that every frame, and the pose is never re-found. So the "
                f"thesis settings here diffuse the position by {THESIS_POSITION_SIGMA:g} m "
                "a frame (the thesis tuned its prior to its sequence too, §4.1)."
                if fails
                else "Today's 0.02 m a frame does about as well here; the thesis settings "
                f"keep {THESIS_POSITION_SIGMA:g} m."
            ),
            "",
        ]
    return t


def _notes(notes: list[str]) -> list[str]:
    """The sequence's notes, cameras with the same note said once."""
    by: dict[str, list[str]] = {}
    for note in notes:
        head, sep, tail = note.partition(": ")
        if sep and head and " " not in head:
            by.setdefault(tail, []).append(head)
        else:
            by.setdefault(note, [])
    return [f"{', '.join(cams)}: {text}" if cams else text for text, cams in by.items()]


def _setting_text(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float) and math.isinf(v):
        return "inf"
    return f"{v:g}" if isinstance(v, float) else str(v)



# the columns of a row of the thesis's settings beside today's defaults (4.2, 4.4)
PAIR_HEAD = [
    f"{st}: {col}"
    if col == "legs mm"
    else col
    for st in ("thesis", "today")
    for col in ("legs mm", "lost at", "pelvis", "ecc.", "ESS")
]


def _pair_cells(th, df) -> list:
    """The cells of :data:`PAIR_HEAD` for the two settings' rows (``-`` where one is missing)."""
    cells: list = []
    for r in (th, df):
        cells += (
            [
                _seeds_text(r, "legs_mm"),
                _lost(r),
                _n(r.v("pelvis_height_bias_mm"), 0),
                _n(r.v("eccentricity_area"), 3),
                _pct(r.v("ess_fraction")),
            ]
            if r is not None
            else ["-"] * 5
        )
    return cells


def _pair(rows: dict[str, Row], key: str) -> tuple[Row | None, Row | None]:
    return rows.get(key.format(st="thesis")), rows.get(key.format(st="defaults"))


WALK_M = 0.5  # metres: the pelvis's net travel over the frames that makes a walk
ON_LIMB_PX = 20.0  # pixels: an estimate this close in the image is on the limb (a calf's width)
CREEP_MM = 50.0  # mm: a pelvis this far above the reference's has crept up into the torso


def _verdict(ok: bool, partly: bool = False) -> str:
    return "agrees" if ok else ("partly agrees" if partly else "differs")


def _section_4_1(rows: dict[str, Row], meta: dict, out: Path) -> list[str]:
    cam = meta["cameras"][0]
    t = ["## 4.1 Illustrating the particle filter (the section's image arrays)", ""]
    t += [
        f"One calf (`single_limb`, its root the knee) in camera 1 ({cam}) alone, edge and "
        f"background subtraction, {meta['particles']['4.1']} particles (the thesis: 150). "
        "Errors: the knee and ankle in 3D, and in camera 1's image (pixels); *other leg*: "
        "the share of the 10 most probable particles whose calf lies nearer the left calf "
        "than the right one in camera 1's image, mean over frames.",
        "",
    ]
    lines = []
    for st in SETTINGS_SETS:
        r = rows.get(f"4.1/{st}")
        if r is None:
            continue
        lines.append(
            [
                WHO[st],
                _seeds_text(r, "legs_mm"),
                _n(r.image_px.get(cam, float("nan"))),
                _pct(r.v("frames_over_100mm")),
                _lost(r),
                _pct(r.v("other_leg_share")),
                _n(r.v("eccentricity_area"), 3),
                _pct(r.v("ess_fraction")),
            ]
        )
    t += _table(
        [
            "settings",
            "knee+ankle mm",
            "px cam 1",
            f">{LOST_MM:g} mm",
            "lost at",
            "other leg",
            "ecc.",
            "ESS",
        ],
        lines,
    )
    t += [f"**Thesis**: {THESIS_SAYS['4.1']}", ""]
    th, df = _pair(rows, "4.1/{st}")
    if th is not None:
        share = th.v("other_leg_share")
        px = th.image_px.get(cam, float("nan"))
        in_image = px < ON_LIMB_PX
        lost3d = th.v("legs_mm") > LOST_MM
        line = (
            f"**{_verdict(share >= 0.1 and lost3d, share >= 0.1 or lost3d).capitalize()}** "
            "(thesis settings): "
            + (
                f"the cloud covers both legs, {_pct(share)} of the 10 most probable particles "
                "on the left calf in the image, as the thesis saw once the legs cross"
                if share >= 0.1
                else f"the cloud stays on the right calf ({_pct(share)} of the 10 most "
                "probable particles on the left one), unlike the thesis's both legs"
            )
            + "; "
            + (
                f"one calf in one view is impractical in 3D, as the thesis says "
                f"({_n(th.v('legs_mm'))} mm off, over {LOST_MM:g} mm in "
                f"{_pct(th.v('frames_over_100mm'))} of the frames)"
                if lost3d
                else f"the calf stays within {_n(th.v('legs_mm'))} mm in 3D, better than the "
                'thesis\'s "impractical"'
            )
            + (
                f", while in camera 1's own image it is {_n(px)} px off"
                + (" (on the limb)" if in_image else "")
                if math.isfinite(px)
                else ""
            )
            + ". Why: one view leaves the calf's depth and its turn towards the camera free "
            '(the thesis\'s "shorter" limbs turned away), and the other calf looks the same '
            "to edges and background subtraction."
        )
        t += [line, ""]
    if df is not None and th is not None:
        t += [
            f"Today's defaults: {_n(df.v('legs_mm'))} mm ({_n(df.image_px.get(cam, math.nan))} "
            f"px in camera 1) against {_n(th.v('legs_mm'))} mm with the thesis's settings: "
            "the annealing layers keep the calf on the image's limb, the depth stays free.",
            "",
        ]
    t += _picture(out, meta, "section4_1_particles.png", "top particles over frames")
    t += _picture(out, meta, "section4_1_error.png", "error over frames")
    return t


def _section_4_2(rows: dict[str, Row], picks: list[dict], meta: dict, out: Path) -> list[str]:
    t = ["## 4.2 Ideal lambda values (Figures 4.1-4.4)", ""]
    t += [
        "One measurement at a time, all cameras, "
        f"{meta['particles']['4.2']} particles (the thesis: 1000), each lambda the thesis "
        "tried. The pick follows the thesis's rule (§4.2: lambda \"large enough for roughly "
        'optimal tracking", then "as small as possible"): the smallest lambda whose legs '
        f"error is within {100 * PICK_SHARE:.0f}% (at least {PICK_MM:g} mm) of the best "
        "lambda's. *Pelvis*: the estimate's pelvis height above the reference's (mm; "
        f"over {CREEP_MM:g} mm the legs have crept up into the torso).",
        "",
    ]
    for fig, m in enumerate(THESIS_MEASUREMENTS, start=1):
        t += [f"### Figure 4.{fig}: {m}", ""]
        lines = []
        for lam in LAMBDAS[m]:
            th, df = _pair(rows, f"4.2/{{st}}/{m}/{lam:g}")
            cells = [f"{lam:g}" + (" (thesis)" if math.isclose(lam, THESIS_LAMBDA[m]) else "")]
            lines.append(cells + _pair_cells(th, df))
        t += _table(["lambda", *PAIR_HEAD], lines)
        pk = {p["settings"]: p for p in picks if p["measurement"] == m}
        t.append(f"**Thesis**: {THESIS_SAYS[m]}")
        t.append("")
        for st in SETTINGS_SETS:
            p = pk.get(st)
            if p is None:
                continue
            t.append(
                f"- Pick, {WHO[st]}: lambda {p['picked']:g} ({_n(p['picked_mm'])} mm; the "
                f"best, {p['best_lambda']:g}, {_n(p['best_mm'])} mm); the thesis chose "
                f"{THESIS_LAMBDA[m]:g}: " + ("agrees." if p["agrees"] == 1 else "differs.")
            )
        t.append("")
        t.append(_lambda_line(rows, m, pk))
        t.append("")
        t += _picture(out, meta, f"figure4_{fig}_{m}.png", f"Figure 4.{fig} rerun")
    return t


def _sweep(rows: dict[str, Row], st: str, m: str, name: str) -> np.ndarray:
    return np.array(
        [
            rows[f"4.2/{st}/{m}/{lam:g}"].v(name) if f"4.2/{st}/{m}/{lam:g}" in rows else np.nan
            for lam in LAMBDAS[m]
        ]
    )


def _flat(err: np.ndarray) -> bool:
    """Whether every lambda tracks within the pick's tolerance of the best."""
    ok = err[np.isfinite(err)]
    return bool(ok.size) and float(ok.max() - ok.min()) <= max(PICK_SHARE * ok.min(), PICK_MM)


def _lambda_line(rows: dict[str, Row], m: str, pk: dict) -> str:
    """Where the sweep of ``m`` agrees with the thesis, and why (one line).

    Agrees: the thesis's rule picks the thesis's lambda here; partly agrees: it picks
    another, but the pattern the thesis describes for ``m`` holds; differs: neither.
    """
    lam = np.array(LAMBDAS[m])
    err = _sweep(rows, "thesis", m, "legs_mm")
    ecc = _sweep(rows, "thesis", m, "eccentricity_area")
    ess = _sweep(rows, "thesis", m, "ess_fraction")
    bias = _sweep(rows, "thesis", m, "pelvis_height_bias_mm")
    today = _sweep(rows, "defaults", m, "legs_mm")
    if not np.isfinite(err).any():
        return "**Agrees or differs**: no thesis-settings runs."
    p = pk.get("thesis")
    agree = bool(p and p["agrees"] == 1)
    parts = []
    pattern = False  # the thesis's own description of this sweep holds
    if np.isfinite(ecc).all():
        falls = ecc[-1] < ecc[0]
        parts.append(
            f"the eccentricity area {'falls' if falls else 'rises'} from {ecc[0]:.3f} at "
            f"lambda {lam[0]:g} to {ecc[-1]:.3f} at {lam[-1]:g}"
            + (
                " (a high lambda's narrow mapping leaves few particles in play, §3.1.3)"
                if falls
                else " (against §3.1.3)"
            )
        )
    if m == "edge":
        low, high = float(np.nanmin(err[:2])), float(np.nanmin(err[-2:]))
        pattern = low > 1.5 * high
        parts.append(
            f"lambda 0.6-0.7 track far worse than 0.9-0.95 ({_n(low)} against {_n(high)} mm), "
            "as the thesis found"
            if pattern
            else f"lambda 0.6-0.7 are not ineffective here ({_n(low)} against {_n(high)} mm "
            "at 0.9-0.95), unlike the thesis"
        )
        r8 = rows.get("4.2/thesis/edge/0.8")
        if r8 is not None:
            lost = _lost(r8)
            parts.append(
                f"0.8 is {_n(r8.v('legs_mm'))} mm"
                + (
                    f", lost from frame {lost.replace(',', ' / ')}"
                    if any(x != "-" for x in lost.split(","))
                    else ""
                )
                + ' (the thesis: "slightly worse ... unable to recover after frame 32")'
            )
    elif m == "ridge":
        edge = _sweep(rows, "thesis", "edge", "legs_mm")
        if np.isfinite(edge).any():
            pattern = bool(np.nanmin(err) > np.nanmin(edge))
            parts.append(
                f"the ridge's best ({_n(np.nanmin(err))} mm) is "
                + ("worse" if pattern else "no worse")
                + f" than the edge's ({_n(np.nanmin(edge))} mm)"
                + (
                    ', the thesis\'s "unimpressive"'
                    if pattern
                    else ', unlike the thesis\'s "unimpressive"'
                )
            )
    elif m == "background" and np.isfinite(ecc).all():
        hi = float(np.nanmean(ecc[lam > 0.5]))
        lo = float(np.nanmean(ecc[lam <= 0.5]))
        pattern = hi < lo
        parts.append(
            f"lambda > 0.5 leave an eccentricity area of {hi:.3f} against {lo:.3f} at 0.3-0.5"
            + (" (more eccentric, as the thesis says)" if pattern else " (not more eccentric)")
        )
    elif m == "template":
        pattern = _flat(err)
        parts.append(
            'every lambda tracks alike, the thesis\'s "excellent across the board"'
            if pattern
            else f"the errors run from {_n(np.nanmin(err))} to {_n(np.nanmax(err))} mm, not "
            'the thesis\'s "excellent across the board"'
        )
    verdict = _verdict(agree, pattern)
    line = f"**{verdict.capitalize()}** (thesis settings): " + "; ".join(parts) + "."
    # why a region measurement alone differs: the legs creep up inside the silhouette
    crept = np.isfinite(bias) & (bias > CREEP_MM)
    if m in ("background", "template") and crept.any():
        check = rows.get(f"ground/thesis/{m}")
        line += (
            f" Why: alone, {m} scores a leg slid up inside the person's silhouette as well as "
            f"one in place, and the legs creep up into the torso (the pelvis up to "
            f"{_n(np.nanmax(bias), 0)} mm high, over {CREEP_MM:g} mm at {int(crept.sum())} of "
            f"{len(lam)} lambdas: the creep the thesis met in 4.5.1); the narrowest mapping "
            "holds it best"
            + (
                f"; with only today's ground contact prior added (the lower ankle held near "
                f"the floor) lambda {THESIS_LAMBDA[m]:g} tracks at {_n(check.v('legs_mm'))} mm, "
                f"the pelvis {_n(check.v('pelvis_height_bias_mm'), 0)} mm high"
                if check is not None
                else ""
            )
            + ". The thesis's treadmill walk (the pelvis nearly still) gives the creep less "
            "room."
        )
    elif not agree and p is not None:
        picked = list(lam).index(p["picked"]) if p["picked"] in lam else None
        theirs = int(np.argmin(np.abs(lam - THESIS_LAMBDA[m])))
        if _flat(err):
            line += (
                " Why: every lambda tracks about alike here, so the smallest "
                f"({p['picked']:g}) wins."
            )
        elif picked is not None:
            line += (
                f" Why: the rule picks {p['picked']:g} because it tracks "
                f"{_n(err[theirs] - err[picked])} mm better than {lam[theirs]:g} here, beyond "
                "the rule's tolerance; the thesis judged by eye, and the narrower mapping's "
                f"cost shows in the particle set (ESS {_pct(ess[picked])} against "
                f"{_pct(ess[theirs])}), which its rule's second half weighs."
            )
    if np.isfinite(today).any():
        pd = pk.get("defaults")
        spread_today = float(np.nanmax(today) - np.nanmin(today))
        spread = float(np.nanmax(err) - np.nanmin(err))
        line += (
            " With today's defaults "
            + (
                f"every lambda tracks alike ({_n(np.nanmin(today))}-{_n(np.nanmax(today))} mm), "
                f"so the pick ({pd['picked']:g}) is noise and the thesis's value is as good"
                if _flat(today) and pd is not None
                else f"the lambdas track at {_n(np.nanmin(today))}-{_n(np.nanmax(today))} mm"
            )
            + (
                "; the annealing layers, the robust mapping and the ground contact prior make "
                "lambda matter far less."
                if spread_today < spread / 3
                else "."
            )
        )
    return line


def _section_4_3(rows: dict[str, Row], meta: dict, out: Path) -> list[str]:
    cams = meta["cameras"]
    angles = meta.get("walk_angles") or {}
    t = ["## 4.3 Monocular tracking (Figures 4.5-4.7)", ""]
    t += [
        f"Edge and background subtraction, {meta['particles']['4.3']} particles (the "
        "thesis: 1000), each camera alone and all together. Image error: the estimate's "
        "joints against the reference's in each camera, mean pixels (the view the tracker "
        "used is marked *)."
        + (
            " The walk against each camera's line of sight (0 degrees: straight towards or "
            "away from it, 90: across its view): "
            + ", ".join(
                f"camera {i + 1} {angles[c]:.0f}" for i, c in enumerate(cams) if c in angles
            )
            + " degrees."
            if angles
            else ""
        ),
        "",
    ]
    keys = [f"camera{i + 1}" for i in range(len(cams))] + ["all"]
    for st in SETTINGS_SETS:
        lines = []
        for k in keys:
            r = rows.get(f"4.3/{st}/{k}")
            if r is None:
                continue
            used = set(r.info["cameras"].split("+"))
            px = [
                _n(r.image_px.get(c, float("nan"))) + ("*" if c in used and k != "all" else "")
                for c in cams
            ]
            lines.append(
                [
                    r.info["figure"],
                    r.info["label"],
                    _seeds_text(r, "legs_mm"),
                    _pct(r.v("frames_over_100mm")),
                    _lost(r),
                    *px,
                ]
            )
        if lines:
            t.append(f"{WHO[st].capitalize()}:")
            t.append("")
            t += _table(
                ["figure", "cameras", "legs mm", f">{LOST_MM:g} mm", "lost at"]
                + [f"px cam {i + 1}" for i in range(len(cams))],
                lines,
            )
    t += [f"**Thesis**: {THESIS_SAYS['4.3']}", ""]
    t.append(_cameras_line(rows, cams, angles))
    t.append("")
    t += _picture(out, meta, "figures4_5-4_7_cameras.png", "error with one camera or all")
    t += _picture(out, meta, "figures4_5-4_7_views.png", "last frame of each monocular run")
    return t


def _cameras_line(rows: dict[str, Row], cams: list[str], angles: dict) -> str:
    alone = [rows.get(f"4.3/thesis/camera{i + 1}") for i in range(len(cams))]
    both = rows.get("4.3/thesis/all")
    if both is None or any(a is None for a in alone):
        return "**Agrees or differs**: not every run is there."
    own_best = 0
    for i, a in enumerate(alone):
        assert a is not None
        own = a.image_px.get(cams[i], float("nan"))
        others = [a.image_px.get(c, float("nan")) for j, c in enumerate(cams) if j != i]
        if own < np.nanmin(others):
            own_best += 1
    errs = [a.v("legs_mm") for a in alone if a is not None]
    better = both.v("legs_mm") < min(errs)
    worst = int(np.nanargmax(errs))
    parts = [
        f"{own_best} of {len(cams)} monocular runs look best from their own camera (the "
        "lowest image error there), the thesis's \"reasonable from the primary camera, less "
        'coherent from the other viewing angles"',
        f"all cameras together {'beat' if better else 'do not beat'} every camera alone "
        f"({_n(both.v('legs_mm'))} mm against {', '.join(_n(e) for e in errs)})",
    ]
    if len(cams) >= 3:
        along = min(angles, key=lambda c: angles[c]) if angles else None
        if worst == 2:
            parts.append("camera 3 alone is the worst, as the thesis's camera 3")
        else:
            parts.append(
                f"camera {worst + 1} alone, not camera 3, is the worst"
                + (
                    f", and the walk runs most nearly along camera {cams.index(along) + 1}'s "
                    "line of sight (the thesis's reason for its camera 3)"
                    if along is not None and cams.index(along) == worst
                    else (
                        f", though the walk runs most nearly along camera "
                        f"{cams.index(along) + 1}'s line of sight ({angles[along]:.0f} "
                        f"degrees against camera {worst + 1}'s {angles[cams[worst]]:.0f}): the "
                        "walk's angle does not order the monocular errors here, the depth is "
                        "free in every single view and how far the estimate drifts along the "
                        "viewing rays differs from view to view"
                        if along is not None and cams[worst] in angles
                        else ""
                    )
                )
            )
    agree = better and own_best >= len(cams) - 1
    return (
        f"**{_verdict(agree and worst == 2, agree).capitalize()}** (thesis settings): "
        + "; ".join(parts)
        + ". Why: one view leaves the body's depth free (a body nearer or further along the "
        "viewing rays projects nearly the same), so the 3D error grows while the chosen view "
        "still looks right; motion along the line of sight hardly changes the image at all."
    )


def _section_4_4(rows: dict[str, Row], meta: dict, out: Path) -> list[str]:
    t = ["## 4.4 Combining measurements (Figure 4.8)", ""]
    t += [
        f"All cameras, {meta['particles']['4.4']} particles (the thesis: 500), every "
        "combination of edge (E), ridge (R), background subtraction (B) and template "
        "matching (T). *Pelvis*: as in 4.2.",
        "",
    ]
    combos = [ms for size in range(1, 5) for ms in combinations(THESIS_MEASUREMENTS, size)]
    lines = []
    for ms in combos:
        lb = _combo_label(ms)
        th, df = _pair(rows, f"4.4/{{st}}/{lb}")
        cells = [lb]
        lines.append(cells + _pair_cells(th, df))
    t += _table(["measurements", *PAIR_HEAD], lines)
    by_count = []
    for size in range(1, 5):
        cells = [str(size)]
        for st in SETTINGS_SETS:
            group = [rows.get(f"4.4/{st}/{_combo_label(ms)}") for ms in combos if len(ms) == size]
            got = [g for g in group if g is not None]
            cells += [
                _n(_nanmean([g.v("legs_mm") for g in got])),
                _n(_nanmean([g.v("eccentricity_area") for g in got]), 3),
                _pct(_nanmean([g.v("ess_fraction") for g in got])),
            ]
        by_count.append(cells)
    t += ["Mean over the combinations of each size:", ""]
    t += _table(
        [
            "measurements",
            "thesis: legs mm",
            "thesis: ecc.",
            "thesis: ESS",
            "today: legs mm",
            "today: ecc.",
            "today: ESS",
        ],
        by_count,
    )
    t += [f"**Thesis**: {THESIS_SAYS['4.4']}", ""]
    t += _combo_lines(rows, combos)
    t += _picture(out, meta, "figure4_8_combinations.png", "error and eccentricity by combination")
    t += _picture(out, meta, "figure4_8_curves.png", "Figure 4.8 rerun: cumulative curves")
    return t


def _combo_lines(rows: dict[str, Row], combos) -> list[str]:
    """One line per claim of §4.4: eccentricity, B+T, all four."""
    out = []
    for st in SETTINGS_SETS:
        got = {_combo_label(ms): rows.get(f"4.4/{st}/{_combo_label(ms)}") for ms in combos}
        if any(r is None for r in got.values()):
            continue
        ecc = {lb: r.v("eccentricity_area") for lb, r in got.items() if r is not None}
        err = {lb: r.v("legs_mm") for lb, r in got.items() if r is not None}
        bias = {lb: r.v("pelvis_height_bias_mm") for lb, r in got.items() if r is not None}
        by = [
            _nanmean([ecc[_combo_label(ms)] for ms in combos if len(ms) == n]) for n in range(1, 5)
        ]
        falls = all(b <= a + 1e-3 for a, b in zip(by, by[1:]))
        bt = "B+T"
        ranked = sorted(err, key=lambda k: err[k])
        rank = ranked.index(bt) + 1
        median_ecc = float(np.median(list(ecc.values())))
        median_err = float(np.median(list(err.values())))
        good_bt = err[bt] <= median_err
        three = {lb: e for lb, e in err.items() if lb.count("+") == 2}
        best3 = min(three, key=lambda k: three[k])
        four = err["E+R+B+T"]
        worse4 = four > three[best3] + max(PICK_SHARE * three[best3], PICK_MM)
        items = [
            f"{_verdict(falls)} on eccentricity: the area falls "
            + ("steadily" if falls else "unevenly")
            + " with the number of measurements ("
            + " / ".join(f"{v:.3f}" for v in by)
            + " for 1-4), since each measurement's normalised distribution multiplies in "
            "(§3.2.2)",
            f"{_verdict(good_bt)} on B+T: it ranks {rank} of {len(err)} by error "
            f"({_n(err[bt])} mm against the median {_n(median_err)}; the combinations span "
            f"{_n(min(err.values()))}-{_n(max(err.values()))}), "
            + ("more" if ecc[bt] < median_ecc else "less")
            + f" eccentric than the median (area {ecc[bt]:.3f} against {median_ecc:.3f})"
            + (
                f", because B and T are both region measurements and together still let the "
                f"legs creep up (pelvis {_n(bias[bt], 0)} mm high; 4.2's ground check)"
                if not good_bt and bias[bt] > CREEP_MM
                else ""
            ),
            f"{_verdict(worse4)} on all four: {_n(four)} mm against the best 3-way "
            f"{best3}'s {_n(three[best3])} mm"
            + (
                ' ("notably worse")'
                if worse4
                else (
                    ", better than every 3-way combination: here a fourth measurement adds "
                    "constraints faster than its dependence on the others costs"
                    if four < three[best3]
                    else f", not notably worse (within {100 * PICK_SHARE:.0f}% or "
                    f"{PICK_MM:g} mm): here a fourth measurement adds constraints about as "
                    "fast as its dependence on the others costs"
                )
            ),
        ]
        out += [f"**Agrees or differs** ({WHO[st]}): " + "; ".join(items) + ".", ""]
    return out


def _section_4_5(rows: dict[str, Row], meta: dict, out: Path) -> list[str]:
    t = ["## 4.5 Extended tracking results (Sections 4.5.1 and 4.5.2)", ""]
    t += [
        f"All cameras. 4.5.1: edge and background subtraction, {meta['particles']['4.5.1']} "
        "particles (the thesis states none), the lower body with and without its torso and "
        f'head. 4.5.2: {meta["particles"]["4.5.2"]} particles (the thesis: 12000, "5000 '
        "worked nearly as well\"); the thesis's full body is Table 1.1's 16 degrees of "
        "freedom, the `walking` model here (arms with 1-DOF shoulders and elbows); `full` is "
        "this project's 26 (3-DOF hips and shoulders, feet; today's defaults add the 2-DOF "
        "spine). Thesis settings: the four thesis measurements; today's defaults: each "
        "model's default set (the four and coverage). Error: mean over the joints the model "
        "has; pelvis: the estimate's pelvis height above the reference's.",
        "",
    ]
    keys = [
        "4.5.1/{st}/legs",
        "4.5.1/{st}/torso",
        "weights/{st}/torso",
        "4.5.2/{st}/walking",
        "4.5.2/{st}/full",
    ]
    for st in SETTINGS_SETS:
        lines = []
        for k in keys:
            r = rows.get(k.format(st=st))
            if r is None:
                continue
            lines.append(
                [
                    r.info["label"],
                    r.info["measurements"] or "default",
                    _seeds_text(r, "error_mm"),
                    _n(r.v("legs_mm")),
                    _n(r.v("torso_head_mm")),
                    _n(r.v("arms_mm")),
                    _n(r.v("pelvis_height_bias_mm"), 0),
                    _lost(r),
                    _n(r.v("eccentricity_area"), 3),
                ]
            )
        if lines:
            t.append(f"{WHO[st].capitalize()}:")
            t.append("")
            t += _table(
                [
                    "model",
                    "measurements",
                    "error mm",
                    "legs mm",
                    "torso+head mm",
                    "arms mm",
                    "pelvis mm",
                    "lost at",
                    "ecc.",
                ],
                lines,
            )
    t += [f"**Thesis, 4.5.1**: {THESIS_SAYS['4.5.1']}", ""]
    legs, torso = rows.get("4.5.1/thesis/legs"), rows.get("4.5.1/thesis/torso")
    if legs is not None and torso is not None:
        better = torso.v("legs_mm") < legs.v("legs_mm")
        creep = legs.v("pelvis_height_bias_mm")
        check = rows.get("weights/thesis/torso")
        line = (
            f"**{_verdict(better).capitalize()}** (thesis settings): with the torso and head "
            f"the legs are {_n(torso.v('legs_mm'))} mm off against {_n(legs.v('legs_mm'))} mm "
            f"alone; the legs alone carry the pelvis {_n(creep, 0)} mm "
            + ("above" if creep > 0 else "below")
            + " the reference"
            + (
                " (they creep up into the torso, as the thesis saw)"
                if creep > CREEP_MM
                else " (no creep with edge and background subtraction here; the legs-alone "
                "model keeps a pelvis block above the hips, which the thesis's limbs, Table "
                "3.1, lack; the creep does show with background or template alone, 4.2)"
            )
            + "."
        )
        if not better and check is not None:
            line += (
                " Why: the thesis's static limb weights (Tables 3.2/3.3: the head 19, the "
                "torso 0.5, the calves 10) let the head outweigh the legs; with today's equal "
                f"weights the same model is {_n(check.v('legs_mm'))} mm off"
                + (
                    " and the torso and head help, as in the thesis"
                    if check.v("legs_mm") < legs.v("legs_mm")
                    else ""
                )
                + "."
            )
        df_legs, df_torso = rows.get("4.5.1/defaults/legs"), rows.get("4.5.1/defaults/torso")
        if df_legs is not None and df_torso is not None:
            line += (
                f" Today's defaults: {_n(df_torso.v('legs_mm'))} mm with the torso and head, "
                f"{_n(df_legs.v('legs_mm'))} alone."
            )
        t += [line, ""]
    t += [f"**Thesis, 4.5.2**: {THESIS_SAYS['4.5.2']}", ""]
    for st in SETTINGS_SETS:
        said, lost_arms, bodies = [], [], []
        for body in ("walking", "full"):
            r = rows.get(f"4.5.2/{st}/{body}")
            if r is None:
                continue
            bodies.append(body)
            arms, rest = r.v("arms_mm"), max(r.v("legs_mm"), r.v("torso_head_mm"))
            lost = arms > 1.25 * rest
            lost_arms.append(lost)
            said.append(
                f"{body} arms {_n(arms)} mm, legs {_n(r.v('legs_mm'))}, torso+head "
                f"{_n(r.v('torso_head_mm'))}" + (" (the arms are lost)" if lost else "")
            )
        if said:
            t += [
                f"**{_verdict(all(lost_arms), any(lost_arms)).capitalize()}** "
                f"({WHO[st]}): "
                + "; ".join(said)
                + ". "
                + (
                    "As in the thesis, the arms go and the legs, torso and head hold: an arm "
                    "seen against the torso has weak edges, and background subtraction cannot "
                    "tell it from the torso behind it."
                    if all(lost_arms)
                    else "The thesis lost the arms and kept the rest; here "
                    + (
                        f"only the {' and '.join(b for b, x in zip(bodies, lost_arms) if x)} "
                        "model's arms are lost."
                        if any(lost_arms)
                        else "the arms are not clearly the part lost: the legs go as much."
                    )
                ),
                "",
            ]
    t += _picture(out, meta, "section4_5_error.png", "error over frames by model")
    t += _picture(out, meta, "section4_5_views.png", "last frame of each model")
    return t
