# SPDX-License-Identifier: BSD-3-Clause
"""The whole pipeline on the embedded default: ``body-tracker demo``.

1. Render a synthetic MoBo sequence with ground truth (:mod:`body_tracker.synth`),
   unless the output directory already holds one for the same seed and length.
2. Start the three real nodes as separate processes, DDS confined to loopback on a
   domain of this run's own: ``synchronizer``, ``tracker`` (every set processed,
   the joints CSV and overlay pictures written) and ``replay`` (the MoBo sequence with
   its calibration from the parameter file, started paused).
3. Wait until the graph is connected (the synchronizer hears the cameras, the tracker
   hears the synchronizer), then resume the replay through its ``~/resume`` service.
4. When the tracker has processed every frame, stop the nodes, and report the
   accuracy against the ground truth and the frames per second reached.  If some sets
   never reach the tracker (a lost message), the run ends once playback has finished
   and the tracker has written nothing for ``idle`` seconds, and says how many frames
   it got.
"""

from __future__ import annotations

from dataclasses import dataclass
import json
import math
import os
from pathlib import Path
import signal
import subprocess
import sys
import time
from typing import Any

from .calibration import load_calibration
from .errors import InputError
from .evaluation import evaluate
from .joints import read_joints
from .mobo import MoboSequence, remove_sequence, sequence_files
from .rosenv import loopback_environment
from .topics import SYNCHRONIZED, camera_topic

NODES = ("synchronizer", "tracker", "replay")
FPS = 30.0  # MoBo's frame rate, at which the replay stamps and plays the sequence
# seconds the three nodes may take to start and connect: the first start after an install
# imports numpy, scipy, OpenCV and numba from a cold disk and loads the tracker's loops (a
# fresh clone's first demo took over 60 s on a 2-core machine); a node that exits instead
# is reported at once
CONNECT_TIMEOUT = 300.0


@dataclass
class PipelineResult:
    frames: int
    seconds: float
    fps: float
    mean_mm: float
    max_frame_mm: float
    result_csv: Path
    overlays: Path
    logs: Path


def node_command(name: str, ros_args: list[str]) -> list[str]:
    """The command line of node ``name``, started as its executable starts it (launcher)."""
    return [sys.executable, "-m", "body_tracker.launcher", name, "--ros-args", *ros_args]


def ros_param(name: str, value) -> list[str]:
    if isinstance(value, bool):
        text = "true" if value else "false"
    elif isinstance(value, (list, tuple)):
        text = "[" + ",".join("'" + str(v).replace("'", "''") + "'" for v in value) + "]"
    elif isinstance(value, (int, float)):
        text = repr(value)
    else:  # quoted: ROS reads a bare 04002 as an integer
        text = "'" + str(value).replace("'", "''") + "'"
    return ["-p", f"{name}:={text}"]


def _wait_for_graph(cameras, domain_id: int, timeout: float, procs) -> None:
    """Wait for the graph to connect, then resume the replay.

    Block until every image topic has the synchronizer and every synchronized topic
    the tracker as subscriber, then resume the replay.
    """
    os.environ.update(loopback_environment(domain_id))
    import rclpy
    from std_srvs.srv import Trigger

    rclpy.init(args=None)
    node = rclpy.create_node("body_tracker_demo")
    try:
        deadline = time.monotonic() + timeout
        client: Any = node.create_client(Trigger, "/replay/resume")
        wanted = [camera_topic(c, absolute=True) for c in cameras] + [
            camera_topic(c, prefix=SYNCHRONIZED, absolute=True) for c in cameras
        ]
        while True:
            for name, p in procs.items():
                if p.poll() is not None:
                    raise InputError(
                        f"the {name} node exited early (status {p.returncode}); see its log"
                    )
            if all(node.count_subscribers(t) > 0 for t in wanted) and client.service_is_ready():
                break
            if time.monotonic() > deadline:
                raise InputError(f"the nodes did not connect within {timeout:.0f} s")
            rclpy.spin_once(node, timeout_sec=0.2)
        future = client.call_async(Trigger.Request())
        rclpy.spin_until_future_complete(node, future, timeout_sec=10.0)
        result = future.result() if future.done() else None
        if result is None or not result.success:
            raise InputError("the replay node did not resume")
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


