# SPDX-License-Identifier: BSD-3-Clause
"""The replay node: MoBo frame directories and rosbag2 bags played onto the graph.

Sources (one of):

- ``bag``: any rosbag2 bag (ours or recorded on a robot, sqlite3 or mcap); every
  topic whose message type is installed is republished as recorded (raw CDR), with
  the QoS rosbag2 play would choose from the recorded offers;
- ``mobo_root`` + ``subject`` + ``walk``: a MoBo sequence (formats.md §1), the cameras
  and their calibration coming from the parameter file (``--ros-args --params-file
  calibration.yaml``): ``<camera>/image_raw`` (bgr8) and ``<camera>/camera_info``
  (plumb_bob: exact for OpenCV cameras, the closest fit for Tsai's model), frame k
  stamped k / fps.  With ``write_bag`` the sequence is first written as a rosbag2
  (``storage`` sqlite3 or mcap) and played from there.

Playback follows the bag's timestamps at ``rate``; ``loop``, ``start_offset``
(seconds from the start), ``start_paused``, and the services ``~/pause`` and
``~/resume`` (std_srvs/Trigger) control it.  With ``publish_clock`` the bag time goes
out on ``/clock`` (rosgraph_msgs/Clock) for nodes running with ``use_sim_time``.
"""

from __future__ import annotations

import importlib
import threading
import time

from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from std_srvs.srv import Trigger

from ..bag import (
    CAMERA_INFO,
    IMAGE,
    BagReader,
    camera_topics,
    check_camera_topics,
    mobo_messages,
    ns_to_stamp,
    write_mobo_bag,
)
from ..errors import InputError
from ..mobo import MoboSequence
from .common import (
    Parameters,
    calibration_from_node,
    check_camera_topic_names,
    reliable_qos,
    run,
)


def _message_class(msgtype: str | None):
    """The message class of a type name.

    The rclpy class for 'pkg/msg/Name', or None when that package is not installed or
    the name is not of that form (a recording's type without its package part).
    """
    parts = (msgtype or "").split("/")
    if len(parts) != 3 or parts[1] != "msg" or not all(part.isidentifier() for part in parts):
        return None
    pkg, _, name = parts
    try:
        return getattr(importlib.import_module(f"{pkg}.msg"), name)
    except (ImportError, AttributeError):
        return None


