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
    return [sys.executable, "-m", f"body_tracker.nodes.{name}", "--ros-args", *ros_args]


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
    procs = {}
    try:
        for name in NODES:
            log = open(logs / f"{name}.log", "w")
            procs[name] = subprocess.Popen(
                node_command(name, args[name]), env=env, stdout=log, stderr=subprocess.STDOUT
            )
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
