#!/usr/bin/env python3
# SPDX-License-Identifier: BSD-3-Clause
"""Render the stress suite and print the commands that track and evaluate it.

    python scripts/stress.py CACHE [--seeds 1,2,3] [--frames 60] [--configs NAME,...]
                             [--particles 2000] [--model walking] [--no-render]

For every seed and configuration (see CONFIGS) the sequence is rendered into
CACHE/NAME/seedS unless that directory already holds one rendered with the same
options by this renderer (its stamp, stress.json, says so).  Then the
``body-tracker track`` and ``body-tracker eval`` command lines are printed, one pair
per sequence, with the suite's settings (docs/experiments/stress.md: walking model,
default measurements, 2000 particles, initial pose from the first ground-truth row); this
script runs no tracking.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
import shlex
import sys
import time

from body_tracker.errors import InputError
from body_tracker.synth import RENDERER_VERSION, synthesize

SUBJECT, WALK = "04002", "slowWalk"
CAMERAS = ("vr03_7", "vr05_7", "vr07_7")

# name -> ``body-tracker synth`` stress options
CONFIGS = {
    "plain": [],
    "same_colour": ["--same-colour", "legs,arms"],
    "light_occluder": ["--light-step", "30:0.5", "--occluder", CAMERAS[0]],  # the side camera
    "body_shape": ["--stature", "1.92", "--build", "heavy", "--elliptical-torso"],
    "room2": ["--room", "2"],
}


def _stress(options: list[str]):
    """The Stress of a list of ``synth`` options, parsed as the command line parses them."""
    from body_tracker.cli import build_parser, synth_stress

    return synth_stress(build_parser().parse_args(["synth", "unused", *options]))


def render(root: Path, seed: int, frames: int, options: list[str]) -> float | None:
    """Render one sequence into ``root`` unless it is there already.

    Returns the seconds it took, or None.
    """
    stamp = {"renderer": RENDERER_VERSION, "seed": seed, "frames": frames, "options": options}
    stamp_file = root / "stress.json"
    if stamp_file.is_file() and json.loads(stamp_file.read_text()) == stamp:
        return None
    start = time.monotonic()
    synthesize(
        root,
        frames=frames,
        seed=seed,
        subject=SUBJECT,
        walk=WALK,
        cameras=CAMERAS,
        stress=_stress(options),
    )
    stamp_file.write_text(json.dumps(stamp))
    return time.monotonic() - start


def commands(root: Path, seed: int, particles: int, model: str) -> list[str]:
    result = root / "result.csv"
    track = [
        "body-tracker",
        "track",
        "--mobo",
        root,
        "--subject",
        SUBJECT,
        "--walk",
        WALK,
        "--cameras",
        ",".join(CAMERAS),
        "--calib",
        root / "calibration.yaml",
        "--init",
        root / "ground_truth.csv",
        "--out",
        result,
        "--model",
        model,
        "--particles",
        particles,
        "--seed",
        seed,
        "--quiet",
    ]
    evaluate = ["body-tracker", "eval", result, root / "ground_truth.csv", "--json"]
    return [shlex.join(map(str, track)), shlex.join(map(str, evaluate))]


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("cache", type=Path, help="directory for the rendered sequences")
    p.add_argument("--seeds", default="1,2,3")
    p.add_argument("--frames", type=int, default=60)
    p.add_argument(
        "--configs",
        default=",".join(CONFIGS),
        help="comma-separated subset of " + ",".join(CONFIGS),
    )
    p.add_argument("--particles", type=int, default=2000)
    p.add_argument("--model", default="walking")
    p.add_argument("--no-render", action="store_true", help="only print the commands")
    args = p.parse_args(argv)
    names = [n for n in args.configs.split(",") if n]
    unknown = [n for n in names if n not in CONFIGS]
    if unknown:
        print(
            f"stress.py: error: --configs: no configuration {', '.join(unknown)}", file=sys.stderr
        )
        return 2
    try:
        seeds = [int(s) for s in args.seeds.split(",") if s]
    except ValueError:
        print(f"stress.py: error: --seeds: expected integers, not {args.seeds!r}", file=sys.stderr)
        return 2
    try:  # refuse a bad configuration before rendering anything
        for name in names:
            _stress(CONFIGS[name]).check(args.frames, CAMERAS)
    except InputError as e:
        print(f"stress.py: error: {e}", file=sys.stderr)
        return 2
    lines = []
    for name in names:
        for seed in seeds:
            root = args.cache / name / f"seed{seed}"
            if not args.no_render:
                seconds = render(root, seed, args.frames, CONFIGS[name])
                took = "cached" if seconds is None else f"rendered in {seconds:.1f} s"
                print(
                    f"# {name} seed {seed}: {args.frames} frames {took} "
                    f"({' '.join(CONFIGS[name]) or 'plain'})",
                    file=sys.stderr,
                )
            lines += [f"# {name} seed {seed}", *commands(root, seed, args.particles, args.model)]
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