def _wait_for_tracker(
    procs, result_csv: Path, played: float, deadline: float, idle: float, frames: int, quiet: bool
):
    """The tracker's exit status, or None while it runs.

    The tracker's exit status once it has done ``exit_after`` frames, or None when
    playback has ended (at monotonic time ``played``) and the tracker's output has not
    grown for ``idle`` seconds.
    """
    size, changed = -1, time.monotonic()
    while True:
        code = procs["tracker"].poll()
        if code is not None:
            return code
        now = time.monotonic()
        current = result_csv.stat().st_size if result_csv.exists() else 0
        if current != size:
            size, changed = current, now
        if now > played and now - changed > idle:
            if not quiet:
                got = (
                    max(0, len(result_csv.read_text().splitlines()) - 1)
                    if result_csv.exists()
                    else 0
                )
                print(
                    f"playback ended and the tracker was idle for {idle:.0f} s: it got {got} of "
                    f"{frames} frames (see the synchronizer's log for lost sets)",
                    file=sys.stderr,
                )
            return None
        if now > deadline:
            raise InputError(f"the tracker did not finish {frames} frames in time")
        time.sleep(0.5)


def _start_nodes(args: dict, env: dict, logs: Path, procs: dict) -> None:
    """Start each of NODES with its arguments ``args[name]``, its log in ``logs``.

    Into ``procs`` (name -> process) as each starts, so that the caller stops what started.
    """
    for name in NODES:
        log = open(logs / f"{name}.log", "w")
        procs[name] = subprocess.Popen(
            node_command(name, args[name]), env=env, stdout=log, stderr=subprocess.STDOUT
        )


def stop_nodes(procs, timeout: float = 10.0) -> None:
    """Stop the node processes.

    Ctrl-C every node process still running (they shut down cleanly), then wait;
    kill what has not ended after ``timeout`` seconds.
    """
    procs = list(procs)
    for p in procs:
        if p.poll() is None:
            p.send_signal(signal.SIGINT)
    for p in procs:
        try:
            p.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            p.kill()


def _compile_sample_loops(cameras, joints, model: str, measurements) -> None:
    """Compile the tracker's sample loops before the nodes start.

    Compile (the first time on a machine) the tracker's sample loops here, so that the
    tracker node starts from numba's on-disk cache instead of compiling while the graph waits.
    """
    from .fitting import fit_body
    from .measurements import warm_up

    body, state = fit_body(model, joints)
    warm_up(cameras[0], body.limb_geometry(state[None]), tuple(measurements))


def run_pipeline(
    out: Path,
    frames: int = 60,
    seed: int = 1,
    particles: int = 1000,
    model: str = "lower_body",
    measurements=("edge", "background"),
    layers: int = 3,
    rate: float = 1.0,
    timeout: float = 1800.0,
    idle: float = 60.0,
    quiet: bool = False,
) -> PipelineResult:
    from .synth import RENDERER_VERSION, synthesize

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    data = out / "sequence"
    stamp_file = data / "synth.json"
    subject, walk = "04002", "slowWalk"
    # the cached sequence is reused only if it was rendered by this very renderer
    wanted = {
        "frames": frames,
        "seed": seed,
        "subject": subject,
        "walk": walk,
        "renderer": RENDERER_VERSION,
    }
    if not (stamp_file.is_file() and json.loads(stamp_file.read_text()) == wanted):
        if data.is_dir():  # a shorter sequence over a longer one would leave a mixture
            _, others = sequence_files(data)
            if others:
                raise InputError(
                    f"{data}: holds files that are not the demo's sequence "
                    f"({', '.join(others[:3])}); "
                    "move them away or choose another --out"
                )
            remove_sequence(data)
        synthesize(data, frames=frames, seed=seed, subject=subject, walk=walk)
        stamp_file.write_text(json.dumps(wanted))
    calib_path = data / "calibration.yaml"
    truth_path = data / "ground_truth.csv"
    cameras = list(load_calibration(calib_path).cameras)
    seq = MoboSequence(data, subject, walk, cameras)
    backgrounds = [str(seq.background_files(c)[0]) for c in cameras]
    _compile_sample_loops(
        load_calibration(calib_path).select(cameras),
        read_joints(truth_path).positions[0],
        model,
        measurements,
    )
    result_csv = out / "result.csv"
    if result_csv.exists():  # the tracker appends to its output_csv: start this run's afresh
        result_csv.unlink()
    overlays = out / "overlays"
    overlays.mkdir(exist_ok=True)
    logs = out / "logs"
    logs.mkdir(exist_ok=True)
    domain = 10 + (os.getpid() % 80)
    env = loopback_environment(domain)
    args = {
        # every set is kept until the tracker takes it: the history must hold the whole sequence
        "synchronizer": ros_param("cameras", cameras)
        + ros_param("queue_size", frames + 10)
        + ros_param("wait_for_subscribers", 1),
        "tracker": ["--params-file", str(calib_path)]
        + ros_param("initial_pose", truth_path)
        + ros_param("model", model)
        + ros_param("particles", particles)
        + ros_param("measurements", list(measurements))
        + ros_param("layers", layers)
        + ros_param("backgrounds", backgrounds)
        + ros_param("process_every_set", True)
        + ros_param("max_queued_sets", frames + 10)
        + ros_param("exit_after", frames)
        + ros_param("output_csv", result_csv)
        + ros_param("overlay_dir", overlays)
        + ros_param("seed", seed),  # threads: the node's default leaves the other nodes a core
        "replay": ["--params-file", str(calib_path)]
        + ros_param("mobo_root", data)
        + ros_param("subject", subject)
        + ros_param("walk", walk)
        + ros_param("rate", rate)
        + ros_param("start_paused", True)
        + ros_param("wait_for_subscribers", 1)
        + ros_param("fps", FPS),
    }
    procs: dict[str, subprocess.Popen] = {}
    try:
        _start_nodes(args, env, logs, procs)
        _wait_for_graph(cameras, domain, CONNECT_TIMEOUT, procs)
        started = time.monotonic()
        if not quiet:
            print(
                f"pipeline running: {frames} frames, {particles} particles, model {model}",
                file=sys.stderr,
            )
        played = started + frames / (FPS * rate)  # when the replay has published the last frame
        code = _wait_for_tracker(procs, result_csv, played, started + timeout, idle, frames, quiet)
        seconds = time.monotonic() - started
        if code not in (0, None):
            raise InputError(
                f"the tracker node failed (status {code}); see {logs / 'tracker.log'}"
            )
    finally:
        stop_nodes(procs.values())
    result = read_joints(result_csv)
    ev = evaluate(result, read_joints(truth_path))
    return PipelineResult(
        frames=len(result),
        seconds=seconds,
        fps=len(result) / seconds,
        mean_mm=ev.mean_mm,
        max_frame_mm=ev.max_frame_mm,
        result_csv=result_csv,
        overlays=overlays,
        logs=logs,
    )


