# SPDX-License-Identifier: BSD-3-Clause
"""``body-tracker bench``: what one tracker step costs, in CPU time per unit of work.

Renders a short synthetic sequence (seed 1, three 640x486 cameras) into a temporary
directory, then times tracker steps on it.  For every case and thread count it steps
the tracker at two or more particle counts and reports, per particle count, the
median over the frames after the first (which only captures templates) of

- ``median_ms``: wall time of a step, and ``cpu_ms``: its CPU time (all threads);
- ``cpu_us_per_particle_layer_camera``: the CPU time of one likelihood evaluation
  (projection, placement, occlusion, measurements, mapping, merge) per particle and
  camera: the slope between the case's smallest and largest counts, on the same
  particles (the first N of a tracked particle set) and the same frame, whose maps are
  built already, the least of nine alternating tries of each; ``fixed_ms_per_frame``
  is a step's median CPU time at the smallest count less its layers' evaluations
  (pyramids, maps, the filter, the loss watch);
- ``peak_rss_mb``: the process's peak resident memory so far (cases run from small
  to large, so a row's figure bounds what that row needed).

Machines are shared and noisy: compare ratios measured in one run.
"""

from __future__ import annotations

import json
import os
import platform
import resource
import tempfile
import time

import numpy as np

from .calibration import load_calibration
from .errors import InputError
from .joints import read_joints
from .measurements import THESIS_MEASUREMENTS
from .mobo import MoboSequence
from .tracker import Tracker, TrackerConfig

EDGE_BACKGROUND = ("edge", "background")
# (name, model, measurements, layers, particle counts)
CASES = (
    ("walking edge+background, 1 layer", "walking", EDGE_BACKGROUND, 1, (250, 1000)),
    (
        "walking, four thesis measurements, 3 layers",
        "walking",
        THESIS_MEASUREMENTS,
        3,
        (250, 2000),
    ),
    ("lower_body edge+background, 3 layers", "lower_body", EDGE_BACKGROUND, 3, (250, 1000)),
    (
        "walking edge+background, 1 layer, up to the thesis's 12000",
        "walking",
        EDGE_BACKGROUND,
        1,
        (250, 1000, 4000, 12000),
    ),
)


def _step_times(tracker: Tracker, images) -> tuple[float, float]:
    wall, cpu = [], []
    for k, img in enumerate(images):
        c0, w0 = time.process_time(), time.perf_counter()
        tracker.step(img)
        if k:  # the first frame only captures templates
            wall.append(time.perf_counter() - w0)
            cpu.append(time.process_time() - c0)
    return float(np.median(wall)), float(np.median(cpu))


def _evaluation_cpu(
    tracker: Tracker, frames, small, large, repeat: int = 9
) -> tuple[float, float]:
    """Least CPU time of one evaluation of ``small`` and of ``large``.

    Over ``repeat`` alternating tries: a busy spell of the machine slows both alike.
    """
    best = [np.inf, np.inf]
    for _ in range(repeat):
        for i, states in enumerate((small, large)):
            c0 = time.process_time()
            tracker.log_likelihood(
                states, frames, 1
            )  # layer 1: the frame's mapping is not refitted
            best[i] = min(best[i], time.process_time() - c0)
    return best[0], best[1]


