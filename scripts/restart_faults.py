#!/usr/bin/env python3
# SPDX-License-Identifier: BSD-3-Clause
"""Fault run: the synchronizer killed (SIGKILL) and restarted under a looping replay (not a test).

    .venv/bin/python scripts/restart_faults.py [--restarts 20] [--frames 20] [--particles 200]

Renders a short synthetic sequence (or uses --sequence DIR holding one), starts the
tracker (walking model, newest set kept, its estimates appended to a CSV), the
synchronizer and the replay (looping) as separate processes on a loopback-only DDS
domain of its own, then ``--restarts`` times: waits until the tracker publishes,
kills the synchronizer with SIGKILL, waits until the tracker has gone quiet, starts a
new synchronizer and measures the time until the tracker publishes ``joint_states``
again.  Each restart's outage (from the kill) and its delay (from the restart) is
printed, then a summary; the exit status is 1 when any restart was not followed by
an estimate within ``--limit`` seconds (10), 0 otherwise.
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path
import random
import re
import statistics
import subprocess
import sys
import tempfile
import threading
import time

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from body_tracker.pipeline import node_command, ros_param, stop_nodes  # noqa: E402
from body_tracker.rosenv import confine_this_process, loopback_environment  # noqa: E402


class Arrivals:
    """Monotonic arrival times of the messages on one topic (filled by a subscription)."""

    def __init__(self):
        self.times: list[float] = []
        self._lock = threading.Lock()

    def __call__(self, _msg) -> None:
        with self._lock:
            self.times.append(time.monotonic())

    def last(self) -> float:
        with self._lock:
            return self.times[-1] if self.times else -1.0

    def count_since(self, t: float) -> int:
        with self._lock:
            return sum(1 for x in self.times if x > t)

    def first_after(self, t: float) -> float | None:
        with self._lock:
            return next((x for x in self.times if x > t), None)


def wait(predicate, timeout: float, procs=()) -> bool:
    """Poll ``predicate`` until true (True) or ``timeout`` seconds pass (False)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        dead = [name for name, p in procs if p.poll() is not None]
        if dead:
            raise SystemExit(f"{', '.join(dead)} exited (see the logs)")
        time.sleep(0.02)
    return False


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--restarts", type=int, default=20)
    ap.add_argument("--limit", type=float, default=10.0, help="seconds allowed after a restart")
    ap.add_argument(
        "--give-up", type=float, default=40.0, help="seconds to wait for an estimate at most"
    )
    ap.add_argument("--frames", type=int, default=20, help="frames of the looped sequence")
    ap.add_argument("--fps", type=float, default=15.0, help="the replay's frame rate")
    ap.add_argument("--particles", type=int, default=200)
    ap.add_argument("--model", default="walking")
    ap.add_argument(
        "--silent-after", type=float, default=None, help="the tracker's silent_after, seconds"
    )
    ap.add_argument(
        "--quiet",
        type=float,
        default=1.5,
        help="seconds without estimates after the kill before the restart (longer than a "
        "step: an estimate after the restart then comes from the new synchronizer's sets)",
    )
    ap.add_argument("--down", type=float, default=0.0, help="further seconds before the restart")
    ap.add_argument(
        "--jitter", type=float, default=2.0, help="random wait before each kill, seconds at most"
    )
    ap.add_argument(
        "--dump-stacks", action="store_true", help="on a failed restart: the nodes' stacks (gdb)"
    )
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--domain", type=int, default=140 + os.getpid() % 90)
    ap.add_argument("--nice", type=int, default=5, help="niceness of the node processes")
    ap.add_argument(
        "--profile", default=None, help="a Fast DDS profile (default: the package's own)"
    )
    ap.add_argument("--sequence", default=None, help="a sequence written by body-tracker synth")
    ap.add_argument(
        "--logs", default=None, help="directory for the node logs (default: a temporary one)"
    )
    args = ap.parse_args()
    rng = random.Random(args.seed)

    work = Path(tempfile.mkdtemp(prefix="body_tracker_faults_"))
    logs = Path(args.logs) if args.logs else work / "logs"
    logs.mkdir(parents=True, exist_ok=True)
    if args.sequence:
        seq = Path(args.sequence)
    else:
        from body_tracker.synth import synthesize

        seq = work / "seq"
        synthesize(seq, frames=args.frames, seed=1, fps=args.fps)
    calib, truth = seq / "calibration.yaml", seq / "ground_truth.csv"
    from body_tracker.calibration import load_calibration

    cameras = list(load_calibration(calib).cameras)
    env = loopback_environment(args.domain)
    if args.profile:
        env["FASTDDS_DEFAULT_PROFILES_FILE"] = str(Path(args.profile).resolve())
    sync_args = ros_param("cameras", cameras)
    tracker_args = (
        ["--params-file", str(calib)]
        + ros_param("initial_pose", truth)
        + ros_param("model", args.model)
        + ros_param("particles", args.particles)
        + ros_param("output_csv", work / "estimates.csv")
        + ros_param("fps", args.fps)
        + ros_param("progress_period", 0.0)
    )
    if args.silent_after is not None:
        tracker_args += ros_param("silent_after", args.silent_after)
    replay_args = (
        ["--params-file", str(calib)]
        + ros_param("mobo_root", seq)
        + ros_param("subject", "04002")
        + ros_param("walk", "slowWalk")
        + ros_param("fps", args.fps)
        + ros_param("loop", True)
        + ros_param("wait_for_subscribers", 1)
        + ros_param("publish_clock", False)
    )
    procs: dict = {}
    starts = {"synchronizer": 0}

    def start(name: str, ros_args: list[str]) -> subprocess.Popen:
        label = name if name != "synchronizer" else f"synchronizer-{starts['synchronizer']}"
        starts["synchronizer"] += name == "synchronizer"
        p = subprocess.Popen(
            ["nice", "-n", str(args.nice), *node_command(name, ros_args)],
            env=env,
            stdout=open(logs / f"{label}.log", "w"),
            stderr=subprocess.STDOUT,
        )
        procs[name] = p
        return p

    shm_before = shm_usage()
    start("tracker", tracker_args)
    start("synchronizer", sync_args)
    start("replay", replay_args)

    confine_this_process(args.domain)
    os.environ["FASTDDS_DEFAULT_PROFILES_FILE"] = env["FASTDDS_DEFAULT_PROFILES_FILE"]
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from sensor_msgs.msg import JointState

    rclpy.init()
    node = rclpy.create_node("restart_faults")
    estimates = Arrivals()
    node.create_subscription(JointState, "/joint_states", estimates, 10)
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    spinner = threading.Thread(target=executor.spin, daemon=True)
    spinner.start()

    def alive():
        return [(n, p) for n, p in procs.items()]

    rows: list[tuple[int, float | None, float | None]] = []
    code = 0
    try:
        if not wait(lambda: estimates.last() > 0, 180.0, alive()):
            print(f"the tracker never published; see {logs}", file=sys.stderr)
            return 1
        for k in range(1, args.restarts + 1):
            # tracking steadily: three estimates since the last restart, the last one recent
            since = time.monotonic()
            steady = wait(
                lambda: (
                    estimates.count_since(since) >= 3 and time.monotonic() - estimates.last() < 1.0
                ),
                60.0,
                alive(),
            )
            if not steady:  # the last restart left it silent: restart again all the same
                print(f"restart {k}: the tracker is not publishing steadily; restarting anyway")
            time.sleep(rng.uniform(0.0, args.jitter))
            sync = procs.pop("synchronizer")
            sync.kill()
            t_kill = time.monotonic()
            sync.wait()
            # the tracker finishes the sets it holds: it has been quiet for longer than a step
            wait(lambda: time.monotonic() - max(estimates.last(), t_kill) > args.quiet, 20.0)
            time.sleep(args.down)
            t_start = time.monotonic()
            start("synchronizer", sync_args)
            wait(lambda: estimates.first_after(t_start) is not None, args.give_up, alive())
            t_back = estimates.first_after(t_start)
            outage = None if t_back is None else t_back - t_kill
            delay = None if t_back is None else t_back - t_start
            rows.append((k, outage, delay))
            ok = delay is not None and delay <= args.limit
            code |= not ok
            if not ok and args.dump_stacks:
                dump_stacks(procs, logs / f"stacks-{k}")
            print(
                f"restart {k:2d}: "
                + (
                    f"estimates again {delay:5.2f} s after the restart "
                    f"(outage {outage:5.2f} s from the kill)"
                    if delay is not None
                    else f"no estimate within {args.give_up:g} s"
                )
                + ("" if ok else "  <- FAILED"),
                flush=True,
            )
    finally:
        stop_nodes(procs.values(), timeout=30)
        executor.shutdown()
        spinner.join(timeout=5)
        node.destroy_node()
        rclpy.try_shutdown()

    delays = [d for _, _, d in rows if d is not None]
    outages = [o for _, o, _ in rows if o is not None]
    within = sum(1 for d in delays if d <= args.limit)
    print(
        f"restart_faults: {within} of {len(rows)} restarts followed by estimates within "
        f"{args.limit:g} s ({args.frames}-frame loop at {args.fps:g} fps, {args.model}, "
        f"{args.particles} particles, domain {args.domain}); logs in {logs}"
    )
    if delays:
        print(
            f"after the restart: median {statistics.median(delays):.2f} s, "
            f"min {min(delays):.2f} s, max {max(delays):.2f} s; "
            f"outage from the kill: median {statistics.median(outages):.2f} s, "
            f"min {min(outages):.2f} s, max {max(outages):.2f} s"
        )
    tracker_log = (logs / "tracker.log").read_text()
    warned = len(re.findall(r"WARN.*publishers matched but no images", tracker_log))
    recovered = len(re.findall(r"INFO.*images arrive again", tracker_log))
    shm_errors = sum(
        len(re.findall(r"open_and_lock_file failed", p.read_text())) for p in logs.glob("*.log")
    )
    files, mb = shm_usage()
    print(
        f"tracker: {warned} silence warnings, {recovered} recoveries told; "
        f"'open_and_lock_file failed' in the logs: {shm_errors}; Fast DDS files in /dev/shm: "
        f"{shm_before[0]} ({shm_before[1]:.1f} MB) before, {files} ({mb:.1f} MB) after"
    )
    return code