@dataclass
class LiveResult:
    """What the tracker node did with a sequence replayed at its own rate (:func:`run_live`)."""

    seconds: float  # of playback, from the resume to the nodes' stop
    sets_published: int  # sets the replay's frames make over that time (frames x loops)
    sets_processed: int  # steps the tracker made (its output rows)
    sets_skipped: int  # sets the tracker replaced by a newer one (newest kept)
    start_up_s: float  # from starting the nodes to a connected graph
    first_estimate_s: float  # from the resume to the tracker's first output row
    cpu_ms_per_set: float  # the tracker process's CPU time after start-up per processed set
    peak_rss_mb: float  # the tracker process's peak resident memory
    mean_mm: float  # the processed sets' error against the reference, by frame
    worst_mm: float
    log: Path

    @property
    def fps(self) -> float:
        return self.sets_processed / max(self.seconds, 1e-9)


def _proc_figures(pid: int) -> tuple[float, float]:
    """(CPU seconds, peak RSS MB) of a running process, from /proc (NaN where unknown)."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
        cpu = (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
        status = Path(f"/proc/{pid}/status").read_text()
        rss = next(int(ln.split()[1]) for ln in status.splitlines() if ln.startswith("VmHWM"))
        return cpu, rss / 1024.0
    except (OSError, StopIteration, IndexError, ValueError):
        return float("nan"), float("nan")


def _rows_error(result_csv: Path, truth) -> tuple[int, float, float]:
    """(rows, mean mm, worst row mm) of a node's output CSV against ``truth`` by frame.

    A looped replay writes a frame once per loop, so rows are compared one by one (the
    joints CSV reader takes one row per frame).
    """
    import numpy as np

    from .body import JOINT_NAMES

    if not result_csv.is_file():
        return 0, float("nan"), float("nan")
    lines = result_csv.read_text().splitlines()
    header = lines[0].split(",") if lines else []
    cols = [header.index(f"{j}_{a}") for j in JOINT_NAMES for a in "xyz" if f"{j}_x" in header]
    index = {int(f): i for i, f in enumerate(truth.frames)}
    errors = []
    for line in lines[1:]:
        cells = line.split(",")
        i = index.get(int(cells[0]))
        if i is None:
            continue
        est = np.array([float(cells[c]) for c in cols]).reshape(-1, 3)
        ref = truth.positions[i][[JOINT_NAMES.index(header[c][:-2]) for c in cols[::3]]]
        d = np.linalg.norm(est - ref, axis=1)
        if np.isfinite(d).any():
            errors.append(float(np.nanmean(d)) * 1000.0)
    if not errors:
        return len(lines) - 1, float("nan"), float("nan")
    return len(lines) - 1, float(np.mean(errors)), float(np.max(errors))


def run_live(
    root,
    out,
    seconds: float = 30.0,
    fps: float | None = None,
    params: dict | None = None,
    quiet: bool = False,
) -> LiveResult:
    """Replay the sequence ``root`` through the three nodes as a live camera rig, looping.

    The replay plays the MoBo sequence at ``fps`` (default FPS; the recording's rate,
    e.g. 60 for the shared capture) for ``seconds`` of playback, looping; the
    synchronizer matches the sets; the tracker keeps the newest set
    (``process_every_set`` false, as for live cameras), from the reference's first row
    (joints.csv or ground_truth.csv, started again at each loop: ``on_time_jump``), with
    ``params`` (tracker parameters, e.g. model, background_sets) added.  Returns what
    the tracker processed and skipped, its CPU time and memory, how soon its first
    estimate came, and the error of what it published against the reference.
    """
    from .bench import TRUTHS, find_sequence

    root, out = Path(root), Path(out)
    subject, walk, cameras = find_sequence(root)
    truth_path = next((root / f for f in TRUTHS if (root / f).is_file()), None)
    if truth_path is None:
        raise InputError(f"{root}: no {' or '.join(TRUTHS)} to start from and compare with")
    calib_path = root / "calibration.yaml"
    fps = FPS if fps is None else float(fps)
    truth = read_joints(truth_path)
    MoboSequence(root, subject, walk, cameras)  # refuses a sequence it cannot play
    out.mkdir(parents=True, exist_ok=True)
    result_csv = out / "live.csv"
    result_csv.unlink(missing_ok=True)
    logs = out / "logs"
    logs.mkdir(exist_ok=True)
    tracker_params = {"model": "full", **(params or {})}
    _compile_sample_loops(
        load_calibration(calib_path).select(cameras),
        truth.positions[0],
        str(tracker_params["model"]),
        tuple(tracker_params.get("measurements") or ()) or _default_measurements(tracker_params),
    )
    domain = 10 + (os.getpid() % 80)
    env = loopback_environment(domain)
    args = _live_args(root, subject, walk, cameras, truth_path, result_csv, fps, tracker_params)
    procs: dict[str, subprocess.Popen] = {}
    first = float("nan")
    try:
        t0 = time.monotonic()
        _start_nodes(args, env, logs, procs)
        _wait_for_graph(cameras, domain, CONNECT_TIMEOUT, procs)
        started = time.monotonic()
        start_up = started - t0
        cpu0, _ = _proc_figures(procs["tracker"].pid)  # its start-up: imports, loops loaded
        if not quiet:
            print(f"live replay running for {seconds:.0f} s at {fps:g} sets/s", file=sys.stderr)
        while time.monotonic() < started + seconds:
            if procs["tracker"].poll() is not None:
                raise InputError(
                    f"the tracker node exited (status {procs['tracker'].returncode}); see "
                    f"{logs / 'tracker.log'}"
                )
            if math.isnan(first) and result_csv.is_file():  # the first row after the header
                if len(result_csv.read_text().splitlines()) > 1:
                    first = time.monotonic() - started
            time.sleep(0.1)
        played = time.monotonic() - started
        cpu, rss = _proc_figures(procs["tracker"].pid)
    finally:
        stop_nodes(procs.values())
    rows, mean, worst = _rows_error(result_csv, truth)
    skipped = 0
    for line in (logs / "tracker.log").read_text().splitlines():
        if "sets processed," in line:
            try:
                skipped = int(line.split("sets processed, ", 1)[1].split(" skipped", 1)[0])
            except ValueError:
                pass
    return LiveResult(
        seconds=played,
        sets_published=int(played * fps),
        sets_processed=rows,
        sets_skipped=skipped,
        start_up_s=start_up,
        first_estimate_s=first,
        cpu_ms_per_set=1000.0 * (cpu - cpu0) / max(rows, 1),
        peak_rss_mb=rss,
        mean_mm=mean,
        worst_mm=worst,
        log=logs / "tracker.log",
    )


def _live_args(root, subject, walk, cameras, truth_path, result_csv, fps, tracker_params) -> dict:
    """The three nodes' arguments for :func:`run_live`."""
    calib_path = root / "calibration.yaml"
    return {
        "synchronizer": ros_param("cameras", cameras) + ros_param("wait_for_subscribers", 1),
        "tracker": ["--params-file", str(calib_path)]
        + ros_param("initial_pose", truth_path)
        + ros_param("output_csv", result_csv)
        + ros_param("fps", fps)
        + ros_param("progress_period", 1.0)
        + [a for k, v in tracker_params.items() for a in ros_param(k, v)],
        "replay": ["--params-file", str(calib_path)]
        + ros_param("mobo_root", root)
        + ros_param("subject", subject)
        + ros_param("walk", walk)
        + ros_param("fps", fps)
        + ros_param("loop", True)
        + ros_param("start_paused", True)
        + ros_param("wait_for_subscribers", 1),
    }


def _default_measurements(params: dict) -> tuple:
    from .settings import default_measurements

    return tuple(default_measurements(str(params.get("model", "full"))))
