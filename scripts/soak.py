#!/usr/bin/env python3
# SPDX-License-Identifier: BSD-3-Clause
"""Soak run: the three nodes on a looping replay for N minutes (not a test).

    .venv/bin/python scripts/soak.py [--minutes 10] [--frames 20] [--particles 50] [--domain 130]

Renders a short synthetic sequence (or uses --sequence DIR holding one), starts the
synchronizer, the tracker (lower_body, edge, newest set kept) and the replay (looping,
so time goes back every loop) as separate processes on a loopback-only DDS domain,
listens to /diagnostics, and prints each node's resident memory (RSS) after a warm-up
and at the end, and the sets emitted by the synchronizer and processed / skipped by
the tracker.  Memory that keeps growing over a long run shows up as the end figure
well above the start one.
"""

from __future__ import annotations

import argparse
from pathlib import Path
import subprocess
import sys
import tempfile
import threading
import time

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from body_tracker.pipeline import node_command, ros_param, stop_nodes  # noqa: E402
from body_tracker.rosenv import confine_this_process, loopback_environment  # noqa: E402


def rss_mb(pid: int) -> float:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024.0
    return float("nan")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--minutes", type=float, default=10.0)
    ap.add_argument(
        "--warmup", type=float, default=30.0, help="seconds before the first RSS sample"
    )
    ap.add_argument("--frames", type=int, default=20, help="frames of the looped sequence")
    ap.add_argument("--particles", type=int, default=50)
    ap.add_argument("--rate", type=float, default=1.0)
    ap.add_argument("--domain", type=int, default=130)
    ap.add_argument("--sequence", default=None, help="a sequence written by body-tracker synth")
    ap.add_argument(
        "--logs", default=None, help="directory for the node logs (default: a temporary one)"
    )
    args = ap.parse_args()

    work = Path(tempfile.mkdtemp(prefix="body_tracker_soak_"))
    logs = Path(args.logs) if args.logs else work / "logs"
    logs.mkdir(parents=True, exist_ok=True)
    if args.sequence:
        seq = Path(args.sequence)
    else:
        from body_tracker.synth import synthesize

        seq = work / "seq"
        synthesize(seq, frames=args.frames, seed=1)
    calib, truth = seq / "calibration.yaml", seq / "ground_truth.csv"
    from body_tracker.calibration import load_calibration

    cameras = list(load_calibration(calib).cameras)

    env = loopback_environment(args.domain)
    cmds = {
        "synchronizer": ros_param("cameras", cameras),
        "tracker": ["--params-file", str(calib)]
        + ros_param("initial_pose", truth)
        + ros_param("model", "lower_body")
        + ros_param("particles", args.particles)
        + ros_param("layers", 1)
        + ros_param("measurements", ["edge"])
        + ros_param("progress_period", 60.0),
        "replay": ["--params-file", str(calib)]
        + ros_param("mobo_root", seq)
        + ros_param("subject", "04002")
        + ros_param("walk", "slowWalk")
        + ros_param("loop", True)
        + ros_param("rate", args.rate)
        + ros_param("wait_for_subscribers", 1)
        + ros_param("publish_clock", False),
    }
    procs = {}
    for name, ros_args in cmds.items():
        procs[name] = subprocess.Popen(
            node_command(name, ros_args),
            env=env,
            stdout=open(logs / f"{name}.log", "w"),
            stderr=subprocess.STDOUT,
        )

    confine_this_process(args.domain)
    from diagnostic_msgs.msg import DiagnosticArray
    import rclpy

    rclpy.init()
    node = rclpy.create_node("soak_listener")
    latest: dict = {}
    lock = threading.Lock()

    def keep(arr):
        with lock:
            for st in arr.status:
                latest[st.name.split(":")[0]] = {kv.key: kv.value for kv in st.values}

    node.create_subscription(DiagnosticArray, "/diagnostics", keep, 50)
    stop = threading.Event()
    spinner = threading.Thread(
        target=lambda: [rclpy.spin_once(node, timeout_sec=0.2) for _ in iter(stop.is_set, True)],
        daemon=True,
    )
    spinner.start()

    def snapshot():
        with lock:
            return {k: dict(v) for k, v in latest.items()}

    code = 0
    try:
        t0 = time.monotonic()
        time.sleep(args.warmup)
        for name, p in procs.items():
            if p.poll() is not None:
                print(f"{name} exited early ({p.returncode}); see {logs}", file=sys.stderr)
                return 1
        start = {name: rss_mb(p.pid) for name, p in procs.items()}
        first = snapshot()
        end_at = t0 + args.minutes * 60.0
        while time.monotonic() < end_at:
            time.sleep(5.0)
            dead = [n for n, p in procs.items() if p.poll() is not None]
            if dead:
                print(f"{', '.join(dead)} exited during the soak; see {logs}", file=sys.stderr)
                code = 1
                break
        end = {name: rss_mb(p.pid) for name, p in procs.items() if p.poll() is None}
        last = snapshot()
        minutes = (time.monotonic() - t0) / 60.0
    finally:
        stop_nodes(procs.values(), timeout=30)
        stop.set()
        spinner.join(timeout=2)
        node.destroy_node()
        rclpy.try_shutdown()

    print(
        f"soak: {minutes:.1f} min, {args.frames}-frame loop at rate {args.rate}, "
        f"{args.particles} particles; "
        f"logs in {logs}"
    )
    print(f"{'node':14s} {'RSS after warm-up (MB)':>24s} {'RSS at end (MB)':>16s} {'change':>8s}")
    for name in procs:
        a, b = start.get(name, float("nan")), end.get(name, float("nan"))
        print(f"{name:14s} {a:24.1f} {b:16.1f} {100 * (b - a) / a:+7.1f}%")
    s, t = last.get("synchronizer", {}), last.get("tracker", {})
    s0, t0d = first.get("synchronizer", {}), first.get("tracker", {})
    print(
        f"synchronizer: {s.get('sets', '?')} sets emitted, "
        f"{s.get('resets', '?')} resets (time jumps), "
        f"held_dropped {s.get('held_dropped', '?')}, "
        + ", ".join(f"{c}: {s.get(c + '.dropped', '?')} dropped" for c in cameras)
    )
    print(
        f"tracker: {t.get('sets', '?')} sets processed, "
        f"{t.get('skipped', '?')} skipped (newest kept), "
        f"{t.get('incomplete', '?')} incomplete, {t.get('waiting_dropped', '?')} waiting dropped, "
        f"{t.get('resets', '?')} resets, late {t.get('late', '?')}, "
        f"waiting_sets {t.get('waiting_sets', '?')}"
    )
    print(
        f"after warm-up: synchronizer {s0.get('sets', '?')} sets, "
        f"tracker {t0d.get('sets', '?')} processed"
    )
    print("exit codes: " + ", ".join(f"{n} {p.returncode}" for n, p in procs.items()))
    return code


if __name__ == "__main__":
    raise SystemExit(main())