class ReplayNode(Node):
    node_name = "replay"
    SETTLE = 0.5  # seconds between the subscribers appearing and the first frame

    def __init__(self):
        super().__init__(self.node_name)
        self.exit_code = 0
        self.done = False
        p = Parameters(self)
        bag = p.declare("bag", "", "rosbag2 bag to play")
        root = p.declare("mobo_root", "", "MoBo root directory to play (instead of a bag)")
        subject = p.any_value("subject", "MoBo subject id (five digits)")
        # '-p subject:=04002' arrives as the integer 4002: MoBo ids have five digits
        subject = (
            "04002"
            if subject is None
            else f"{subject:05d}"
            if isinstance(subject, int)
            else str(subject)
        )
        walk = p.declare("walk", "slowWalk", "MoBo walk")
        fps = p.declare("fps", 30.0, "MoBo frame rate", low=0.001, high=10000.0)
        prefix = p.declare("topic_prefix", "", "namespace for the MoBo topics")
        check_camera_topic_names(self, [], prefix, "topic_prefix")
        write_bag = p.declare(
            "write_bag", "", "write the MoBo sequence to this rosbag2, then play it"
        )
        storage = p.declare(
            "storage", "sqlite3", "storage of write_bag", choices=("sqlite3", "mcap")
        )
        overwrite = p.declare("overwrite", False, "replace an existing write_bag")
        self.rate = p.declare(
            "rate", 1.0, "playback rate (2.0: twice as fast)", low=0.001, high=1000.0
        )
        self.loop = p.declare("loop", False, "start again at the end")
        offset = p.declare(
            "start_offset", 0.0, "seconds into the recording to start at", low=0.0, high=1e9
        )
        self.paused = p.declare(
            "start_paused", False, "wait for ~/resume before playing", read_only=True
        )
        self.publish_clock = p.declare("publish_clock", True, "publish the bag time on /clock")
        clock_hz = p.declare(
            "clock_frequency",
            100.0,
            "/clock messages per second of wall time while playing",
            low=1.0,
            high=10000.0,
        )
        self.wait_for = p.declare(
            "wait_for_subscribers",
            0,
            "before playing, wait until every image topic has this many subscribers",
            low=0,
            high=1000,
        )
        self.exit_at_end = p.declare(
            "exit_at_end", False, "shut down when playback ends (unless looping)"
        )
        if bool(bag) == bool(root):
            raise InputError("give exactly one of the parameters 'bag' and 'mobo_root'")

        self.reader: BagReader | None = None
        if root:
            calib = calibration_from_node(p)
            check_camera_topic_names(
                self,
                list(calib.cameras),
                prefix,
                "topic_prefix",
                ("image_raw", "camera_info"),
                absolute=True,
            )
            seq = MoboSequence(root, subject, walk, list(calib.cameras))
            if write_bag:
                summary = write_mobo_bag(
                    seq,
                    calib,
                    write_bag,
                    fps=fps,
                    storage=storage,
                    topic_prefix=prefix,
                    overwrite=overwrite,
                )
                self.get_logger().info(
                    f"wrote {summary.frames} frames to {summary.path} ({storage})"
                )
                bag = write_bag
            else:
                self._source = lambda start: mobo_messages(
                    seq, calib, fps, prefix, frames=self._frames_from(start, len(seq), fps)
                )
                self._types = {}
                for c in calib.cameras:
                    image_topic, info_topic = camera_topics(c, prefix)
                    self._types[image_topic] = (IMAGE, reliable_qos(10))
                    self._types[info_topic] = (CAMERA_INFO, reliable_qos(10))
                self._start_ns, self._end_ns = 0, round((len(seq) - 1) * 1e9 / fps)
        if bag:
            cameras = (
                None
                if root
                else p.any_value(
                    "cameras",
                    "calibration's camera names: each must have its image topic in the bag",
                )
            )
            if cameras is not None and (
                not isinstance(cameras, list) or not all(isinstance(c, str) for c in cameras)
            ):
                raise InputError("parameter 'cameras': must be a list of camera names")
            self.reader = reader = BagReader(bag)
            check_camera_topics(reader, cameras, prefix)
            self._types = {}
            for name, topic in reader.topics.items():
                if topic.msgtype is None or _message_class(topic.msgtype) is None:
                    self.get_logger().warning(
                        f"{bag}: not replaying {name} ({topic.msgtype}: type not installed "
                        "or not a 'package/msg/Name')"
                    )
                    continue
                q = topic.playback_qos()
                self._types[name] = (
                    topic.msgtype,
                    QoSProfile(
                        history=HistoryPolicy.KEEP_LAST,
                        depth=q.depth,
                        reliability=ReliabilityPolicy.RELIABLE
                        if q.reliability == "reliable"
                        else ReliabilityPolicy.BEST_EFFORT,
                        durability=DurabilityPolicy.TRANSIENT_LOCAL
                        if q.durability == "transient_local"
                        else DurabilityPolicy.VOLATILE,
                    ),
                )
            if not self._types:
                raise InputError(f"{bag}: no topic with an installed message type to replay")
            self._start_ns, self._end_ns = self.reader.start_ns, self.reader.end_ns
            topics = list(self._types)
            self._source = lambda start: reader.messages(topics, start_ns=start)
        self._first_ns = self._start_ns + round(offset * 1e9)
        if self._first_ns > self._end_ns:
            raise InputError(
                f"parameter 'start_offset': {offset} s is past the end of the recording "
                f"({(self._end_ns - self._start_ns) / 1e9:.3f} s)"
            )
        self.publishers_by_topic = {
            t: self.create_publisher(_message_class(mt), t, qos)
            for t, (mt, qos) in self._types.items()
        }
        self.clock_pub = (
            self.create_publisher(Clock, "/clock", reliable_qos(10))
            if self.publish_clock
            else None
        )
        self.create_service(Trigger, "~/pause", self._pause)
        self.create_service(Trigger, "~/resume", self._resume)
        self._cond = threading.Condition()
        self._running = True
        self.bag_now_ns = self._first_ns
        self.published = 0
        self.loops = 0
        self._clock_period = 1.0 / clock_hz
        self._thread = threading.Thread(target=self._play, name="replay", daemon=True)
        self._thread.start()
        self.get_logger().info(
            f"replaying {len(self._types)} topics from {bag or root} at rate {self.rate}"
            + (" (paused: call ~/resume)" if self.paused else "")
        )

    @staticmethod
    def _frames_from(start_ns: int, count: int, fps: float):
        first = max(0, -(-start_ns * fps // 1e9))
        return range(int(first), count)

    # -- services -----------------------------------------------------------------
    def _pause(self, request, response):
        with self._cond:
            response.success = not self.paused
            response.message = "paused" if not self.paused else "already paused"
            self.paused = True
        return response

    def _resume(self, request, response):
        with self._cond:
            response.success = self.paused
            response.message = "playing" if self.paused else "already playing"
            self.paused = False
            self._cond.notify_all()
        return response

    # -- playback -------------------------------------------------------------------
    def _publish_clock(self, ns: int) -> None:
        if self.clock_pub is not None:
            msg = Clock()
            msg.clock.sec, msg.clock.nanosec = ns_to_stamp(ns)
            self.clock_pub.publish(msg)

    def _wait_until(self, bag_ns: int, anchor) -> bool:
        """Sleep until ``bag_ns`` is due (publishing /clock meanwhile); False to stop."""
        while True:
            with self._cond:
                while self.paused and self._running:
                    pause_start = time.monotonic()
                    self._cond.wait(0.1)
                    anchor[0] += time.monotonic() - pause_start  # paused time does not count
                if not self._running:
                    return False
            wall_due = anchor[0] + (bag_ns - anchor[1]) / 1e9 / self.rate
            left = wall_due - time.monotonic()
            if left <= 0:
                return True
            time.sleep(min(left, self._clock_period))
            now_bag = anchor[1] + round((time.monotonic() - anchor[0]) * self.rate * 1e9)
            self.bag_now_ns = min(now_bag, bag_ns)
            self._publish_clock(self.bag_now_ns)

    def _wait_for_subscribers(self) -> bool:
        images = [
            pub
            for topic, pub in self.publishers_by_topic.items()
            if self._types[topic][0] == IMAGE
        ]
        told = False
        while (
            self._running
            and self.wait_for
            and min((p.get_subscription_count() for p in images), default=self.wait_for)
            < self.wait_for
        ):
            if not told:
                self.get_logger().info(
                    f"waiting for {self.wait_for} subscriber(s) on every image topic"
                )
                told = True
            time.sleep(0.05)
        if self.wait_for and self._running:
            # the subscribers' side matches this publisher a little after this side matched
            # them; a best-effort reader drops what comes before (the first frames)
            time.sleep(self.SETTLE)
        return self._running

    def _play(self) -> None:
        try:
            if not self._wait_for_subscribers():
                return
            while True:
                anchor: list = []  # [wall time of bag time anchor[1], anchor[1]]
                for msg in self._source(self._first_ns):
                    pub = self.publishers_by_topic.get(msg.topic)
                    if pub is None:
                        continue
                    if not anchor:
                        # the schedule starts once the first message is ready: opening the
                        # source and decoding its first frames would otherwise be made up for
                        # by a burst of the frames after them
                        anchor[:] = [time.monotonic(), self._first_ns]
                    if not self._wait_until(msg.log_time_ns, anchor):
                        return
                    self.bag_now_ns = msg.log_time_ns
                    self._publish_clock(msg.log_time_ns)
                    pub.publish(msg.data)
                    self.published += 1
                if not self.loop or not self._running:
                    break
                self.loops += 1
            self.get_logger().info(f"playback finished: {self.published} messages")
        except InputError as e:
            self.get_logger().error(str(e))
            self.exit_code = 1
        except (
            Exception
        ) as e:  # publishing while the node shuts down, or a bug: one line, no traceback
            if not self._running:
                return
            self.get_logger().error(f"playback stopped: {type(e).__name__}: {e}")
            self.exit_code = 1
        if self.exit_at_end and self._running:
            self.done = True  # common.run stops spinning and closes the node

    def close(self) -> None:
        with self._cond:
            self._running = False
            self._cond.notify_all()
        if self._thread.is_alive():
            self._thread.join(timeout=5)
        if self.reader is not None:
            self.reader.close()


def main(args=None) -> int:
    return run(ReplayNode, args=args, threads=2)


if __name__ == "__main__":
    raise SystemExit(main())