def run_bench(
    frames: int = 4,
    threads=(1, 2),
    cases=CASES,
    as_json: bool = False,
    seed: int = 1,
    quick: bool = False,
) -> list[dict]:
    from .synth import synthesize

    rows = []
    with tempfile.TemporaryDirectory(prefix="body-tracker-bench-") as tmp:
        syn = synthesize(tmp, frames=frames + 1, seed=seed, silhouettes=False)
        cal = load_calibration(syn.calibration_path)
        cams = cal.select(syn.cameras)
        seq = MoboSequence(syn.root, syn.subject, syn.walk, syn.cameras)
        images = [seq.frame(k) for k in range(len(seq))]
        backgrounds = [seq.background(c) for c in syn.cameras]
        init = read_joints(syn.truth_path).positions[0]
        # compile the sample loops outside the timings (numba caches them on disk after the
        # first run)
        c0, w0 = time.process_time(), time.perf_counter()
        warm = Tracker(
            TrackerConfig(
                model="walking",
                particles=8,
                measurements=THESIS_MEASUREMENTS + ("coverage",),
                layers=1,
            ),
            cams,
            init,
            backgrounds,
        )
        for img in images[:2]:
            warm.step(img)
        start_up = {"wall_s": time.perf_counter() - w0, "cpu_s": time.process_time() - c0}
        for name, model, measurements, layers, counts in cases:
            if quick:
                counts = counts[:1] + counts[-1:] if counts[-1] <= 2000 else (counts[0], 1000)
            for n_threads in threads:
                per_count = []
                for n in counts:
                    cfg = TrackerConfig(
                        model=model,
                        particles=n,
                        measurements=tuple(measurements),
                        layers=layers,
                        seed=seed,
                        threads=n_threads,
                    )
                    tracker = Tracker(cfg, cams, init, backgrounds)
                    wall, cpu = _step_times(tracker, images)
                    per_count.append((n, wall, cpu))
                # the per-particle cost on one particle set and one frame (tracker: the largest
                # count)
                last = tracker.frames(images[-1])
                states = tracker.filter.states
                tracker.log_likelihood(states, last, 1)  # builds the frame's maps
                e0, e1 = _evaluation_cpu(tracker, last, states[: counts[0]], states)
                slope = (e1 - e0) / (counts[-1] - counts[0]) / len(cams)
                fixed = per_count[0][2] - slope * counts[0] * layers * len(cams)
                for n, wall, cpu in per_count:
                    rows.append(
                        {
                            "case": name,
                            "model": model,
                            "measurements": list(measurements),
                            "layers": layers,
                            "cameras": len(cams),
                            "threads": n_threads,
                            "particles": n,
                            "frames": len(images) - 1,
                            "median_ms": 1000 * wall,
                            "cpu_ms": 1000 * cpu,
                            "cpu_us_per_particle_layer_camera": 1e6 * slope,
                            "fixed_ms_per_frame": 1000 * fixed,
                            "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
                            / 1024.0,
                        }
                    )
                    if not as_json:
                        r = rows[-1]
                        print(
                            f"{name:58s} {n_threads:2d} {n:6d} "
                            f"{r['median_ms']:9.1f} {r['cpu_ms']:9.1f} "
                            f"{r['cpu_us_per_particle_layer_camera']:7.2f} "
                            f"{r['fixed_ms_per_frame']:7.1f} "
                            f"{r['peak_rss_mb']:7.0f}",
                            flush=True,
                        )
    if as_json:
        print(
            json.dumps(
                {
                    "machine": {
                        "python": platform.python_version(),
                        "cpus": os.cpu_count(),
                        "processor": platform.machine(),
                    },
                    "start_up": start_up,
                    "results": rows,
                },
                indent=2,
            )
        )
    else:
        print(
            "start-up (compile or load the sample loops, first two frames): "
            f"{start_up['wall_s']:.1f} s wall, "
            f"{start_up['cpu_s']:.1f} s CPU"
        )
        print(
            "columns: case, threads, particles, median ms, CPU ms, "
            "CPU us per particle-layer-camera, fixed CPU ms per frame, peak RSS MB"
        )
    return rows


# the phases of a step (timing.py, tracker.py), in the order printed
PHASES = (
    "pyramids",
    "maps",
    "projection",
    "view weights",
    "edge samples",
    "area samples",
    "coverage",
    "likelihood mapping",
    "filter",
    "limb search",
    "loss watch",
    "ghosts",
    "start",
    "step",
)


# the reference joints of a sequence: an import's (the .trc's keypoints), a synthetic one's
TRUTHS = ("joints.csv", "ground_truth.csv")


def find_sequence(root) -> tuple[str, str, list[str]]:
    """The subject, walk and cameras of the one sequence under ``root`` (an import's output).

    The cameras are the calibration's, in its order; a root with no sequence, or with
    several subjects or walks, is refused in one line.
    """
    from pathlib import Path

    root = Path(root)
    calib = root / "calibration.yaml"
    if not calib.is_file():
        raise InputError(f"--capture {root}: no calibration.yaml (an imported sequence has one)")
    walks = sorted(  # moboJpg/SUBJECT/WALK; the subject's bgImage holds its backgrounds
        p for p in (root / "moboJpg").glob("*/*") if p.is_dir() and p.name != "bgImage"
    )
    if len(walks) != 1:
        found = ", ".join(str(p.relative_to(root)) for p in walks[:4]) or "none"
        raise InputError(
            f"--capture {root}: expected one subject and walk under moboJpg, found {found}"
        )
    return walks[0].parent.name, walks[0].name, list(load_calibration(calib).cameras)


