# SPDX-License-Identifier: BSD-3-Clause
"""Offline tracking of a MoBo sequence: the work behind ``body-tracker track``.

Reads the frames, the calibration and the initial pose, builds a
:class:`~body_tracker.tracker.Tracker`, runs it over the frames and writes the joints
CSV, optionally with overlay pictures and eccentricity plots.  Backgrounds come from
the sequence's bgImage directory; a camera without one gets a background estimated from
its frames (the thesis's future work, §5.1): the temporal median, or the still-pixel mode
(:func:`background.stable_background`; ``--background-estimate``, :func:`_estimate`).

Passes (``--passes``, :func:`_passes`; one by default).  A person who never leaves
the scene stays in the temporal median.  From known joints the tracker holds that ghost
as the person (``ghost: person``); a later pass instead starts again (automatically,
with ``--init auto``) on the medians with the person masked out at the previous pass's
estimates (:func:`_refined_backgrounds`), and the last pass gives the result.

The backward pass (``--backward``, on by default; :func:`_backward_pass`): after the last
pass, its frames are tracked again from the last back to the first, starting from the
last pass's estimate of the last frame, and the joints written are the two passes'
estimates combined frame by frame (:func:`smoothing.two_way`), then smoothed over time.

Runs (``--runs``, :func:`_runs`; by model where 0, ``settings.RUNS``): the whole job,
passes and backward pass, is made that many times (:func:`_track_run`), the first run with
the job's seed and each other with a seed of its own (:func:`_run_seed`), and the joints
written are the runs' mean frame by frame (:func:`smoothing.ensemble_mean`).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
import json
from pathlib import Path
import sys
import time

import cv2
import numpy as np

from . import plots
from .background import METHODS, estimate_from_frames, estimate_method
from .calibration import check_pose_in_views, load_calibration, scene_warnings
from .errors import InputError
from .fitting import fit_pose
from .initialisation import AUTO, LONG_TRAVEL_FRAMES, TRAVEL_FRAMES
from .joints import check_joints_output, check_pose, read_joints, write_joints
from .measurements import NEEDS_BACKGROUND
from .mobo import MoboSequence
from .overlay import draw_pose, eccentricity_plot
from .paths import check_distinct_outputs, check_output_dir, check_output_file
from .settings import default_runs
from .smoothing import BACKWARD, SMOOTH, ensemble_mean, smooth_track, two_way
from .tracker import FrameEstimate, Tracker, TrackerConfig

REFINE_FRAMES = 49  # frames sampled for a background masked at a pass's estimates
REFINED = "temporal median masked at the previous pass's estimates"
# how a camera without a bgImage gets its background (--background-estimate) -> its source label
ESTIMATES = METHODS
ESTIMATED = frozenset(ESTIMATES.values())
STILL = ESTIMATES["stable"]


@dataclass
class TrackJob:
    mobo: Path
    subject: str
    walk: str
    cameras: list
    calib: Path
    init: Path
    out: Path
    config: TrackerConfig
    frames: int | None = None  # how many frames to track (default: all)
    start: int = 0  # first frame tracked
    overlays: Path | None = None  # directory for overlay PNGs
    overlay_every: int = 1
    overlay_particles: int = 10
    plots: Path | None = None  # directory for eccentricity plots, the error plot and the views GIF
    truth: Path | None = (
        None  # reference joints for the error plot (default: --init when it holds later rows)
    )
    plot_height: int = 240  # rows of each view in the GIF
    diagnostics: Path | None = None  # JSON lines, one per frame
    progress: bool = True
    passes: int = 1  # tracking passes (_passes)
    background_estimate: str = "auto"  # a missing background: ESTIMATES, or auto (_estimate)
    smooth: float = SMOOTH  # frames: the written joints' Gaussian over time (smoothing.py;
    # the node publishes each frame's estimate as it comes)
    backward: bool = BACKWARD  # a backward pass over the frames, combined with the forward
    runs: int = 0  # independent runs, their joints averaged (_runs; 0: by model)


@dataclass
class TrackSummary:
    frames: int
    seconds: float
    fps: float  # filter steps per second over all the passes (forward and backward)
    mean_ess: float
    backgrounds: dict = field(default_factory=dict)  # camera -> "bgImage" | "temporal median"
    check: str = ""  # the likelihood check's summary line (diagnostics with a reference)
    ghost: str = ""  # the ghost setting as decided (auto becomes person or background)
    passes: int = 1  # tracking passes made (the last one's estimates are the result)
    backward: bool = False  # the last pass's frames were tracked back as well (--backward)
    runs: int = 1  # independent runs averaged (--runs)
    # the first run's last pass: {phase: (wall s, CPU s, calls)} over its steps (timing.py)
    times: dict = field(default_factory=dict)
    start_up: float = 0.0  # seconds before the first frame's step: backgrounds, the start
    steps: int = 0  # filter steps over every pass of every run


def _initial_row(path: Path, start: int) -> tuple[np.ndarray, str]:
    """The initial pose: the row of frame ``start`` (the tracker node's ``initial_frame`` rule)."""
    track = read_joints(path)
    try:
        row, where = track.row(start), f"{path} frame {start}"
    except KeyError:
        raise InputError(
            f"--init: {path} has no row for frame {start} (--start; it has frames "
            f"{int(track.frames.min())}..{int(track.frames.max())})"
        ) from None
    return check_pose(row, where), where


def _auto_initial(
    job: TrackJob, config: TrackerConfig, cameras, seq: MoboSequence, backgrounds, stop: int
):
    """The initial pose found automatically, a note of where it came from, its floor.

    The initial pose found from the first frame's foreground (and the frames up to
    ``TRAVEL_FRAMES`` and ``LONG_TRAVEL_FRAMES`` later for the direction of travel), and
    the ground contact prior's height for it (:attr:`AutoInit.ground_height`).
    """
    from .initialisation import auto_initialise

    last = min(stop, len(seq)) - 1
    ks = sorted({min(job.start + n, last) for n in (TRAVEL_FRAMES, LONG_TRAVEL_FRAMES)})
    later = [seq.frame(k) for k in ks if k > job.start] or None
    a = auto_initialise(
        cameras,
        seq.frame(job.start),
        backgrounds,
        model=config.model,
        later=later,
        config=config,
    )
    if job.progress:
        print(
            f"auto initialisation: stature {a.stature:.2f} m, "
            f"yaw {np.degrees(a.yaw):.0f} deg (facing by "
            f"{a.facing}), model/foreground overlap {a.score:.2f}",
            file=sys.stderr,
        )
    where = f"auto initialisation of frame {job.start}"
    return check_pose(a.joints, "the auto initialisation"), where, a.ground_height


def _person_stays(job: TrackJob, cameras, seq: MoboSequence, backgrounds) -> tuple[bool, str]:
    """Whether the person stays in place over the sequence, and the move it was told by."""
    from .background import sample_frames
    from .initialisation import STAY, STAY_FRAMES, person_stays

    later = [k for k in sample_frames(len(seq), STAY_FRAMES) if k != job.start]
    stays, moved = person_stays(
        cameras,
        seq.frame(job.start),
        [seq.frame(k) for k in later],
        backgrounds,
        job.config.background_threshold,
    )
    return stays, (
        f"a background estimated from the frames; the person's foreground moved {moved} "
        f"from frame {job.start} at the median of {len(later)} sampled frames, {STAY} m or "
        "more is travel"
    )


def _ghost(job: TrackJob, cameras, seq: MoboSequence, backgrounds, source: dict) -> str:
    """The ``ghost`` setting decided: ``auto`` becomes person or background (GHOSTS)."""
    cfg = job.config
    if cfg.ghost != "auto":
        return cfg.ghost
    if backgrounds is None or not any(source.get(c) in ESTIMATED for c in job.cameras):
        return "background"
    if str(job.init) == AUTO and not any(source.get(c) == STILL for c in job.cameras):
        # an automatic start on the temporal median, drawn onto its ghost, is 13-20 cm
        # off: its silhouette would hold the wrong pixels (docs/experiments/ghosts.md,
        # *The person who stays in place*)
        return "background"
    stays, why = _person_stays(job, cameras, seq, backgrounds)
    ghost = "person" if stays else "background"
    if job.progress:
        print(f"ghost: {ghost} ({why})", file=sys.stderr)
    return ghost


def _passes(job: TrackJob, source: dict) -> int:
    """How many passes the job makes (``job.passes``), refused where a second has nothing to do.

    Each pass after the first starts again on the temporal medians masked at the previous
    pass's estimates (:func:`_refined_backgrounds`); a camera with a bgImage keeps it.
    """
    if job.passes < 1:
        raise InputError(f"--passes {job.passes}: at least 1")
    if job.passes > 1 and not any(s in ESTIMATED for s in source.values()):
        raise InputError(
            f"--passes {job.passes}: no camera's background is estimated from the frames "
            "(a later pass only estimates those again)"
        )
    return job.passes


def _estimate(job: TrackJob) -> str:
    """How a missing background is estimated: ``job.background_estimate``, auto decided.

    ``auto``: :func:`background.estimate_method`'s rule.
    """
    if job.background_estimate == "auto":
        return estimate_method(str(job.init) == AUTO)
    if job.background_estimate not in ESTIMATES:
        raise InputError(
            f"--background-estimate {job.background_estimate!r}: expected auto or one of "
            f"{', '.join(ESTIMATES)}"
        )
    return job.background_estimate


def _backgrounds(seq: MoboSequence, estimate: str = "median") -> tuple[list, dict]:
    images, source = [], {}
    for ci, cam in enumerate(seq.cameras):
        bg = seq.background(cam)
        if bg is None:
            bg = estimate_from_frames(_CameraFrames(seq, ci), estimate)
            source[cam] = ESTIMATES[estimate]
        else:
            source[cam] = "bgImage"
        images.append(bg)
    return images, source


class _CameraFrames:
    """One camera's frames as a lazy sequence (for the temporal median)."""

    def __init__(self, seq: MoboSequence, ci: int):
        self.seq, self.ci = seq, ci

    def __len__(self):
        return len(self.seq)

    def __getitem__(self, k):
        from .mobo import read_image

        return read_image(self.seq.frame_files(k)[self.ci])


def check_job_outputs(job: TrackJob) -> None:
    """Refuse, before any work, outputs that would overwrite an input or cannot be written.

    An existing ``--out`` must be a joints CSV (a result of an earlier run), never
    another file (:func:`body_tracker.joints.check_joints_output`).
    """
    inputs = (
        {"--calib": job.calib}
        if str(job.init) == AUTO
        else {"--init": job.init, "--calib": job.calib}
    )
    if job.truth is not None:
        inputs["--truth"] = job.truth
    sequence = {
        "the MoBo sequence": Path(job.mobo) / "moboJpg",
        "the MoBo silhouettes": Path(job.mobo) / "moboBgSub",
    }
    check_output_file(job.out, "--out", inputs, protected_dirs=sequence)
    check_joints_output(job.out, "--out")  # an existing file is replaced only if it is one
    if job.diagnostics is not None:
        check_output_file(job.diagnostics, "--diagnostics", inputs, protected_dirs=sequence)
    check_distinct_outputs({"--out": job.out, "--diagnostics": job.diagnostics})
    for what, d in (("--overlays", job.overlays), ("--plots", job.plots)):
        if d is not None:
            check_output_dir(d, what, protected_dirs=sequence)


def track(job: TrackJob) -> TrackSummary:
    began = time.perf_counter()
    check_job_outputs(job)
    runs = _runs(job)
    calib = load_calibration(job.calib)
    cameras = calib.select(job.cameras)
    seq = MoboSequence(job.mobo, job.subject, job.walk, job.cameras)
    if not 0 <= job.start < len(seq):
        raise InputError(f"--start {job.start}: the sequence has frames 0..{len(seq) - 1}")
    stop = len(seq) if job.frames is None else min(len(seq), job.start + job.frames)
    auto = str(job.init) == AUTO
    # every camera must see the person: the initial pose where known, else the origin region
    if auto:
        for line in scene_warnings(cameras):
            print(f"body-tracker: warning: {job.calib}: {line}", file=sys.stderr)
    else:
        check_pose_in_views(cameras, *_initial_row(job.init, job.start))
    backgrounds: list | None = None
    source: dict[str, str] = {}
    uses_background = (
        any(m in NEEDS_BACKGROUND for m in job.config.measurements) or job.config.shape == "fit"
    )
    if auto or uses_background:
        backgrounds, source = _backgrounds(seq, _estimate(job))
    passes = _passes(job, source)
    results = []
    for r in range(runs):
        if runs > 1 and job.progress:
            print(f"run {r + 1} of {runs}", file=sys.stderr)
        seed = job.config.seed if r == 0 else _run_seed(job.config.seed, r)
        results.append(
            _track_run(
                job,
                replace(job.config, seed=seed),
                cameras,
                seq,
                stop,
                backgrounds,
                dict(source),
                passes,
                outputs=r == 0,
            )
        )
    first = results[0]
    # the runs' joints averaged frame by frame (ensemble_mean); the pictures, diagnostics and
    # the backgrounds' notes are the first run's
    _write_result(job, first.run, ensemble_mean([x.rows for x in results]))
    start_up = first.started - began
    seconds = sum(x.seconds for x in results)
    steps = sum(x.steps for x in results)
    ess = [e for x in results for e in x.run.ess]
    return TrackSummary(
        frames=len(first.run.frames),
        seconds=seconds,
        fps=steps / max(seconds, 1e-9),
        mean_ess=float(np.mean(ess)) if ess else float("nan"),
        backgrounds=first.source,
        check=_check_summary(first.run.checks) if first.run.checks else "",
        ghost=first.ghost,
        passes=passes,
        backward=first.backward,
        runs=runs,
        times=first.times,
        start_up=start_up,
        steps=steps,
    )


@dataclass
class _Run:
    """One run of a job: its last pass, its joints (both passes combined), its cost."""

    run: "_Pass"
    rows: np.ndarray  # (F, 15, 3) the frames' joints in order
    seconds: float
    steps: int  # filter steps over its passes
    source: dict  # camera -> background note
    ghost: str
    backward: bool
    times: dict  # the last pass's tracker's phase times (timing.py)
    started: float  # perf_counter when the first pass's first step began


def _track_run(
    job: TrackJob,
    job_config: TrackerConfig,
    cameras,
    seq: MoboSequence,
    stop: int,
    backgrounds,
    source: dict,
    passes: int,
    outputs: bool,
) -> _Run:
    """One run: the passes, then the backward pass, with the tracker settings ``job_config``.

    ``outputs``: the pictures and diagnostics the job asks for, from its last pass.
    """
    auto = str(job.init) == AUTO
    uses_background = (
        any(m in NEEDS_BACKGROUND for m in job_config.measurements) or job_config.shape == "fit"
    )
    seconds = started = 0.0
    for p in range(passes):
        last = p == passes - 1
        if passes > 1 and job.progress:
            print(f"pass {p + 1} of {passes}", file=sys.stderr)
        ground = None  # the ground prior's height: from the initial pose (GroundContact.of)
        if auto:
            joints0, where, ground = _auto_initial(
                job, job_config, cameras, seq, backgrounds, stop
            )
        else:
            joints0, where = _initial_row(job.init, job.start)
        used = backgrounds if uses_background else None
        config = replace(
            job_config,
            ghost=_ghost(job, cameras, seq, used, source),
            islands=job_config.islands_for(both_ways=job.backward),  # settings.ISLANDS_BOTH_WAYS
        )
        estimated = [source.get(c) in ESTIMATED for c in job.cameras]
        try:
            tracker = Tracker(
                config,
                cameras,
                joints0,
                used,
                init_source=where,
                estimated=estimated,
                ground_height=ground,
            )
        except ValueError as e:  # the body fit on a pose it cannot use
            raise InputError(f"{where}: cannot fit the body model to it ({e})") from None
        if p == 0:
            started = time.perf_counter()
        run = _run_pass(job, tracker, seq, list(range(job.start, stop)), outputs=outputs and last)
        seconds += run.seconds
        if not last:
            assert backgrounds is not None  # passes > 1 only with estimated backgrounds
            backgrounds, source = _refined_backgrounds(job, tracker, seq, run, backgrounds, source)
    backward = None
    if job.backward and len(run.frames) > 1:
        backward = _backward_pass(job, config, cameras, used, estimated, seq, run, tracker)
        seconds += backward.seconds
    for cam, share, colour in zip(job.cameras, tracker.held_share, tracker.colour_ghosts):
        if share is not None:
            by_colour = "" if colour is None else f", {colour.share:.3f} of the image by colour"
            source[cam] += (
                f" ({share:.2f} of the initial silhouette held as the person{by_colour})"
            )
    return _Run(
        run=run,
        rows=_combined(run, backward),
        seconds=seconds,
        steps=max(len(run.frames) - 1, 1) * (passes + (backward is not None)),
        source=source,
        ghost=config.ghost,
        backward=backward is not None,
        times=tracker.times.snapshot(),
        started=started,
    )


def _runs(job: TrackJob) -> int:
    """How many independent runs the job averages (``job.runs``; 0: by model, RUNS)."""
    if job.runs < 0:
        raise InputError(f"--runs {job.runs}: at least 1 (or 0: by model)")
    return job.runs or default_runs(job.config.model)


def _run_seed(seed: int, run: int) -> int:
    """Run ``run``'s seed (the first run keeps the job's): a stream of its own, fixed by both."""
    return int(np.random.SeedSequence([seed, 3, run]).generate_state(1)[0] & 0x7FFFFFFF)


@dataclass
class _Pass:
    frames: list  # frame indices tracked, in the order tracked
    rows: list  # (15, 3) joints per frame
    states: list  # the published states per frame
    ess: list
    seconds: float
    checks: list  # the likelihood check per frame (diagnostics with a reference)
    spreads: list = field(default_factory=list)  # (15,) each joint's particle spread, m^2
    pictures: list = field(default_factory=list)  # the views of each frame (--plots)


def _run_pass(
    job: TrackJob, tracker: Tracker, seq: MoboSequence, order: list[int], outputs: bool
) -> _Pass:
    """Track the frames ``order`` in that order.

    With ``outputs``, the pictures and diagnostics the job asks for (the joints are
    written by :func:`_write_result`).
    """
    for d in (job.overlays, job.plots) if outputs else ():
        if d is not None:
            Path(d).mkdir(parents=True, exist_ok=True)
    diag = open(job.diagnostics, "w") if outputs and job.diagnostics else None
    reference = _reference(job) if outputs and (job.plots is not None or diag) else None
    run = _Pass([], [], [], [], 0.0, [])
    try:
        for k in order:
            images = seq.frame(k)
            est = tracker.step(images)
            run.frames.append(k)
            run.rows.append(est.joints)
            run.states.append(est.state)
            run.spreads.append(tracker.joint_spread())
            run.seconds += est.seconds
            if est.index:
                run.ess.append(est.ess)
            if diag:
                record = _diagnostics(k, est)
                row = _row(reference, k)
                if row is not None and est.index:
                    run.checks.append(likelihood_check(tracker, images, est, row))
                    record["check"] = run.checks[-1]
                diag.write(json.dumps(record) + "\n")
            every = max(job.overlay_every, 1)
            if outputs and job.overlays is not None and (k - job.start) % every == 0:
                _write_overlays(job, tracker, est, images, k)
            if outputs and job.plots is not None:
                if est.index:
                    img = eccentricity_plot({f"frame {k}": est.weights})
                    cv2.imwrite(str(Path(job.plots) / f"eccentricity_{k:05d}.png"), img)
                run.pictures.append(
                    plots.views(
                        images,
                        tracker.cameras,
                        est.joints,
                        _row(reference, k),
                        k,
                        height=job.plot_height,
                    )
                )
            if job.progress and (
                est.index % 10 == 0 or k == order[-1] or est.event or est.respread or est.searched
            ):
                print(
                    f"frame {k}: ESS {est.ess:7.1f}  {est.seconds * 1000:7.1f} ms"
                    + _watch_note(est),
                    file=sys.stderr,
                )
    finally:
        if diag:
            diag.close()
    return run


def _backward_pass(
    job: TrackJob,
    config: TrackerConfig,
    cameras,
    backgrounds,
    estimated,
    seq,
    forward: _Pass,
    forward_tracker: Tracker,
) -> _Pass:
    """The frames of ``forward`` tracked again from its last frame back to its first.

    The backward pass starts from the forward pass's estimate of the last frame (its
    template, held ghost and mappings learnt there) and tracks the frames in reverse;
    its random draws come from the seed's own second stream.  Its ground contact prior
    keeps the forward pass's floor (where the initial pose stands, better known than
    wherever the last frame's lower ankle is).
    """
    ground = forward_tracker.ground
    if job.progress:
        print("backward pass", file=sys.stderr)
    tracker = Tracker(
        replace(config, seed=_backward_seed(config.seed)),
        cameras,
        forward.rows[-1],
        backgrounds,
        init_source=f"the forward pass's estimate of frame {forward.frames[-1]}",
        estimated=estimated,
        ground_height=None if ground is None else ground.height,
    )
    return _run_pass(job, tracker, seq, forward.frames[::-1], outputs=False)


def _backward_seed(seed: int) -> int:
    """The backward pass's seed: another stream than the forward pass's, fixed by it."""
    return int(np.random.SeedSequence([seed, 2]).generate_state(1)[0] & 0x7FFFFFFF)


def _combined(forward: _Pass, backward: _Pass | None) -> np.ndarray:
    """(F, 15, 3) the joints of the frames in order.

    The two passes combined (:func:`smoothing.two_way`), or the forward pass's alone.
    """
    rows = np.array(forward.rows)
    if backward is None:
        return rows
    return two_way(
        rows,
        np.array(backward.rows[::-1]),
        np.array(forward.spreads),
        np.array(backward.spreads[::-1]),
    )


def _write_result(job: TrackJob, run: _Pass, rows: np.ndarray) -> None:
    """The joints CSV (``rows`` smoothed over time) and the plots of a job's last pass."""
    rows = smooth_track(rows, job.smooth)
    job.out.parent.mkdir(parents=True, exist_ok=True)
    write_joints(job.out, run.frames, rows)
    if job.plots is not None:
        _write_plots(job, run.frames, rows, _reference(job), run.pictures)


def _refined_backgrounds(job: TrackJob, tracker: Tracker, seq, run: _Pass, backgrounds, source):
    """The backgrounds estimated again with the person masked at a pass's estimates.

    Each camera whose background is estimated from the frames gets the median of REFINE_FRAMES
    frames sampled over the pass, the body model posed at the pass's estimate of each
    masked out (:func:`background.estimate_background`); bgImage backgrounds stay.
    """
    from .background import estimate_background, sample_frames
    from .mobo import read_image

    picks = sample_frames(len(run.frames), REFINE_FRAMES)
    states = np.array([run.states[i] for i in picks])
    images, out = list(backgrounds), dict(source)
    for ci, cam in enumerate(job.cameras):
        if source.get(cam) not in ESTIMATED:
            continue
        frames = [read_image(seq.frame_files(run.frames[i])[ci]) for i in picks]
        est = estimate_background(
            frames,
            tracker.cameras[ci],
            tracker.model,
            states,
            threshold=job.config.background_threshold,
            indices=[run.frames[i] for i in picks],
        )
        images[ci] = est.image
        out[cam] = REFINED
        if job.progress:
            print(
                f"{cam}: background masked at the pass's estimates of {len(picks)} frames "
                f"(ghost {est.ghost:.2f}, {100 * est.unseen:.1f}% never seen, inpainted)",
                file=sys.stderr,
            )
    return images, out


def _reference(job: TrackJob):
    """Return the reference joints the error plot compares with, or None when there are none.

    The joints the error plot compares with: ``--truth``, else the ``--init`` file
    when it holds rows after the first tracked frame (an imported capture's peer, a
    synthetic sequence's ground truth); None when there are none.  Drawn and compared,
    never given to the tracker.
    """
    if job.truth is None and str(job.init) == AUTO:
        return None
    path = job.truth if job.truth is not None else job.init
    track = read_joints(path)
    if job.truth is None and not np.any(track.frames > job.start):
        return None
    return track


def _row(track, k: int):
    if track is None:
        return None
    try:
        return track.row(k)
    except KeyError:
        return None


def _write_plots(job: TrackJob, frames, rows, reference, pictures) -> None:
    """``errors.png`` (per-joint error over time, with a reference) and ``views.gif``."""
    from .joints import JointTrack

    assert job.plots is not None  # called only with --plots
    d = Path(job.plots)
    if reference is not None:
        result = JointTrack(np.asarray(frames, int), rows)
        plots.write_error_plot(
            d / "errors.png", result, reference, title=f"{job.subject} {job.walk}"
        )
    if pictures:
        plots.write_gif(d / "views.gif", pictures, fps=10.0)


def _watch_note(est: FrameEstimate) -> str:
    """The loss/recovery part of a progress line ('' when there is nothing to say)."""
    parts = []
    if est.event == "lost":
        parts.append(
            "LOST the person (foreground support "
            + " ".join(f"{v:.2f}" for v in est.support)
            + ")"
        )
    elif est.event == "recovered":
        parts.append("recovered the person")
    if est.respread:
        parts.append("particles re-spread around the foreground")
    if est.searched:
        parts.append("searched again: " + ", ".join(est.searched))
    return ("  " + "; ".join(parts)) if parts else ""


def likelihood_check(tracker: Tracker, images, est: FrameEstimate, reference) -> dict:
    """Whether the tracker's likelihood prefers the reference's pose to its own estimate.

    The model is fitted to the reference joints (15, 3) of this frame (from the
    estimate, so joints the reference lacks keep the estimate's angles), and both states
    are scored as the filter scores its particles (measurements, mappings as this frame
    left them, and the priors): ``gap`` > 0 means the reference-fitted pose scores
    higher.  ``parts`` splits the gap by measurement and prior, ``limbs`` each
    measurement's gap by limb (summed over the cameras) and ``cameras`` by camera (summed
    over the limbs), so that a view or a limb that disagrees with the reference shows.
    ``fit_mm`` is how close the model gets to the reference, ``estimate_mm`` how far the
    estimate is from it (mean over the joints both have).
    """
    fitted = fit_pose(tracker.model, reference, x0=est.state)
    terms = tracker.log_likelihood_terms(
        np.stack([fitted, est.state]), tracker.frames(images), layer=1
    )
    # log_likelihood normalises each measurement over the particles before summing: a
    # constant per measurement, so the gap between two states is the sum of the parts' gaps
    gap = {name: t[:, 0] - t[:, 1] if t.ndim == 3 else t[0] - t[1] for name, t in terms.items()}
    parts = {name: float(np.sum(g)) for name, g in gap.items()}
    limbs = tracker.model.limb_names
    cams = [cam.name for cam in tracker.cameras]
    by_limb = {
        m: {limb: float(v) for limb, v in zip(limbs, g.sum(axis=0))}
        for m, g in gap.items()
        if g.ndim == 2
    }
    by_camera = {
        m: {cam: float(v) for cam, v in zip(cams, g.sum(axis=1))}
        for m, g in gap.items()
        if g.ndim == 2
    }

    def off(state) -> float:
        d = np.linalg.norm(tracker.model.joint_positions(state[None])[0] - reference, axis=1)
        return float(np.nanmean(d) * 1000.0)

    return {
        "gap": sum(parts.values()),
        "parts": parts,
        "limbs": by_limb,
        "cameras": by_camera,
        "fit_mm": off(fitted),
        "estimate_mm": off(est.state),
    }


def _check_summary(checks: list[dict], wrong_mm: float = 50.0) -> str:
    """One line: where the estimate is off, how often the likelihood prefers the reference."""
    wrong = [c for c in checks if c["estimate_mm"] > wrong_mm]
    prefer = sum(c["gap"] > 0 for c in wrong)
    fit = np.mean([c["fit_mm"] for c in checks])
    line = (
        f"likelihood check: the reference-fitted pose ({fit:.1f} mm from the reference) "
        f"scores above the estimate in {prefer} of the {len(wrong)} "
        f"frames where the estimate is over {wrong_mm:.0f} mm off "
        f"({sum(c['gap'] > 0 for c in checks)} of all {len(checks)} frames)"
    )
    if not wrong:
        return line
    parts = ", ".join(
        f"{name} {np.mean([c['parts'][name] for c in wrong]):+.1f}" for name in wrong[0]["parts"]
    )
    return line + f"; mean log-likelihood gap there by part: {parts}; " + _most_against(wrong)


def _most_against(checks: list[dict], count: int = 3) -> str:
    """The measurements' limbs and cameras that, on average, prefer the estimate the most."""

    def mean_of(key: str) -> dict:
        return {
            (m, name): float(np.mean([c[key][m][name] for c in checks]))
            for m, values in checks[0][key].items()
            for name in values
        }

    text = []
    for key, what in (("limbs", "limbs"), ("cameras", "views")):
        worst = sorted(mean_of(key).items(), key=lambda kv: kv[1])[:count]
        text.append(
            f"{what} most against it: " + ", ".join(f"{m} {n} {v:+.1f}" for (m, n), v in worst)
        )
    return "; ".join(text)


def _diagnostics(k: int, est: FrameEstimate) -> dict:
    return {
        "frame": k,
        "ess": est.ess,
        "eccentricity": est.eccentricity,
        "ms": est.seconds * 1000,
        "mappings": {m: {"mu": mu, "sigma": s} for m, (mu, s) in est.mappings.items()},
        "status": est.status,
        "event": est.event,
        "respread": est.respread,
        "searched": list(est.searched),
        "support": [None if not np.isfinite(v) else float(v) for v in est.support],
    }


def _write_overlays(job: TrackJob, tracker: Tracker, est: FrameEstimate, images, k: int) -> None:
    others = est.top_states[: job.overlay_particles]
    tiles = [
        draw_pose(img, tracker.model, cam, est.state, others, f"{cam.name} frame {k}")
        for img, cam in zip(images, tracker.cameras)
    ]
    assert job.overlays is not None  # called for jobs with overlays only
    cv2.imwrite(str(Path(job.overlays) / f"overlay_{k:05d}.png"), np.hstack(tiles))
