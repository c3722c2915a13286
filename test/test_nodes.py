# SPDX-License-Identifier: BSD-3-Clause
"""The three nodes as separate processes on a loopback-only DDS graph (real rclpy).

conftest.py confined DDS to this machine before rclpy was imported; every node started
here inherits that environment.  A listener node in the test process subscribes to
what the nodes publish and drives the replay through its services.
"""

from __future__ import annotations

import os
from pathlib import Path
import re
import shutil
import signal
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

pytestmark = pytest.mark.ros

rclpy = pytest.importorskip("rclpy")

from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
from geometry_msgs.msg import PoseArray, PoseStamped  # noqa: E402
from rclpy.event_handler import PublisherEventCallbacks  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy  # noqa: E402
from rosgraph_msgs.msg import Clock  # noqa: E402
from sensor_msgs.msg import CameraInfo, Image, JointState  # noqa: E402
from std_msgs.msg import String  # noqa: E402
from std_srvs.srv import Trigger  # noqa: E402

from body_tracker.bag import stamp_to_ns  # noqa: E402
from body_tracker.calibration import load_calibration  # noqa: E402
from body_tracker.evaluation import evaluate  # noqa: E402
from body_tracker.joints import read_joints  # noqa: E402
from body_tracker.mobo import MoboSequence  # noqa: E402
from body_tracker.pipeline import node_command, ros_param  # noqa: E402
from body_tracker.synth import synthesize  # noqa: E402

FRAMES = 8
FPS = 30.0
SUBJECT, WALK = "04002", "slowWalk"


@pytest.fixture(scope="module")
def sequence(tmp_path_factory):
    root = tmp_path_factory.mktemp("nodes_seq")
    r = synthesize(root, frames=FRAMES, seed=2, subject=SUBJECT, walk=WALK)
    return r


class Nodes:
    """Node processes started by one test; all stopped (SIGINT, then kill) at its end."""

    def __init__(self, tmp: Path):
        self.tmp = tmp
        self.procs: dict = {}

    def start(self, name: str, ros_args: list[str], label: str | None = None) -> subprocess.Popen:
        label = label or name
        log = open(self.tmp / f"{label}.log", "w")
        p = subprocess.Popen(
            node_command(name, ros_args), stdout=log, stderr=subprocess.STDOUT, env=os.environ
        )
        self.procs[label] = p
        return p

    def log(self, label: str) -> str:
        return (self.tmp / f"{label}.log").read_text()

    def stop(self) -> None:
        for p in self.procs.values():
            if p.poll() is None:
                p.send_signal(signal.SIGINT)
        for p in self.procs.values():
            try:
                p.wait(timeout=10)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()


@pytest.fixture
def nodes(tmp_path):
    n = Nodes(tmp_path)
    yield n
    n.stop()
    # pytest shows this only for a failing test: what each node said last
    for label in n.procs:
        tail = n.log(label).splitlines()[-15:]
        print(f"--- {label}.log, last {len(tail)} lines:", *tail, sep="\n")


class Listener:
    """A node in the test process, spun on a thread, recording what arrives."""

    def __init__(self, name: str = "test_listener"):
        rclpy.init()
        self.node = rclpy.create_node(name)
        self.executor = SingleThreadedExecutor()
        self.executor.add_node(self.node)
        self.lock = threading.Lock()
        self.received: dict = {}  # topic -> [(arrival, message)]
        self.sent: dict = {}  # topic -> [when its publisher sent each message]
        self.subscriptions: dict = {}  # topic -> the subscription recording it
        self._thread = threading.Thread(target=self.executor.spin, daemon=True)
        self._thread.start()

    def record(
        self,
        msg_type,
        topic: str,
        depth: int = 100,
        best_effort: bool = False,
        transient_local: bool = False,
    ) -> list:
        box = self.received.setdefault(topic, [])
        sent = self.sent.setdefault(topic, [])
        qos = QoSProfile(depth=depth)
        if best_effort:
            qos.reliability = ReliabilityPolicy.BEST_EFFORT
        if transient_local:
            qos.durability = DurabilityPolicy.TRANSIENT_LOCAL

        def keep(msg, info):
            with self.lock:
                box.append((time.monotonic(), msg))
                sent.append(info["source_timestamp"] / 1e9)  # the publisher's clock, seconds

        self.subscriptions[topic] = self.node.create_subscription(msg_type, topic, keep, qos)
        return box

    def wait_for(self, predicate, timeout: float, what: str, procs=()):
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            with self.lock:
                if predicate():
                    return
            for p in procs:
                if p.poll() is not None:
                    raise AssertionError(
                        f"a node exited early (status {p.returncode}) while waiting for {what}"
                    )
            time.sleep(0.05)
        raise AssertionError(f"timed out after {timeout:.0f} s waiting for {what}")

    def wait_subscribed(self, topics, timeout: float = 30.0, procs=()):
        self.wait_for(
            lambda: all(self.node.count_subscribers(t) > 0 for t in topics),
            timeout,
            f"subscribers on {', '.join(topics)}",
            procs,
        )

    def wait_matched(self, topics=(), publishers=(), timeout: float = 30.0, procs=()):
        """Wait until the subscriptions recording ``topics``, and ``publishers``, are matched.

        The graph can list a node's endpoints before DDS has matched them with ours, and a
        message sent in between is lost.
        """
        subs = [self.subscriptions[t] for t in topics]
        self.wait_for(
            lambda: (
                all(s.get_publisher_count() > 0 for s in subs)
                and all(p.get_subscription_count() > 0 for p in publishers)
            ),
            timeout,
            "matched publishers and subscriptions",
            procs,
        )

    def call(self, service: str, timeout: float = 20.0) -> Trigger.Response:
        client = self.node.create_client(Trigger, service)
        assert client.wait_for_service(timeout_sec=timeout), f"service {service} never appeared"
        future = client.call_async(Trigger.Request())
        deadline = time.monotonic() + timeout
        while not future.done() and time.monotonic() < deadline:
            time.sleep(0.02)
        assert future.done(), f"service {service} did not answer"
        return future.result()

    def close(self):
        self.executor.shutdown()
        self._thread.join(timeout=10)  # spinning on a destroyed node raises in the thread
        self.node.destroy_node()
        rclpy.try_shutdown()


@pytest.fixture
def listener():
    lis = Listener()
    yield lis
    lis.close()


def replay_args(seq, **params) -> list[str]:
    args = (
        ["--params-file", str(seq.calibration_path)]
        + ros_param("mobo_root", seq.root)
        + ros_param("subject", SUBJECT)
        + ros_param("walk", WALK)
    )
    for k, v in params.items():
        args += ros_param(k, v)
    return args


def _synchronizer(nodes, cams):
    """A synchronizer that queues 30 sets and waits for one subscriber."""
    return nodes.start(
        "synchronizer",
        ros_param("cameras", cams)
        + ros_param("queue_size", 30)
        + ros_param("wait_for_subscribers", 1),
    )


def _play_when_ready(listener, seq, procs) -> None:
    """Resume a paused replay once the graph is matched and the tracker publishes."""
    listener.wait_subscribed(image_topics(seq) + image_topics(seq, "/synchronized"), procs=procs)
    listener.wait_for(
        lambda: listener.node.count_publishers("/joint_states") > 0, 30, "the tracker", procs
    )
    assert listener.call("/replay/resume").success


