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
