"""``body-tracker bench``: milliseconds per frame for a few particle counts and models.

Renders a short synthetic sequence (seed 1) into a temporary directory, then times
tracker steps on it.  Figures are medians over the frames after the first (the first
frame only captures templates).  Timings on a shared machine are noisy: compare
ratios measured in one run, not absolute figures across runs.
"""

from __future__ import annotations

import json
import os
import platform
import tempfile

import numpy as np

from .calibration import load_calibration
from .joints import read_joints
from .measurements import MEASUREMENTS
from .mobo import MoboSequence
from .tracker import Tracker, TrackerConfig


def run_bench(particles=("250", "1000", "2000"), models=("lower_body", "walking"), frames: int = 5,
              as_json: bool = False, seed: int = 1) -> list[dict]:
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
        for model in models:
            measurements = MEASUREMENTS if model in ("walking", "full") else ("edge", "background")
            for n in (int(p) for p in particles):
                cfg = TrackerConfig(model=model, particles=n, measurements=tuple(measurements), seed=seed)
                tracker = Tracker(cfg, cams, init, backgrounds)
                times = [tracker.step(img).seconds for img in images][1:]
                rows.append({"model": model, "dof": tracker.model.dim, "particles": n, "layers": cfg.layers,
                             "measurements": list(measurements), "cameras": len(cams), "frames": len(times),
                             "median_ms": 1000 * float(np.median(times)), "min_ms": 1000 * float(np.min(times)),
                             "ms_per_1000_particles": 1000 * float(np.median(times)) * 1000 / n})
    if as_json:
        print(json.dumps({"machine": {"python": platform.python_version(), "cpus": os.cpu_count(),
                                      "processor": platform.machine()}, "results": rows}, indent=2))
    else:
        print(f"{'model':12s} {'dof':>3s} {'particles':>9s} {'layers':>6s} {'median ms':>10s} {'min ms':>8s} "
              f"{'ms/1000 p':>10s}")
        for r in rows:
            print(f"{r['model']:12s} {r['dof']:3d} {r['particles']:9d} {r['layers']:6d} {r['median_ms']:10.1f} "
                  f"{r['min_ms']:8.1f} {r['ms_per_1000_particles']:10.1f}")
    return rows