def image_topics(seq, prefix: str = "") -> list[str]:
    return [f"{prefix}/{c}/image_raw" for c in seq.cameras]


# -- the whole pipeline -----------------------------------------------------------------


def test_replay_synchronizer_tracker_publish_stamped_poses(sequence, nodes, listener, tmp_path):
    seq = sequence
    cams = list(seq.cameras)
    mobo = MoboSequence(seq.root, SUBJECT, WALK, cams)
    backgrounds = [str(mobo.background_files(c)[0]) for c in cams]
    result_csv = tmp_path / "result.csv"
    joints = listener.record(JointState, "/joint_states")
    particles = listener.record(PoseArray, "/top_particles")
    body = listener.record(PoseArray, "/body_joints")
    root = listener.record(PoseStamped, "/body_pose")
    overlay = listener.record(Image, f"/overlay/{cams[1]}/image_raw")
    procs = [
        _synchronizer(nodes, cams),
        nodes.start(
            "tracker",
            ["--params-file", str(seq.calibration_path)]
            + ros_param("initial_pose", seq.truth_path)
            + ros_param("model", "lower_body")
            + ros_param("particles", 600)
            + ros_param("layers", 3)
            + ros_param("measurements", ["edge", "background"])
            + ros_param("backgrounds", backgrounds)
            + ros_param("process_every_set", True)
            + ros_param("top_k", 5)
            + ros_param("output_csv", result_csv)
            + ros_param("seed", 3)
            + ros_param("publish_overlays", True),
        ),
        nodes.start(
            "replay", replay_args(seq, start_paused=True, rate=1.0, wait_for_subscribers=1)
        ),
    ]
    _play_when_ready(listener, seq, procs)
    listener.wait_for(
        lambda: (
            len(joints) >= FRAMES
            and len(particles) >= FRAMES
            and len(body) >= FRAMES
            and len(root) >= FRAMES
        ),
        240,
        f"{FRAMES} JointState and PoseArray messages",
        procs,
    )

    expected = [round(k * 1e9 / FPS) for k in range(FRAMES)]
    got = [stamp_to_ns(m.header.stamp) for _, m in joints[:FRAMES]]
    assert got == expected
    assert [stamp_to_ns(m.header.stamp) for _, m in particles[:FRAMES]] == expected
    assert [stamp_to_ns(m.header.stamp) for _, m in root[:FRAMES]] == expected
    js = joints[-1][1]
    assert js.header.frame_id == "world"
    # joint angles only, named as the URDF's joints; the root pose is body_pose
    assert js.name == [
        "right_hip_flexion",
        "right_knee_flexion",
        "left_hip_flexion",
        "left_knee_flexion",
        "neck_flexion",
        "neck_lateral",
    ], js.name
    assert len(js.name) == len(js.position) and np.all(np.isfinite(js.position))
    pa = particles[-1][1]
    assert len(pa.poses) == 5 and pa.header.frame_id == "world"
    # the best particle's root is where the published root pose says the body is
    rp = root[-1][1]
    assert rp.header.frame_id == "world"
    assert abs(pa.poses[0].position.x - rp.pose.position.x) < 0.2
    assert abs(pa.poses[0].position.z - rp.pose.position.z) < 0.2
    q = rp.pose.orientation
    assert abs(q.x**2 + q.y**2 + q.z**2 + q.w**2 - 1) < 1e-6
    # lower_body has 9 of the 15 joints: no NaN poses for the arms
    assert len(body[-1][1].poses) == 9
    assert overlay and overlay[-1][1].header.frame_id == f"{cams[1]}_optical_frame"
    # the URDF of the tracked body, latched for late subscribers
    desc = listener.record(String, "/robot_description", depth=1, transient_local=True)
    listener.wait_for(lambda: len(desc) >= 1, 20, "robot_description")
    import xml.etree.ElementTree as ET

    urdf = ET.fromstring(desc[0][1].data)
    assert sorted(
        j.get("name") for j in urdf.findall("joint") if j.get("type") != "fixed"
    ) == sorted(js.name)

    # the tracker closes its CSV on shutdown: stop it, then compare with the truth
    nodes.stop()
    sync_log = nodes.log("synchronizer")
    for cam in cams:  # the replay publishes reliably: nothing it sends is lost on the way
        assert f"{cam}/image_raw: subscribed reliable (every publisher offers it)" in sync_log
    result = read_joints(result_csv)
    assert len(result) == FRAMES
    ev = evaluate(result, read_joints(seq.truth_path))
    # the targets for lower_body with edge and background (docs/experiments/synthetic.md,
    # *The demo*): 40 mm mean, no frame over 100 mm
    assert ev.mean_mm <= 40.0, f"mean joint error {ev.mean_mm:.1f} mm over the streamed frames"
    assert ev.max_frame_mm <= 100.0, f"worst frame {ev.max_frame_mm:.1f} mm"
    # the PoseArray of body joints carries the same positions as the CSV
    last = np.array(
        [[p.position.x, p.position.y, p.position.z] for p in body[FRAMES - 1][1].poses]
    )
    np.testing.assert_allclose(last, result.positions[FRAMES - 1][: len(last)], atol=1e-6)


# -- replay ---------------------------------------------------------------------------


def test_replay_writes_a_bag_that_anyreader_reads_back(sequence, nodes, tmp_path):
    from rosbags.highlevel import AnyReader

    bag = tmp_path / "seq_bag"
    p = nodes.start(
        "replay",
        replay_args(
            sequence,
            write_bag=str(bag),
            storage="mcap",
            rate=50.0,
            exit_at_end=True,
            publish_clock=False,
        ),
    )
    assert p.wait(timeout=120) == 0, nodes.log("replay")
    with AnyReader([bag]) as reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
        stamps = sorted({t for _, t, _ in reader.messages()})
    for cam in sequence.cameras:
        assert counts[f"/{cam}/image_raw"] == FRAMES
        assert counts[f"/{cam}/camera_info"] == FRAMES
    assert stamps == [round(k * 1e9 / FPS) for k in range(FRAMES)]


def _arrivals(listener, nodes, seq, label, topic, **params) -> list:
    box = listener.record(Image, topic, depth=200)
    for cam in seq.cameras[1:]:  # the replay waits for a subscriber on every image topic
        listener.record(Image, f"/{label}/{cam}/image_raw", depth=200)
    p = nodes.start(
        "replay",
        replay_args(seq, start_paused=True, wait_for_subscribers=1, **params)
        + ["-r", f"__node:={label}"],
        label=label,
    )
    listener.wait_for(
        lambda: listener.node.count_publishers(topic) > 0, 30, f"{label} publishing", [p]
    )
    listener.wait_matched(
        [topic] + [f"/{label}/{cam}/image_raw" for cam in seq.cameras[1:]], procs=[p]
    )  # discovery both ways before the first frame
    assert listener.call(f"/{label}/resume").success
    listener.wait_for(lambda: len(box) >= FRAMES, 60, f"{FRAMES} frames from {label}", [p])
    # when the replay sent them: a busy test process takes them late, in a bunch
    return list(listener.sent[topic])


def _pace(times) -> float:
    """Seconds per frame of arrivals: the median slope over all pairs (Theil-Sen)."""
    t = np.asarray(times, float)
    i, j = np.triu_indices(len(t), k=1)
    return float(np.median((t[j] - t[i]) / (j - i)))