def capture_track(
    root,
    out,
    config: TrackerConfig,
    frames: int | None = None,
    backward: bool = False,
    runs: int = 1,
) -> dict:
    """One ``body-tracker track`` of ``root`` from its reference's first row, measured.

    Returns the figures of a row of :func:`run_capture_bench`: frames, CPU and wall
    seconds per frame (start-up included), the start-up's wall seconds, each phase's CPU
    and wall ms per frame (the first run's last forward pass; the first frame's start
    counted in "start"), peak RSS and the error against the reference (``TRUTHS``; on
    an imported capture, the peer's keypoints).
    """
    from pathlib import Path

    from .evaluation import evaluate
    from .offline import TrackJob, track

    root = Path(root)
    subject, walk, cameras = find_sequence(root)
    truth = next((root / f for f in TRUTHS if (root / f).is_file()), None)
    if truth is None:
        raise InputError(
            f"--capture {root}: no {' or '.join(TRUTHS)} (import the footage with --trc)"
        )
    job = TrackJob(
        mobo=root,
        subject=subject,
        walk=walk,
        cameras=cameras,
        calib=root / "calibration.yaml",
        init=truth,
        out=Path(out),
        config=config,
        frames=frames,
        progress=False,
        backward=backward,
        runs=runs,
    )
    c0, w0 = time.process_time(), time.perf_counter()
    summary = track(job)
    cpu, wall = time.process_time() - c0, time.perf_counter() - w0
    ev = evaluate(read_joints(out), read_joints(truth), ("the result", str(truth)))
    steps = max(summary.frames, 1)  # per frame: the first's start included
    return {
        "frames": summary.frames,
        "cpu_s_per_frame": cpu / summary.frames,
        "wall_s_per_frame": wall / summary.frames,
        "start_up_s": summary.start_up,
        "phases_cpu_ms_per_frame": {
            k: 1000 * v[1] / steps for k, v in summary.times.items() if k in PHASES
        },
        "phases_wall_ms_per_frame": {
            k: 1000 * v[0] / steps for k, v in summary.times.items() if k in PHASES
        },
        "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0,
        "reference": truth.name,
        "mean_mm": ev.mean_mm,
        "worst_frame_mm": ev.max_frame_mm,
    }


def run_capture_bench(
    root,
    frames: int | None = 20,
    seed: int = 0,
    model: str = "full",
    threads: int = 1,
    defaults: bool = False,
    as_json: bool = False,
) -> list[dict]:
    """``body-tracker bench --capture ROOT``: one live step on an imported sequence, profiled.

    The tracker node's work on every set (the forward pass, one run, from the reference's
    first row, the backgrounds estimated from the frames as ``track`` does) over
    ``frames`` frames, with each phase's CPU time per step; with ``defaults``, the same
    figures for ``track``'s defaults (both passes, the runs by model) over the whole
    sequence.  Message handling (the nodes' image conversion) is not in these figures.
    """
    from dataclasses import replace

    config = TrackerConfig(model=model, seed=seed, threads=threads)
    # (name, frames, backward pass, runs)
    cases: list[tuple[str, int | None, bool, int]] = [
        ("live step (forward pass, one run)", frames, False, 1)
    ]
    if defaults:
        cases.append(("track with its defaults", None, True, 0))
    rows = []
    with tempfile.TemporaryDirectory(prefix="body-tracker-bench-") as tmp:
        for i, (name, count, backward, runs) in enumerate(cases):
            r = capture_track(
                root, os.path.join(tmp, f"{i}.csv"), replace(config), count, backward, runs
            )
            r.update(case=name, model=model, seed=seed, threads=threads)
            rows.append(r)
            if not as_json:
                _print_capture_row(r)
    if as_json:
        print(json.dumps({"machine": _machine(), "results": rows}, indent=2))
    return rows


def _machine() -> dict:
    return {
        "python": platform.python_version(),
        "cpus": os.cpu_count(),
        "processor": platform.machine(),
    }


def _print_capture_row(r: dict) -> None:
    cpu = r["phases_cpu_ms_per_frame"]
    total = sum(cpu.values()) or 1.0
    print(
        f"{r['case']}: model {r['model']}, seed {r['seed']}, {r['threads']} thread(s), "
        f"{r['frames']} frames"
    )
    print(
        f"  {r['cpu_s_per_frame'] * 1000:.0f} CPU ms and {r['wall_s_per_frame'] * 1000:.0f} "
        f"wall ms per frame, start-up included ({r['start_up_s']:.1f} s before the first "
        f"step); peak RSS {r['peak_rss_mb']:.0f} MB"
    )
    print(
        f"  error against {r['reference']}: {r['mean_mm']:.1f} mm mean, worst frame "
        f"{r['worst_frame_mm']:.1f} mm"
    )
    print(f"  {'phase, per frame':20s} {'CPU ms':>8s} {'share':>6s} {'wall ms':>8s}")
    for k in PHASES:
        if k in cpu:
            print(
                f"  {k:20s} {cpu[k]:8.1f} {cpu[k] / total:6.1%} "
                f"{r['phases_wall_ms_per_frame'][k]:8.1f}"
            )
    print(f"  {'all':20s} {total:8.1f}")
