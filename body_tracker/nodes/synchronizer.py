"""The synchronizer node: time-aligned image sets from N cameras.

Subscribes ``<input_prefix>/<camera>/image_raw`` for each name in ``cameras`` (three by
default) with sensor-data QoS, matches them with the approximate-time policy of
:mod:`body_tracker.timesync` (one image per camera, stamps within ``slop`` seconds,
bounded queues, each image used once, sets never crossing in time) and republishes
every set on ``<output_prefix>/<camera>/image_raw`` with one common stamp, so the
tracker can join them exactly.  ``/diagnostics`` reports sets, drops per camera,
incomplete instants and cameras that have gone silent.

A stamp older than the last on its topic by more than ``reset_after`` seconds (a
replay that loops, a camera that restarts) resets the matcher instead of being
dropped as out of order.
"""

from __future__ import annotations

import collections
import threading

from diagnostic_msgs.msg import DiagnosticArray
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import Image

from ..bag import ns_to_stamp, stamp_to_ns
from ..errors import InputError
from ..timesync import ApproximateTimeSync
from .common import OK, WARN, OnceLog, Parameters, diagnostic, reliable_qos, run, sensor_qos


def _topic(prefix: str, camera: str) -> str:
    prefix = prefix.strip("/")
    return f"{prefix}/{camera}/image_raw" if prefix else f"{camera}/image_raw"


class SynchronizerNode(Node):
    node_name = "synchronizer"

    def __init__(self):
        super().__init__(self.node_name)
        p = Parameters(self)
        self.cameras = p.declare("cameras", ["vr03_7", "vr05_7", "vr07_7"], "camera names, in order",
                                 kind=Parameter.Type.STRING_ARRAY)
        if not self.cameras or len(set(self.cameras)) != len(self.cameras):
            raise InputError("parameter 'cameras': give distinct camera names")
        slop = p.declare("slop", 0.010, "largest spread of stamps in a set, seconds", low=0.0, high=10.0)
        queue = p.declare("queue_size", 10, "images kept per camera while matching", low=1, high=10000)
        fps = p.declare("expected_fps", 0.0, "cameras' frame rate if known (emits sets without waiting for "
                        "the next image); 0: unknown", low=0.0, high=10000.0)
        jitter = p.declare("expected_jitter", 0.002, "stamp jitter allowed for expected_fps, seconds",
                           low=0.0, high=1.0)
        self.reset_after = p.declare("reset_after", 1.0, "a stamp this many seconds older than its topic's "
                                     "last resets the matcher", low=0.0, high=1e6)
        self.silent_after = p.declare("silent_after", 2.0, "seconds without images before a camera is "
                                      "reported silent", low=0.1, high=1e6)
        self.wait_for = p.declare("wait_for_subscribers", 0, "hold sets (up to queue_size) until every output "
                                  "topic has this many subscribers", low=0, high=1000)
        in_prefix = p.declare("input_prefix", "", "namespace of the camera image topics")
        out_prefix = p.declare("output_prefix", "synchronized", "namespace of the synchronized topics")
        period = int(max(0.0, 1e9 / fps - 2e9 * jitter)) if fps > 0 else 0
        self.sync = ApproximateTimeSync(len(self.cameras), round(slop * 1e9), queue, min_period_ns=period)
        self.inputs = [_topic(in_prefix, c) for c in self.cameras]
        self.outputs = [self.create_publisher(Image, _topic(out_prefix, c), reliable_qos(queue))
                        for c in self.cameras]
        self.pub_diag = self.create_publisher(DiagnosticArray, "/diagnostics", reliable_qos(10))
        self.problems = OnceLog(self)
        self._lock = threading.Lock()
        self._last_stamp = [None] * len(self.cameras)
        self._last_seen = [None] * len(self.cameras)
        self.resets = 0
        self._pending: collections.deque = collections.deque()
        self._queue = queue
        self.held_dropped = 0
        if self.wait_for:
            self.create_timer(0.05, self._flush)
        for i, topic in enumerate(self.inputs):
            self.create_subscription(Image, topic, lambda m, i=i: self._on_image(i, m), sensor_qos(queue))
        self.create_timer(1.0, self._diagnostics)
        self.get_logger().info(f"matching {', '.join(self.inputs)} within {slop * 1000:.1f} ms "
                               f"-> {_topic(out_prefix, '<camera>')}")

    def _on_image(self, i: int, msg: Image) -> None:
        stamp = stamp_to_ns(msg.header.stamp)
        now = self.get_clock().now().nanoseconds
        if len(msg.data) < msg.step * msg.height:
            self.problems(self.inputs[i], "truncated", f"image data holds {len(msg.data)} bytes, "
                          f"step x height is {msg.step * msg.height}")
            return
        with self._lock:
            self._last_seen[i] = now
            last = self._last_stamp[i]
            if last is not None and last - stamp > self.reset_after * 1e9:
                self.get_logger().info(f"{self.inputs[i]}: time jumped back by {(last - stamp) / 1e9:.2f} s; "
                                       "starting the matching afresh")
                self.sync.reset()
                self._last_stamp = [None] * len(self.cameras)
                self.resets += 1
                last = None
            elif last is not None and stamp <= last:
                self.problems(self.inputs[i], "order", f"stamp {stamp / 1e9:.6f} s is not after the last one")
            self._last_stamp[i] = stamp if last is None else max(last, stamp)
            sets = self.sync.add(i, stamp, msg)
            for s in sets:
                if len(self._pending) >= self._queue:
                    self._pending.popleft()
                    self.held_dropped += 1
                self._pending.append(s)
        self._flush()

    def _flush(self) -> None:
        """Publish the sets formed so far (once the outputs have their subscribers)."""
        if self.wait_for and min(pub.get_subscription_count() for pub in self.outputs) < self.wait_for:
            return
        while True:
            with self._lock:
                if not self._pending:
                    return
                s = self._pending.popleft()
            sec, nanosec = ns_to_stamp(s.stamp_ns)
            for pub, image in zip(self.outputs, s.payloads):
                image.header.stamp.sec, image.header.stamp.nanosec = sec, nanosec
                pub.publish(image)

    def _diagnostics(self) -> None:
        now = self.get_clock().now().nanoseconds
        with self._lock:
            st = self.sync.stats
            seen = list(self._last_seen)
        never = [topic for topic, t in zip(self.inputs, seen) if t is None]
        quiet = [topic for topic, t in zip(self.inputs, seen) if t is not None and now - t > self.silent_after * 1e9]
        values = {"sets": st.emitted, "incomplete_instants": st.incomplete_instants, "resets": self.resets,
                  "held_dropped": self.held_dropped,
                  "problems": self.problems.total()}
        for cam, rec, drop in zip(self.cameras, st.received, st.dropped):
            values[f"{cam}.received"] = rec
            values[f"{cam}.dropped"] = drop
        level, message = OK, f"{st.emitted} sets"
        if never or quiet:
            parts = (["no images yet on " + ", ".join(never)] if never else []) + \
                    ([f"silent for over {self.silent_after:g} s: " + ", ".join(quiet)] if quiet else [])
            level, message = WARN, "; ".join(parts) + ": no sets can be formed"
        self.pub_diag.publish(diagnostic(self, "sets", level, message, values))


def main(args=None) -> int:
    return run(SynchronizerNode, args=args, threads=1)


if __name__ == "__main__":
    raise SystemExit(main())