def test_rate_two_takes_half_the_time_and_clock_is_published(sequence, nodes, listener):
    cam = sequence.cameras[0]
    clock = listener.record(Clock, "/clock", depth=1000)
    # fps 5: 1.4 s of bag time from frame 0 to frame 7
    t1 = _arrivals(
        listener,
        nodes,
        sequence,
        "slow",
        f"/slow/{cam}/image_raw",
        fps=5.0,
        rate=1.0,
        topic_prefix="slow",
    )
    slow_clock = [stamp_to_ns(m.clock) for _, m in clock]
    t2 = _arrivals(
        listener,
        nodes,
        sequence,
        "fast",
        f"/fast/{cam}/image_raw",
        fps=5.0,
        rate=2.0,
        topic_prefix="fast",
    )
    # the gap between frames as the median slope over all pairs of send times (Theil-Sen):
    # a frame the replay sent late on a busy machine, and the ones that bunch up after it
    # while it catches up with its schedule, change few of the long pairs' slopes; the
    # median of the single gaps could be taken over by a bunch
    # every frame from the first: the schedule starts when the first frame is ready (the
    # first frames no longer come in a burst, making up for opening the source)
    gap1, gap2 = _pace(t1[:FRAMES]), _pace(t2[:FRAMES])
    assert 0.16 < gap1 < 0.28, gap1  # 5 frames/s of bag time at rate 1
    assert 0.35 < gap2 / gap1 < 0.65, (gap1, gap2)
    # /clock carried the bag time while the slow replay played, monotonic, within the bag
    assert len(slow_clock) >= 10
    assert all(b >= a for a, b in zip(slow_clock, slow_clock[1:]))
    assert slow_clock[-1] <= round((FRAMES - 1) * 1e9 / 5.0)


def test_loop_replays_from_the_start(sequence, nodes, listener):
    cam = sequence.cameras[0]
    topic = f"/looped/{cam}/image_raw"
    box = listener.record(Image, topic, depth=200)
    for other in sequence.cameras[1:]:
        listener.record(Image, f"/looped/{other}/image_raw", depth=200)
    p = nodes.start(
        "replay",
        replay_args(
            sequence,
            loop=True,
            rate=4.0,
            topic_prefix="looped",
            start_paused=True,
            wait_for_subscribers=1,
        )
        + ["-r", "__node:=looped"],
        label="looped",
    )
    listener.wait_for(
        lambda: listener.node.count_publishers(topic) > 0, 30, "the looping replay", [p]
    )
    listener.wait_matched([f"/looped/{c}/image_raw" for c in sequence.cameras], procs=[p])
    assert listener.call("/looped/resume").success
    listener.wait_for(lambda: len(box) >= 2 * FRAMES + 2, 60, "a second pass", [p])
    stamps = [stamp_to_ns(m.header.stamp) for _, m in box]
    wraps = [i for i in range(1, len(stamps)) if stamps[i] < stamps[i - 1]]
    assert wraps, "the stamps never went back to the start"
    assert stamps[wraps[0]] == 0


@pytest.mark.parametrize("case", ["missing bag", "not a bag", "no such camera"])
def test_bad_sources_give_one_line_and_nonzero_exit(sequence, tmp_path, case):
    if case == "missing bag":
        args = ros_param("bag", tmp_path / "nope")
    elif case == "not a bag":
        d = tmp_path / "plain"
        d.mkdir()
        (d / "notes.txt").write_text("hello\n")
        args = ros_param("bag", d)
    else:
        cal = tmp_path / "cal.yaml"
        text = Path(sequence.calibration_path).read_text()
        cal.write_text(text.replace(sequence.cameras[0], "vr99_9"))
        args = (
            ["--params-file", str(cal)]
            + ros_param("mobo_root", sequence.root)
            + ros_param("subject", SUBJECT)
            + ros_param("walk", WALK)
        )
    r = subprocess.run(node_command("replay", args), capture_output=True, text=True, timeout=60)
    assert r.returncode != 0
    err = [line for line in r.stderr.splitlines() if line.strip()]
    assert "Traceback" not in r.stderr and "Traceback" not in r.stdout
    assert len(err) == 1 and "error" in err[0], r.stderr
    if case == "no such camera":
        assert "vr99_9" in err[0]
    else:
        assert str(tmp_path) in err[0]


# -- synchronizer -----------------------------------------------------------------------


def _image(stamp_ns: int, width=64, height=48, encoding="bgr8", data=None) -> Image:
    m = Image()
    m.header.stamp.sec, m.header.stamp.nanosec = divmod(int(stamp_ns), 1_000_000_000)
    m.height, m.width, m.encoding = height, width, encoding
    m.step = width * 3
    m.data = bytes(width * height * 3) if data is None else data
    return m


@pytest.mark.parametrize(
    "mode, offered, asked",
    [
        ("auto", [], None),  # no publisher yet: subscribe when one comes
        ("auto", ["reliable", "reliable"], "reliable"),
        ("auto", ["reliable", "best_effort"], "best_effort"),
        ("best_effort", ["reliable"], "best_effort"),
        ("reliable", [], "reliable"),
        ("reliable", ["best_effort"], "reliable"),  # asked for: it matches nothing, as told
    ],
)
def test_input_reliability_follows_what_the_publishers_offer(mode, offered, asked):
    from body_tracker.nodes.common import input_reliability

    policy = {"reliable": ReliabilityPolicy.RELIABLE, "best_effort": ReliabilityPolicy.BEST_EFFORT}
    got = input_reliability(mode, [policy[o] for o in offered])
    assert got == (None if asked is None else policy[asked])
    with pytest.raises(ValueError, match="not one of auto, best_effort, reliable"):
        input_reliability("sometimes", [])


def test_the_synchronizer_subscribes_as_reliably_as_its_publishers_offer(nodes, listener):
    """Reliable where every publisher is, best effort where one is not, and again on a change.

    A best-effort subscription to a reliable replay loses images when the subscriber or
    the socket falls behind (UDP without shared memory, a busy machine): whole sets lost.
    """
    sets = listener.record(Image, "/synchronized/a/image_raw")
    p = nodes.start("synchronizer", ros_param("cameras", ["a", "b"]))
    best_effort = QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT)
    pubs = [
        listener.node.create_publisher(Image, "/a/image_raw", 10),
        listener.node.create_publisher(Image, "/b/image_raw", best_effort),
    ]
    said = {
        "a": "a/image_raw: subscribed reliable (every publisher offers it)",
        "b": "b/image_raw: subscribed best effort (a publisher offers nothing more)",
    }
    listener.wait_for(
        lambda: all(line in nodes.log("synchronizer") for line in said.values()),
        30,
        "the synchronizer's subscriptions",
        [p],
    )
    stamp = iter(range(0, 10**12, 33_333_333))

    def sets_come(n: int, what: str) -> None:
        goal = len(sets) + n
        deadline = time.monotonic() + 30
        while len(sets) < goal and time.monotonic() < deadline:
            t = next(stamp)
            for pub in pubs:
                pub.publish(_image(t))
            time.sleep(0.05)  # pacing: the cameras' frame rate
        assert len(sets) >= goal, f"{what}: {len(sets)} sets"

    sets_come(5, "reliable a, best-effort b")
    pubs[0].publish(_image(next(stamp)))  # an instant b never sends: told once, with why
    sets_come(3, "after the incomplete instant")
    told = "of the best-effort subscriptions b/image_raw lost it"
    listener.wait_for(lambda: told in nodes.log("synchronizer"), 10, "the incomplete set", [p])
    # a best-effort driver joins a's topic: a reliable request would not match it
    pubs.append(
        listener.node.create_publisher(
            Image,
            "/a/image_raw",
            best_effort,
            # until the synchronizer follows, its reliable request does not match: expected
            event_callbacks=PublisherEventCallbacks(incompatible_qos=lambda _event: None),
        )
    )
    again = "a/image_raw: subscribed best effort (a publisher offers nothing more) again"
    listener.wait_for(lambda: again in nodes.log("synchronizer"), 30, "a's new subscription", [p])
    sets_come(5, "after a's change")
    diags = listener.record(DiagnosticArray, "/diagnostics")

    def subscriptions():
        for _, arr in list(diags):
            for st in arr.status:
                v = {kv.key: kv.value for kv in st.values}
                if "a.subscription" in v:
                    return v["a.subscription"], v["b.subscription"]
        return None

    listener.wait_for(lambda: subscriptions() is not None, 10, "the synchronizer's diagnostics")
    assert subscriptions() == ("best_effort", "best_effort")
    nodes.stop()
    assert "Traceback" not in nodes.log("synchronizer")