def dump_stacks(procs: dict, prefix: Path) -> None:
    """Each node's Python and native stacks into ``<prefix>-<node>.txt`` (needs gdb)."""
    for name, p in procs.items():
        if p.poll() is not None:
            continue
        version = f"{sys.version_info[0]}.{sys.version_info[1]}"
        helper = Path(sys.base_prefix) / "bin" / f"python{version}-gdb.py"
        cmd = ["gdb", "-p", str(p.pid), "-batch", "-iex", f"add-auto-load-safe-path {helper}"]
        cmd += ["-ex", "thread apply all py-bt", "-ex", "thread apply all bt 15"]
        try:
            out = subprocess.run(cmd, capture_output=True, text=True, timeout=120).stdout
        except (OSError, subprocess.TimeoutExpired) as e:
            out = f"no stacks: {e}"
        Path(f"{prefix}-{name}.txt").write_text(out)


def shm_usage() -> tuple[int, float]:
    """Fast DDS's files in /dev/shm: how many, and the MB they hold."""
    files, size = 0, 0
    for p in Path("/dev/shm").glob("*fastdds_*"):
        try:
            size += p.stat().st_blocks * 512
        except OSError:
            continue
        files += 1
    return files, size / 1e6


if __name__ == "__main__":
    raise SystemExit(main())
