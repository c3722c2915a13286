# SPDX-License-Identifier: BSD-3-Clause
"""The nodes when a neighbour dies: a synchronizer killed and restarted, a publisher gone silent.

Real node processes on the loopback-only DDS graph conftest.py set up, started and
listened to as in test_nodes.py (whose helpers these tests use).
"""

from __future__ import annotations

import re
import time

import pytest

pytestmark = pytest.mark.ros

rclpy = pytest.importorskip("rclpy")

from sensor_msgs.msg import Image, JointState  # noqa: E402
from test_nodes import (  # noqa: E402
    FPS,
    SUBJECT,
    WALK,
    Listener,
    Nodes,
    _image,
    _tracker_args,
    replay_args,
)

from body_tracker.mobo import MoboSequence  # noqa: E402
from body_tracker.pipeline import ros_param  # noqa: E402
from body_tracker.synth import synthesize  # noqa: E402

SILENCE_WARNING = "publishers matched but no images"


@pytest.fixture(scope="module")
def sequence(tmp_path_factory):
    root = tmp_path_factory.mktemp("restart_seq")
    return synthesize(root, frames=20, seed=2, subject=SUBJECT, walk=WALK)


@pytest.fixture
def nodes(tmp_path):
    n = Nodes(tmp_path)
    yield n
    n.stop()
    for label in n.procs:  # pytest shows this only for a failing test
        tail = n.log(label).splitlines()[-15:]
        print(f"--- {label}.log, last {len(tail)} lines:", *tail, sep="\n")


@pytest.fixture
def listener():
    lis = Listener()
    yield lis
    lis.close()


def _log_time(line: str) -> float:
    """The wall-clock time of an rcutils log line ``[LEVEL] [seconds.nanoseconds] ...``."""
    m = re.match(r"\[\w+\] \[(\d+\.\d+)\]", line)
    assert m, line
    return float(m.group(1))


@pytest.mark.slow
def test_the_tracker_publishes_again_after_the_synchronizer_is_killed_and_restarted(
    sequence, nodes, listener
):
    seq = sequence
    cams = list(seq.cameras)
    joints = listener.record(JointState, "/joint_states", depth=1000)
    sync_args = ros_param("cameras", cams)
    procs = [
        nodes.start("tracker", _tracker_args(seq, particles=20, layers=1)),
        nodes.start("synchronizer", sync_args),
        nodes.start(
            "replay",
            replay_args(seq, loop=True, wait_for_subscribers=1, publish_clock=False),
        ),
    ]
    listener.wait_for(lambda: len(joints) >= 3, 120, "the first estimates", procs)
    sync = procs.pop(1)
    sync.kill()  # SIGKILL: no shutdown, its DDS state (shared memory, lease) left behind
    sync.wait()
    killed = time.monotonic()
    # the tracker finishes the set it holds; an estimate after the restart is the new one's
    listener.wait_for(
        lambda: time.monotonic() - max(joints[-1][0], killed) > 1.5, 30, "the tracker quiet"
    )
    restarted = time.monotonic()
    procs.append(nodes.start("synchronizer", sync_args, label="synchronizer_restarted"))
    listener.wait_for(
        lambda: joints[-1][0] > restarted, 10, "an estimate within 10 s of the restart", procs
    )
    nodes.stop()
    log = nodes.log("tracker") + nodes.log("synchronizer_restarted")
    assert "Traceback" not in log


def test_a_matched_publisher_gone_silent_is_warned_about_then_heard_again(
    sequence, nodes, listener
):
    seq = sequence
    cams = list(seq.cameras)
    silent_after = 2.0
    joints = listener.record(JointState, "/joint_states")
    p = nodes.start(
        "tracker", _tracker_args(seq, silent_after=silent_after, process_every_set=True)
    )
    topics = [f"/synchronized/{c}/image_raw" for c in cams]
    pubs = [listener.node.create_publisher(Image, t, 10) for t in topics]
    listener.wait_matched(publishers=pubs, procs=[p])
    frames = MoboSequence(seq.root, SUBJECT, WALK, cams)

    def send(k: int) -> float:
        """Publish the set of frame k; the wall-clock time it was sent."""
        for pub, img in zip(pubs, frames.frame(k)):
            h, w = img.shape[:2]
            pub.publish(_image(round(k * 1e9 / FPS), w, h, data=img.tobytes()))
        return time.time()

    def warnings() -> list[str]:
        return [line for line in nodes.log("tracker").splitlines() if SILENCE_WARNING in line]

    for k in range(3):  # a few sets, then the publisher stays matched and sends nothing
        last = send(k)
        time.sleep(0.1)  # pacing: a set at a time, as a synchronizer sends them
    listener.wait_for(lambda: bool(warnings()), silent_after + 10, "the silence told", [p])
    (line,) = warnings()
    assert line.startswith("[WARN]"), line
    assert all(t.lstrip("/") in line for t in topics), line  # one line naming the topics
    # told once silent_after has passed since the last image (and soon after)
    assert silent_after - 0.2 <= _log_time(line) - last <= silent_after + 3.0, line
    listener.wait_for(lambda: len(joints) >= 3, 120, "the estimates of the three sets", [p])
    time.sleep(2 * silent_after)  # subscribed again meanwhile, told once however long it lasts
    assert len(warnings()) == 1, nodes.log("tracker")
    send(3)  # the subscriptions made again hear it: nothing is lost to them
    listener.wait_for(lambda: len(joints) >= 4, 60, "the estimate after the silence", [p])

    def told_again() -> list[str]:
        lines = nodes.log("tracker").splitlines()
        return [line for line in lines if "images arrive again" in line]

    listener.wait_for(lambda: bool(told_again()), 10, "the images told again", [p])
    nodes.stop()
    log = nodes.log("tracker")
    again = told_again()
    assert len(again) == 1 and again[0].startswith("[INFO]"), log
    assert all(t.lstrip("/") in again[0] for t in topics), again[0]
    assert re.search(r"subscribed again [1-9]\d* times?", again[0]), again[0]
    assert "Traceback" not in log