def test_a_silent_camera_gives_no_sets_and_a_diagnostic(nodes, listener):
    sets = listener.record(Image, "/synchronized/a/image_raw")
    diags = listener.record(DiagnosticArray, "/diagnostics")
    p = nodes.start(
        "synchronizer", ros_param("cameras", ["a", "b", "c"]) + ros_param("silent_after", 0.5)
    )
    pubs = [listener.node.create_publisher(Image, f"/{c}/image_raw", 10) for c in ("a", "b")]
    listener.wait_subscribed(["/a/image_raw", "/b/image_raw"], procs=[p])
    for k in range(40):
        for pub in pubs:
            pub.publish(_image(k * 33_333_333))
        time.sleep(0.05)  # pacing: the cameras' frame rate, not a wait for anything

    def silent_reported():
        for _, arr in diags:
            for st in arr.status:
                first = st.message.split(";")[0]  # "no images yet on <topics>"
                if (
                    "synchronizer" in st.name
                    and st.level != b"\x00"
                    and first.startswith("no images yet on")
                    and "c/image_raw" in first
                    and "a/image_raw" not in first
                    and "b/image_raw" not in first
                ):
                    return True
        return False

    listener.wait_for(silent_reported, 15, "a diagnostic naming the silent camera", [p])
    assert not sets
    assert p.poll() is None
    nodes.stop()
    log = nodes.log("synchronizer")
    # the queues overflowed (40 images, queue_size 10): told once per camera, with the likely cause
    overflow = [line for line in log.splitlines() if "images waiting without a set" in line]
    assert len(overflow) == 2 and all(
        "WARN" in line and "no images are waiting on c/image_raw" in line for line in overflow
    ), log
    # the silent camera: one WARN line, however long it stays silent
    assert sum("c/image_raw: no images yet" in line for line in log.splitlines()) == 1, log


def test_bad_images_are_logged_once_and_skipped(sequence, nodes, listener):
    """Bad messages are logged once per topic and kind; the tracker keeps going.

    Wrong encoding, wrong size, truncated data, CameraInfo of the wrong size and
    out-of-order stamps: each logged once with its topic; the tracker keeps going.
    """
    seq = sequence
    cams = list(seq.cameras)
    calib = load_calibration(seq.calibration_path)
    cam0 = calib.cameras[cams[0]]
    joints = listener.record(JointState, "/joint_states")
    diags = listener.record(DiagnosticArray, "/diagnostics", depth=200)
    p = nodes.start(
        "tracker",
        ["--params-file", str(seq.calibration_path)]
        + ros_param("initial_pose", seq.truth_path)
        + ros_param("model", "lower_body")
        + ros_param("particles", 50)
        + ros_param("measurements", ["edge"])
        + ros_param("process_every_set", True),
    )
    pubs = {
        c: listener.node.create_publisher(Image, f"/synchronized/{c}/image_raw", 10) for c in cams
    }
    info = listener.node.create_publisher(CameraInfo, f"/{cams[0]}/camera_info", 10)
    listener.wait_subscribed(
        [f"/synchronized/{c}/image_raw" for c in cams] + [f"/{cams[0]}/camera_info"], procs=[p]
    )
    mobo = MoboSequence(seq.root, SUBJECT, WALK, cams)
    frames = [mobo.frame(k) for k in range(3)]
    w, h = cam0.width, cam0.height

    def stamp(k):
        return round(k * 1e9 / FPS)

    def send_set(k, replace=None):
        """Images of frame k % 3 stamped k; ``replace`` stands in for the first camera's."""
        for i, c in enumerate(cams):
            img = frames[k % 3][i]
            msg = _image(stamp(k), w, h, data=img.tobytes())
            if replace is not None and i == 0:
                msg = replace(stamp(k))
            pubs[c].publish(msg)
        time.sleep(
            0.3
        )  # pacing: a set at a time, as a synchronizer sends them, not a wait for anything

    send_set(0)
    listener.wait_for(lambda: len(joints) >= 1, 60, "the first estimate", [p])
    bad = [
        lambda t: _image(t, w, h, encoding="yuv422_weird"),
        lambda t: _image(t, 320, 240),
        lambda t: _image(t, w, h, data=bytes(100)),
    ]
    k = 1
    for _ in range(2):  # every problem twice: logged once, counted twice
        for make in bad:
            send_set(k, replace=make)
            k += 1
        ci = CameraInfo()
        ci.width, ci.height = 320, 240
        info.publish(ci)
    send_set(k)
    listener.wait_for(lambda: len(joints) >= 2, 60, "an estimate after the bad images", [p])
    send_set(1)  # a whole set older than the last one joined

    # the tracker's /diagnostics (once a second): one old image per camera held
    def all_held_back():
        for _, arr in reversed(diags):
            for st in arr.status:
                values = {kv.key: kv.value for kv in st.values}
                if st.name.startswith("tracker") and "held_back" in values:
                    return int(values["held_back"]) >= len(cams)
        return False

    listener.wait_for(all_held_back, 30, "the old set held back", [p])
    assert p.poll() is None, "the tracker died"
    assert [stamp_to_ns(m.header.stamp) for _, m in joints] == [0, stamp(k)]
    nodes.stop()
    log = nodes.log("tracker")
    topic = f"synchronized/{cams[0]}/image_raw"
    warnings = [line for line in log.splitlines() if "WARN" in line]
    assert "Traceback" not in log
    assert sum("yuv422_weird" in line for line in warnings) == 1, log
    assert sum("320x240" in line and topic in line for line in warnings) == 1, log
    assert sum(f"{cams[0]}/camera_info" in line for line in warnings) == 1, log
    assert (
        sum(("truncated" in line or "bytes" in line) and topic in line for line in warnings) == 1
    ), log
    assert sum("older" in line for line in warnings) >= 1, log
    assert all(topic in line or "camera_info" in line or "older" in line for line in warnings), log


# -- time going back: a looping replay -----------------------------------------------

LOOP_FRAMES = 20  # 0.67 s at 30 fps: shorter than the synchronizer's reset_after (1 s)


