#!/usr/bin/env python3
# SPDX-License-Identifier: BSD-3-Clause
"""Track the shared real capture with several tracker seeds and print what each gives.

    python scripts/capture.py CACHE [--data DIR] [--seeds 0-8] [--jobs 2] [--frames N]
                              [--lost-mm 90] [-- TRACK_OPTIONS ...]

The capture (../shared/data/pose2sim_balancing: four calibrated cameras, one person on a
treadmill, Pose2Sim's triangulated keypoints as the reference) is imported once into
CACHE/capture, at half size with the import's defaults (the cameras' starts found from
the keypoints, as a user gets them), unless CACHE holds that import already (its stamp,
capture.json, says so).  Then one ``body-tracker track`` per seed (the ``full`` model,
the peer's first row as the initial pose, one thread each, ``--jobs`` at a time, the
options after ``--`` added) is compared with the peer's keypoints.

Printed: per seed the mean, median and worst frame (mm) and the CPU seconds per frame;
over the seeds the mean, median and worst of the seeds' means, the seeds whose mean is
over ``--lost-mm`` (a run that lost a limb for good, on this capture mostly the leg the
person stands on) and each joint's mean.  The run-to-run spread on this capture is wide:
compare settings by the median and the lost count over many seeds, never by one.
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path
import statistics
import subprocess
import sys

from body_tracker.errors import InputError

DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "pose2sim_balancing"
VIDEOS = [f"cam0{k}.mp4" for k in range(1, 5)]
CALIB, TRC = "Calib_qualisys.toml", "BalancingTrial_0-100.trc"
SCALE = 0.5
SUBJECT, WALK = "00001", "trial"


def import_once(data: Path, cache: Path) -> Path:
    """The capture imported into ``cache``/capture (done again only if its options changed)."""
    from body_tracker.importer import ImportJob, import_footage

    root = cache / "capture"
    stamp = {"data": str(data.resolve()), "sync": "auto", "scale": SCALE}
    stamp_file = root / "capture.json"
    if stamp_file.is_file() and json.loads(stamp_file.read_text()) == stamp:
        return root
    stamp_file.unlink(missing_ok=True)  # the import replaces only a sequence's own files
    for name in (*VIDEOS, CALIB, TRC):
        if not (data / name).is_file():
            raise InputError(f"--data: {data / name} not found (the shared capture)")
    import_footage(
        ImportJob(
            videos=[str(data / v) for v in VIDEOS],
            calib=data / CALIB,
            out=root,
            trc=data / TRC,
            scale=SCALE,
            overwrite=True,
            notice=lambda line: print(f"# import: {line}", file=sys.stderr),
        )
    )
    stamp_file.write_text(json.dumps(stamp))
    return root


def track_command(root: Path, seed: int, out: Path, frames: int | None, extra: list) -> list:
    from body_tracker.calibration import load_calibration

    options = {
        "--mobo": root,
        "--subject": SUBJECT,
        "--walk": WALK,
        "--cameras": ",".join(load_calibration(root / "calibration.yaml").cameras),
        "--calib": root / "calibration.yaml",
        "--init": root / "joints.csv",
        "--model": "full",
        "--threads": 1,
        "--seed": seed,
        "--out": out,
    }
    if frames is not None:
        options["--frames"] = frames
    cmd = [sys.executable, "-m", "body_tracker.cli", "track", "--quiet"]
    for flag, value in options.items():
        cmd += [flag, value]
    return [str(c) for c in cmd + extra]


def run_seeds(root: Path, runs: Path, seeds: list, jobs: int, frames, extra) -> dict:
    """Map each seed to (exit status, CPU seconds), ``jobs`` runs at a time; logs in ``runs``."""
    pending, active, done = list(seeds), {}, {}
    while pending or active:
        while pending and len(active) < jobs:
            s = pending.pop(0)
            log = open(runs / f"s{s}.log", "w")
            cmd = track_command(root, s, runs / f"s{s}.csv", frames, extra)
            proc = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT)
            active[proc.pid] = (s, log, proc)
        pid, status, usage = os.wait4(-1, 0)  # the finished child's own CPU time
        if pid in active:
            s, log, proc = active.pop(pid)
            log.close()
            proc.returncode = os.waitstatus_to_exitcode(status)  # reaped here, not by Popen
            done[s] = (proc.returncode, usage.ru_utime + usage.ru_stime)
    return done


def parse_seeds(text: str) -> list:
    seeds = []
    for part in text.split(","):
        lo, _, hi = part.partition("-")
        seeds += list(range(int(lo), int(hi) + 1)) if hi else [int(lo)]
    return seeds


def main(argv=None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    extra = argv[argv.index("--") + 1 :] if "--" in argv else []
    argv = argv[: argv.index("--")] if "--" in argv else argv
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("cache", type=Path, help="directory for the import and the runs")
    p.add_argument("--data", type=Path, default=DATA, help="the shared capture's directory")
    p.add_argument("--seeds", default="0-8", help="tracker seeds: 0-8 or 0,3,5")
    p.add_argument("--jobs", type=int, default=2, help="runs at a time")
    p.add_argument("--frames", type=int, default=None, help="track only the first N frames")
    p.add_argument("--lost-mm", type=float, default=90.0, help="a seed's mean above it: lost")
    p.add_argument("--name", default="runs", help="subdirectory of CACHE for this setting")
    args = p.parse_args(argv)
    try:
        seeds = parse_seeds(args.seeds)
    except ValueError:
        print(
            f"capture.py: error: --seeds: expected 0-8 or 0,3,5, not {args.seeds!r}",
            file=sys.stderr,
        )
        return 2
    if args.jobs < 1:
        print("capture.py: error: --jobs: at least 1", file=sys.stderr)
        return 2
    try:
        root = import_once(args.data, args.cache)
    except InputError as e:
        print(f"capture.py: error: {e}", file=sys.stderr)
        return 2
    from body_tracker.evaluation import evaluate
    from body_tracker.joints import read_joints

    runs = args.cache / args.name
    runs.mkdir(parents=True, exist_ok=True)
    print(f"# {len(seeds)} seeds, options: {' '.join(extra) or '(the defaults)'}")
    done = run_seeds(root, runs, seeds, args.jobs, args.frames, extra)
    truth = read_joints(root / "joints.csv")
    means, joints, failed = {}, {}, []
    print("seed  mean_mm  median_mm  worst_mm  cpu_s_per_frame")
    for s in seeds:
        code, cpu = done[s]
        if code != 0:
            failed.append(s)
            print(f"{s:4d}  failed (exit {code}; {runs / f's{s}.log'})")
            continue
        ev = evaluate(read_joints(runs / f"s{s}.csv"), truth)
        means[s] = ev.mean_mm
        for k, v in ev.per_joint_mm.items():
            joints.setdefault(k, []).append(v)
        print(
            f"{s:4d}  {ev.mean_mm:7.1f}  {ev.median_mm:9.1f}  {ev.max_frame_mm:8.1f}  "
            f"{cpu / ev.frames:15.2f}"
        )
    if means:
        m = list(means.values())
        lost = [s for s, v in means.items() if v > args.lost_mm]
        print(
            f"over {len(m)} seeds: mean {statistics.mean(m):.1f} mm, median "
            f"{statistics.median(m):.1f}, worst {max(m):.1f}; lost (mean > {args.lost_mm:g} "
            f"mm): {len(lost)}" + (f" (seeds {', '.join(map(str, lost))})" if lost else "")
        )
        print(
            "per joint (mm): "
            + ", ".join(f"{k} {statistics.mean(v):.0f}" for k, v in joints.items())
        )
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