@pytest.fixture(scope="module")
def loop_sequence(tmp_path_factory):
    return synthesize(
        tmp_path_factory.mktemp("loop_seq"), frames=LOOP_FRAMES, seed=2, subject=SUBJECT, walk=WALK
    )


def _epochs(box) -> list[list[int]]:
    """Stamps of the messages in ``box`` split where time goes back."""
    out: list[list[int]] = []
    for _, m in box:
        t = stamp_to_ns(m.header.stamp)
        if not out or t < out[-1][-1]:
            out.append([])
        out[-1].append(t)
    return out


@pytest.mark.parametrize("on_jump", ["initial_pose", "keep"])
def test_a_looping_replay_gives_outputs_on_every_loop(loop_sequence, nodes, listener, on_jump):
    seq = loop_sequence
    cams = list(seq.cameras)
    joints = listener.record(JointState, "/joint_states", depth=1000)
    synced = listener.record(Image, f"/synchronized/{cams[0]}/image_raw", depth=1000)
    procs = [
        nodes.start("synchronizer", ros_param("cameras", cams)),
        nodes.start(
            "tracker",
            ["--params-file", str(seq.calibration_path)]
            + ros_param("initial_pose", seq.truth_path)
            + ros_param("model", "lower_body")
            + ros_param("particles", 20)
            + ros_param("layers", 1)
            + ros_param("measurements", ["edge"])
            + ros_param("on_time_jump", on_jump)
            + ros_param("joint_state_layout", "full" if on_jump == "keep" else "angles"),
        ),
        # half speed: the stamps still go back by 0.63 s a loop, the tracker gets 1.3 s of wall
        # time per loop
        nodes.start(
            "replay",
            replay_args(
                seq,
                loop=True,
                rate=0.5,
                start_paused=True,
                wait_for_subscribers=1,
                publish_clock=False,
            ),
        ),
    ]
    _play_when_ready(listener, seq, procs)
    # three loops with estimates: the tracker neither stalls nor goes dead after time went
    # back, twice
    listener.wait_for(lambda: len(_epochs(joints)) >= 3, 120, "estimates on three loops", procs)
    nodes.stop()
    est, loops = _epochs(joints), _epochs(synced)
    # no loop without estimates (the tracker may be a loop behind the synchronizer when stopped)
    assert len(est) >= len(loops) - 1, ([len(e) for e in est], [len(e) for e in loops])
    # the synchronizer formed sets all through every loop it saw whole (a busy machine loses a
    # few images)
    assert all(len(e) >= LOOP_FRAMES // 2 for e in loops[1:-1]), [len(e) for e in loops]
    names = joints[-1][1].name
    assert (names[:6] == ["x", "y", "z", "yaw", "pitch", "roll"]) == (on_jump == "keep"), names
    sync_log, track_log = nodes.log("synchronizer"), nodes.log("tracker")
    assert "not after the last" not in sync_log
    assert "Traceback" not in sync_log + track_log
    # said once per reset, then rate-limited: at most three lines in the first minute plus the note
    jumps = [line for line in track_log.splitlines() if "time went back" in line]
    assert 1 <= len(jumps) <= 3, track_log
    wanted = (
        "re-initialising from the initial pose"
        if on_jump == "initial_pose"
        else "keeping the last estimate"
    )
    assert all(wanted in line for line in jumps)
    assert len([line for line in sync_log.splitlines() if "time went back" in line]) <= 3, sync_log


# -- bounded memory -------------------------------------------------------------------


def _values(status) -> dict:
    return {kv.key: kv.value for kv in status.values}


def test_a_tracker_facing_a_two_camera_synchronizer_stays_bounded_and_names_the_cause(
    sequence, nodes, listener
):
    seq = sequence
    cams = list(seq.cameras)
    diags = listener.record(DiagnosticArray, "/diagnostics", depth=1000)
    procs = [
        nodes.start("synchronizer", ros_param("cameras", cams[:2])),  # the third camera forgotten
        nodes.start(
            "tracker",
            ["--params-file", str(seq.calibration_path)]
            + ros_param("initial_pose", seq.truth_path)
            + ros_param("model", "lower_body")
            + ros_param("particles", 20)
            + ros_param("measurements", ["edge"])
            + ros_param("max_waiting_sets", 5),
        ),
    ]
    pubs = [listener.node.create_publisher(Image, f"/{c}/image_raw", 10) for c in cams[:2]]
    listener.wait_subscribed(
        [f"/{c}/image_raw" for c in cams[:2]] + [f"/synchronized/{c}/image_raw" for c in cams],
        procs=procs,
    )
    listener.wait_matched(publishers=pubs, procs=procs)

    def tracker_status():
        with listener.lock:
            for _, arr in reversed(diags):
                for st in arr.status:
                    # at most 5 sets kept: most of those sent are dropped
                    if (
                        st.name.startswith("tracker")
                        and int(_values(st).get("waiting_dropped", 0)) >= 15
                    ):
                        return st
        return None

    # sets at the cameras' frame rate until the tracker reports 15 dropped: best effort
    # loses some on a loaded machine, so the count sent is not fixed
    deadline = time.monotonic() + 40
    k = 0
    while tracker_status() is None and time.monotonic() < deadline:
        for pub in pubs:
            pub.publish(_image(k * 33_333_333))
        k += 1
        time.sleep(0.02)  # pacing: the cameras' frame rate, not a wait for anything
        for p in procs:
            assert p.poll() is None, f"a node exited early (status {p.returncode})"
    st = tracker_status()
    assert st is not None, f"no diagnostics of 15 dropped sets after {k} sets"
    v = _values(st)
    assert int(v["waiting_sets"]) <= 5 and int(v["max_waiting_sets"]) == 5
    missing = f"synchronized/{cams[2]}/image_raw"
    assert missing in st.message and "cameras" in st.message, st.message
    assert st.level != b"\x00"
    # every waiting set seen in the diagnostics stayed within the bound
    seen = [
        int(_values(s)["waiting_sets"])
        for _, a in diags
        for s in a.status
        if s.name.startswith("tracker")
    ]
    assert max(seen) <= 5
    nodes.stop()
    warnings = [line for line in nodes.log("tracker").splitlines() if "max_waiting_sets" in line]
    assert len(warnings) == 1 and missing in warnings[0], nodes.log("tracker")


# -- start-up refusals: one line, exit 2, inputs unchanged ----------------------------------


def _refused(node: str, args: list[str], *needles, timeout=60) -> str:
    r = subprocess.run(node_command(node, args), capture_output=True, text=True, timeout=timeout)
    assert r.returncode == 2, (r.returncode, r.stdout, r.stderr)
    assert "Traceback" not in r.stderr + r.stdout, r.stderr
    lines = [line for line in r.stderr.splitlines() if line.strip()]
    assert len(lines) == 1, r.stderr
    for n in needles:
        assert str(n) in lines[0], lines[0]
    return lines[0]


def _tracker_args(seq, **params) -> list[str]:
    args = (
        ["--params-file", str(seq.calibration_path)]
        + ros_param("model", "lower_body")
        + ros_param("particles", 10)
        + ros_param("measurements", ["edge"])
    )
    params.setdefault("initial_pose", seq.truth_path)
    for k, v in params.items():
        args += ros_param(k, v)
    return args


@pytest.mark.parametrize(
    "case",
    [
        "output_csv = initial_pose",
        "output_csv in a missing directory",
        "output_csv not a joints CSV",
        "overlay_dir missing",
    ],
)
def test_tracker_output_paths_are_checked_at_start(sequence, tmp_path, case):
    init = tmp_path / "init.csv"
    init.write_bytes(Path(sequence.truth_path).read_bytes())
    notes = tmp_path / "notes.txt"
    notes.write_text("not joints\n")
    before = {p: p.read_bytes() for p in (init, notes)}
    if case == "output_csv = initial_pose":
        params, needles = (
            {"output_csv": init},
            ("output_csv", "same file as parameter 'initial_pose'"),
        )
    elif case == "output_csv in a missing directory":
        params, needles = (
            {"output_csv": tmp_path / "nope" / "r.csv"},
            ("output_csv", "does not exist"),
        )
    elif case == "output_csv not a joints CSV":
        params, needles = {"output_csv": notes}, ("notes.txt", "refusing to append")
    else:
        params, needles = (
            {"overlay_dir": tmp_path / "no_such_dir"},
            ("overlay_dir", "does not exist"),
        )
    _refused("tracker", _tracker_args(sequence, initial_pose=init, **params), *needles)
    assert {p: p.read_bytes() for p in (init, notes)} == before


def test_a_params_file_rcl_cannot_parse_is_one_line(sequence, tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("/**:\n  ros__parameters:\n    cameras: [a, 1.5\n")
    for node in ("tracker", "synchronizer", "replay"):
        _refused(node, ["--params-file", str(bad)], "params file", bad)


def test_duplicate_camera_names_are_one_line(sequence, tmp_path):
    cal = tmp_path / "cal.yaml"
    text = Path(sequence.calibration_path).read_text()
    cams = sequence.cameras
    cal.write_text(
        text.replace(f"cameras: [{', '.join(cams)}]", f"cameras: [{cams[0]}, {cams[0]}]")
    )
    assert f"[{cams[0]}, {cams[0]}]" in cal.read_text()
    args = ["--params-file", str(cal)] + ros_param("initial_pose", sequence.truth_path)
    _refused("tracker", args, "twice")
    _refused(
        "replay", ["--params-file", str(cal)] + ros_param("mobo_root", sequence.root), "twice"
    )


def test_an_absurd_initial_pose_is_one_line(sequence):
    values = "[" + ", ".join(["1.0e300"] + ["0.0"] * 44) + "]"
    line = _refused(
        "tracker",
        _tracker_args(sequence, initial_pose="") + ["-p", f"initial_joints:={values}"],
        "initial_joints",
    )
    assert "not a plausible position" in line


LONG = "a" * 300  # past ROS 2's 247 characters of a topic name


def _renamed_camera(sequence, tmp_path, name: str) -> Path:
    cal = tmp_path / "cal.yaml"
    cal.write_text(Path(sequence.calibration_path).read_text().replace(sequence.cameras[1], name))
    return cal


@pytest.mark.parametrize(
    "node, case",
    [
        ("synchronizer", "cameras with a space"),
        ("synchronizer", "cameras starting with a digit"),
        ("synchronizer", "cameras too long"),
        ("synchronizer", "input_prefix with a space"),
        ("synchronizer", "input_prefix too long"),
        ("synchronizer", "output_prefix too long"),
        ("synchronizer", "prefix and camera too long together"),
        ("tracker", "input_prefix too long"),
        ("tracker", "calibration camera too long"),
        ("replay", "topic_prefix too long"),
        ("replay", "topic_prefix with a space"),
    ],
)
def test_names_ros_refuses_as_topics_are_one_line_naming_the_parameter(
    sequence, tmp_path, node, case
):
    """Each once ended in rclpy's InvalidTopicNameException (a traceback, exit 1)."""
    if node == "synchronizer":
        params, needle = {
            "cameras with a space": ({"cameras": ["a b", "c"]}, "parameter 'cameras'"),
            "cameras starting with a digit": ({"cameras": ["7a", "c"]}, "parameter 'cameras'"),
            "cameras too long": ({"cameras": [LONG, "c"]}, "parameter 'cameras'"),
            "input_prefix with a space": ({"input_prefix": "a b"}, "parameter 'input_prefix'"),
            "input_prefix too long": ({"input_prefix": LONG}, "parameter 'input_prefix'"),
            "output_prefix too long": ({"output_prefix": LONG}, "parameter 'output_prefix'"),
            "prefix and camera too long together": (
                {"input_prefix": "p" * 100, "cameras": ["c" * 150]},
                "parameter 'input_prefix'",
            ),
        }[case]
        args = [a for k, v in params.items() for a in ros_param(k, v)]
    elif node == "tracker":
        if case == "input_prefix too long":
            args, needle = _tracker_args(sequence, input_prefix=LONG), "parameter 'input_prefix'"
        else:
            cal = _renamed_camera(sequence, tmp_path, LONG)
            args = ["--params-file", str(cal)] + _tracker_args(sequence)[2:]
            needle = "parameter 'cameras'"
    else:
        prefix = LONG if case == "topic_prefix too long" else "a b"
        args = (
            ["--params-file", str(sequence.calibration_path)]
            + ros_param("mobo_root", sequence.root)
            + ros_param("subject", SUBJECT)
            + ros_param("walk", WALK)
            + ros_param("topic_prefix", prefix)
        )
        needle = "parameter 'topic_prefix'"
    line = _refused(node, args, needle)
    assert "letters, digits and '_'" in line or "characters" in line, line


def test_a_camera_that_sees_none_of_the_initial_pose_is_one_line(sequence, tmp_path):
    import yaml

    doc = yaml.safe_load(Path(sequence.calibration_path).read_text())
    doc["/**"]["ros__parameters"][sequence.cameras[1]]["tsai"]["tz"] = 0.0
    cal = tmp_path / "cal.yaml"
    cal.write_text(yaml.safe_dump(doc))
    args = ["--params-file", str(cal)] + _tracker_args(sequence)[2:]
    _refused("tracker", args, f"camera '{sequence.cameras[1]}' sees none of its joints")


def test_an_initial_pose_file_with_two_rows_for_a_frame_is_one_line(sequence, tmp_path):
    lines = Path(sequence.truth_path).read_text().splitlines()
    init = tmp_path / "init.csv"
    init.write_text("\n".join(lines + ["0" + lines[2][lines[2].index(",") :]]) + "\n")
    _refused("tracker", _tracker_args(sequence, initial_pose=init), init, "frame 0", "line 2")


@pytest.mark.parametrize("node", ["synchronizer", "tracker"])
def test_a_stop_signal_while_a_node_still_loads_ends_it_quietly(sequence, node):
    """Ctrl-C while the node's module imports rclpy, NumPy, OpenCV: status 0, no traceback.

    The executables start through body_tracker.launcher, as node_command does; the
    imports take about a second, so 0.2-0.6 s falls inside them (later, the node is
    built and the signal stops it as any other: status 0 as well).
    """
    args = _tracker_args(sequence) if node == "tracker" else []
    for delay in (0.2, 0.4, 0.6):
        p = subprocess.Popen(
            node_command(node, args),
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
            env=os.environ,
        )
        time.sleep(delay)
        p.send_signal(signal.SIGINT)
        out, _ = p.communicate(timeout=120)
        assert p.returncode == 0, (delay, out)
        assert "Traceback" not in out and "KeyboardInterrupt" not in out, (delay, out)


def test_a_bag_that_does_not_match_the_cameras_is_one_line(sequence, tmp_path):
    from body_tracker.bag import write_mobo_bag

    cal = load_calibration(sequence.calibration_path)
    seq = MoboSequence(sequence.root, SUBJECT, WALK, list(sequence.cameras))
    bag = tmp_path / "bag"
    write_mobo_bag(seq, cal, bag, frames=[0, 1], topic_prefix="robot")
    args = ["--params-file", str(sequence.calibration_path)] + ros_param("bag", bag)
    _refused("replay", args, f"/{sequence.cameras[0]}/image_raw", "topic_prefix")


def test_message_types_without_a_package_are_skipped_not_a_crash():
    from body_tracker.nodes.replay import _message_class

    assert _message_class("sensor_msgs/msg/Image") is Image
    for bad in ("Image", "sensor_msgs/Image", "", None, "a/b/c/d", "no_such_pkg/msg/X"):
        assert _message_class(bad) is None


def test_exit_at_end_on_a_short_bag_shuts_down_cleanly(sequence, tmp_path):
    from body_tracker.bag import write_mobo_bag

    cal = load_calibration(sequence.calibration_path)
    seq = MoboSequence(sequence.root, SUBJECT, WALK, list(sequence.cameras))
    bag = tmp_path / "bag"
    write_mobo_bag(seq, cal, bag, frames=[0])
    for _ in range(4):  # the guard-condition race showed in 7 of 12 runs
        r = subprocess.run(
            node_command("replay", ros_param("bag", bag) + ros_param("exit_at_end", True)),
            capture_output=True,
            text=True,
            timeout=60,
        )
        out = r.stdout + r.stderr
        assert r.returncode == 0, out
        assert "guard_condition" not in out and "Traceback" not in out and "context" not in out, (
            out
        )
        assert "playback finished" in out


def test_ctrl_c_on_a_playing_replay_shuts_down_cleanly(sequence, nodes, listener):
    topic = f"/{sequence.cameras[0]}/image_raw"
    box = listener.record(Image, topic, depth=50, best_effort=True)
    p = nodes.start("replay", replay_args(sequence, loop=True, rate=2.0))
    listener.wait_for(lambda: len(box) >= 3, 60, "images from the replay", [p])
    p.send_signal(signal.SIGINT)
    code = p.wait(timeout=20)
    log = nodes.log("replay")
    assert code == 0, log
    assert (
        "Traceback" not in log and "context is invalid" not in log and "Destroyable" not in log
    ), log


_BUILT_WHILE_STOPPED = """
import os, signal, sys, threading, time
from rclpy.node import Node
from body_tracker.nodes.common import run

class Worker(Node):
    def __init__(self):
        super().__init__("stop_while_built")
        self.running = True
        self.thread = threading.Thread(target=self.work, daemon=True)
        self.thread.start()
        os.kill(os.getpid(), signal.SIGINT)  # a stop signal while the node is still built
        time.sleep(0.3)
        print("built", flush=True)

    def work(self):
        while self.running:
            time.sleep(0.01)

    def close(self):
        self.running = False
        self.thread.join()
        print("closed", flush=True)

sys.exit(run(Worker, args=[]))
"""


def test_a_stop_signal_while_a_node_is_built_lets_it_finish_and_close(tmp_path):
    """The signal waits until the node is whole; the node's close() then joins its threads.

    (A KeyboardInterrupt thrown into the constructor left the node's thread running
    unjoined; a daemon thread still inside rclpy or OpenCV at exit aborts the process.)
    """
    script = tmp_path / "stop_while_built.py"
    script.write_text(_BUILT_WHILE_STOPPED)
    out = subprocess.run(
        [sys.executable, str(script)], capture_output=True, text=True, timeout=60, env=os.environ
    )
    assert out.returncode == 0, out.stdout + out.stderr
    assert out.stdout.split() == ["built", "closed"], out.stdout + out.stderr
    assert "Traceback" not in out.stderr, out.stderr


# -- the hand-start recipe (README, *By hand, in three shells*) ------------------------------


def test_the_readme_recipe_works_as_written(sequence, nodes, listener, tmp_path):
    """The shipped config/tracker.yaml runs the three nodes on a bag.

    config/tracker.yaml as shipped (the node's default model, no backgrounds), a bag
    made with body-tracker mobo2bag, the replay started last and waiting for subscribers.
    """
    repo = Path(__file__).resolve().parents[1]
    bag = tmp_path / "seq_bag"
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "body_tracker.cli",
            "mobo2bag",
            "--mobo",
            str(sequence.root),
            "--subject",
            SUBJECT,
            "--walk",
            WALK,
            "--cameras",
            ",".join(sequence.cameras),
            "--calib",
            str(sequence.calibration_path),
            "--out",
            str(bag),
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.returncode == 0, r.stderr
    joints = listener.record(JointState, "/joint_states")
    cal = str(sequence.calibration_path)
    procs = [
        nodes.start(
            "synchronizer",
            ros_param("cameras", list(sequence.cameras)) + ros_param("wait_for_subscribers", 1),
        ),
        nodes.start(
            "tracker",
            ["--params-file", cal, "--params-file", str(repo / "config" / "tracker.yaml")]
            + ros_param("initial_pose", sequence.truth_path)
            + ros_param("particles", 100)
            + ros_param("progress_period", 1.0),
        ),
    ]
    # the bag plays in about a second, and the tracker (newest set kept) estimates only a
    # few of its sets: our joint_states reader must be matched before the first one
    listener.wait_matched(["/joint_states"], procs=procs)
    procs.append(
        nodes.start("replay", ros_param("bag", bag) + ros_param("wait_for_subscribers", 1))
    )
    listener.wait_for(lambda: len(joints) >= 2, 120, "estimates from the recipe", procs)
    listener.wait_for(
        lambda: "sets processed" in nodes.log("tracker"), 30, "the tracker's progress line", procs
    )
    nodes.stop()
    log = nodes.log("tracker")
    assert (
        "tracking walking" in log
        and "(background, coverage left out: no 'backgrounds' given)" in log
    ), log
    assert "sets processed" in log  # progress
    assert "Traceback" not in log + nodes.log("replay") + nodes.log("synchronizer")


def test_tf_is_optional_and_camera_frames_are_the_calibrations(sequence):
    import importlib.util

    from body_tracker.nodes import tracker as tracker_node

    if importlib.util.find_spec("tf2_msgs") is None:
        assert (
            tracker_node.TFMessage is None
        )  # guarded import: the node runs without it (tests above)
    cal = load_calibration(sequence.calibration_path)
    for cam in cal.cameras.values():
        pos, (x, y, z, w) = tracker_node.camera_pose(cam)
        # the optical frame's pose maps camera coordinates back to the world
        r = np.array(
            [
                [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
            ]
        )
        world = np.array([0.3, -0.2, 1.1])
        np.testing.assert_allclose(r @ cam.to_camera(world) + pos, world, atol=1e-9)


# -- initial_pose auto ----------------------------------------------------------------


def _auto_tracker(nodes, seq, mobo, **params):
    """A tracker node with initial_pose auto on the walking model, every set processed."""
    args = (
        ["--params-file", str(seq.calibration_path)]
        + ros_param("initial_pose", "auto")
        + ros_param("model", "walking")
        + ros_param("backgrounds", [str(mobo.background_files(c)[0]) for c in mobo.cameras])
        + ros_param("process_every_set", True)
    )
    for k, v in params.items():
        args += ros_param(k, v)
    return nodes.start("tracker", args)


def _tracked_from_the_first_set(nodes, listener, seq, procs, joints, n, timeout) -> str:
    """Play, wait for ``n`` JointStates, stop; they are the first ``n`` sets'; the log."""
    _play_when_ready(listener, seq, procs)
    listener.wait_for(lambda: len(joints) >= n, timeout, f"{n} JointState messages", procs)
    nodes.stop()
    got = [stamp_to_ns(m.header.stamp) for _, m in joints]
    assert got[:n] == [round(k * 1e9 / FPS) for k in range(n)]  # from the first set on
    log = nodes.log("tracker")
    assert "Traceback" not in log, log
    return log


@pytest.fixture(scope="module")
def auto_sequence(tmp_path_factory):
    """A walk one set longer than the auto initialisation holds (its first and its 11th)."""
    return synthesize(tmp_path_factory.mktemp("auto_seq"), frames=12, seed=1)


def test_initial_pose_auto_tracks_from_the_first_set(auto_sequence, nodes, listener, tmp_path):
    """The tracker finds the person in the first sets, then tracks every set it held.

    Bound as for ``track --init auto`` on a synthetic walk: 110 mm mean (offline 66 mm).
    """
    seq = auto_sequence
    cams = list(seq.cameras)
    mobo = MoboSequence(seq.root, SUBJECT, WALK, cams)
    result_csv = tmp_path / "auto.csv"
    joints = listener.record(JointState, "/joint_states", depth=100)
    procs = [
        _synchronizer(nodes, cams),
        _auto_tracker(nodes, seq, mobo, particles=300, max_queued_sets=20, output_csv=result_csv),
        nodes.start(
            "replay", replay_args(seq, start_paused=True, rate=0.5, wait_for_subscribers=1)
        ),
    ]
    log = _tracked_from_the_first_set(nodes, listener, seq, procs, joints, 12, 240)
    assert "auto initialisation: stature" in log, log
    ev = evaluate(read_joints(result_csv), read_joints(seq.truth_path))
    assert ev.frames == 12 and ev.mean_mm < 110.0, ev.mean_mm


@pytest.fixture(scope="module")
def standing_then_walking(tmp_path_factory, auto_sequence):
    """The auto sequence's first frame held for 11 frames, then its walk: 22 frames."""
    root = tmp_path_factory.mktemp("stand_walk")
    shutil.copytree(auto_sequence.root, root, dirs_exist_ok=True)
    mobo = MoboSequence(root, SUBJECT, WALK, list(auto_sequence.cameras))
    for cam in auto_sequence.cameras:
        files = mobo.files[cam]
        images = [f.read_bytes() for f in files]
        for f in files:
            f.unlink()
        for k in range(22):
            name = re.sub(r"\d{8}(?=\.)", f"{k:08d}", files[0].name)
            (files[0].parent / name).write_bytes(images[max(0, k - 10)])
    return root


def test_initial_pose_auto_holds_more_sets_for_a_person_who_stands_first(
    auto_sequence, standing_then_walking, nodes, listener
):
    """Not moved by the 11th set: the tracker holds 21, faces the way the person then walks."""
    seq, root = auto_sequence, standing_then_walking
    cams = list(seq.cameras)
    mobo = MoboSequence(root, SUBJECT, WALK, cams)
    assert len(mobo) == 22
    joints = listener.record(JointState, "/joint_states", depth=100)
    args = ["--params-file", str(seq.calibration_path)] + ros_param("mobo_root", root)
    procs = [
        _synchronizer(nodes, cams),
        _auto_tracker(nodes, seq, mobo, particles=100, max_queued_sets=30),
        nodes.start(
            "replay",
            args
            + ros_param("subject", SUBJECT)
            + ros_param("walk", WALK)
            + ros_param("start_paused", True)
            + ros_param("rate", 0.5)
            + ros_param("wait_for_subscribers", 1),
        ),
    ]
    log = _tracked_from_the_first_set(nodes, listener, seq, procs, joints, 22, 300)
    assert "moved little in 10 sets: holding the first 21" in log, log
    assert "(facing by travel)" in log, log


# -- background_sets -----------------------------------------------------------------


def _tracked_without_backgrounds(nodes, listener, seq, tmp_path, initial_pose, timeout):
    """Replay ``seq`` to a walking-model tracker given no backgrounds but background_sets 12.

    Every set processed, 300 particles; returns the tracker's log and the evaluation of
    what it wrote against the ground truth.
    """
    cams = list(seq.cameras)
    result_csv = tmp_path / "result.csv"
    joints = listener.record(JointState, "/joint_states", depth=100)
    args = (
        ["--params-file", str(seq.calibration_path)]
        + ros_param("model", "walking")
        + ros_param("process_every_set", True)
        + ros_param("initial_pose", initial_pose)
        + ros_param("background_sets", 12)
        + ros_param("particles", 300)
        + ros_param("max_queued_sets", 20)
        + ros_param("output_csv", result_csv)
    )
    procs = [
        _synchronizer(nodes, cams),
        nodes.start("tracker", args),
        nodes.start(
            "replay", replay_args(seq, start_paused=True, rate=0.5, wait_for_subscribers=1)
        ),
    ]
    log = _tracked_from_the_first_set(nodes, listener, seq, procs, joints, 12, timeout)
    assert "holding the first 12 sets" in log, log
    return log, evaluate(read_joints(result_csv), read_joints(seq.truth_path))


def test_background_sets_estimate_the_backgrounds_then_track_every_set(
    auto_sequence, nodes, listener, tmp_path
):
    """No background images: the first 12 sets give them, then every set is tracked.

    From the ground truth's first row: the temporal median of the held walk; 12 sets span
    0.37 s, too short to tell whether the person stays, so the ghost is taken as it is.
    Measured 27 mm (tracker seed 0, 300 particles); ``track`` with the sequence's
    background images 32 mm.  Bound: 60 mm.
    """
    seq = auto_sequence
    log, ev = _tracked_without_backgrounds(nodes, listener, seq, tmp_path, seq.truth_path, 240)
    assert "backgrounds estimated from 12 sets (temporal median); ghost: background" in log, log
    assert "too short to tell whether the person stays" in log, log
    assert ev.frames == 12 and ev.mean_mm < 60.0, ev.mean_mm


def test_initial_pose_auto_with_background_sets(auto_sequence, nodes, listener, tmp_path):
    """``initial_pose: auto`` without background images: estimated first, then the search.

    Measured 68 mm, against 64 with the background images (the first auto test above);
    bound as there: 110 mm.
    """
    log, ev = _tracked_without_backgrounds(nodes, listener, auto_sequence, tmp_path, "auto", 300)
    assert "backgrounds estimated from 12 sets (still-pixel mode)" in log, log
    assert "auto initialisation: stature" in log, log
    assert ev.frames == 12 and ev.mean_mm < 110.0, ev.mean_mm


def test_one_background_set_is_one_line(sequence):
    _refused("tracker", _tracker_args(sequence, background_sets=1), "background_sets", "2")


def test_initial_pose_auto_without_backgrounds_is_one_line(sequence):
    _refused(
        "tracker", _tracker_args(sequence, initial_pose="auto"), "initial_pose", "backgrounds"
    )
