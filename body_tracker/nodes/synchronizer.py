# SPDX-License-Identifier: BSD-3-Clause
"""The synchronizer node: time-aligned image sets from N cameras.

Subscribes ``<input_prefix>/<camera>/image_raw`` for each name in ``cameras`` (three by
default), reliable while every publisher on the topic is and best effort otherwise
(``input_reliability``, :func:`body_tracker.nodes.common.input_reliability`), matches
them with the approximate-time policy of :mod:`body_tracker.timesync` (one image per
camera, stamps within ``slop`` seconds, bounded queues, each image used once, sets
never crossing in time) and republishes
every set on ``<output_prefix>/<camera>/image_raw`` with one common stamp, so the
tracker can join them exactly.  ``/diagnostics`` reports sets, drops per camera,
incomplete instants and cameras that have gone silent.

Time going back (a replay that loops, a bag or camera that restarts) restarts the
matching (:class:`body_tracker.timesync.TimeJumpWatch`): one stamp older than its
topic's last by more than ``reset_after`` seconds, or ``time_jump_images`` images in a
row older than the last (each newer than the one before), so loops of any length
work; a single stray old image is dropped instead.  The restart is logged at INFO,
the first three times and then at most once a minute; ``/diagnostics`` counts them.

Memory is bounded: ``queue_size`` images per camera in the matcher (the oldest
overflow first, warned once per camera with the likely cause), ``queue_size``
formed sets held for subscribers (``wait_for_subscribers``), ``queue_size`` held-back
images per camera while a time jump is being confirmed.

A camera topic whose publishers are matched but that delivers nothing for
``silent_after`` seconds (a replay or driver restarted and not heard) is warned about
and subscribed again, then again at growing intervals while the silence lasts
(:class:`body_tracker.nodes.common.SilentInputs`); the images arriving again are told
at INFO.
"""

from __future__ import annotations

import collections
import threading

from diagnostic_msgs.msg import DiagnosticArray
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import ReliabilityPolicy
from sensor_msgs.msg import Image

from ..bag import ns_to_stamp, stamp_to_ns
from ..calibration import check_camera_names
from ..errors import InputError
from ..timesync import ApproximateTimeSync, TimeJumpWatch
from ..topics import SYNCHRONIZED, camera_topic
from .common import (
    INPUT_RELIABILITY,
    OK,
    WARN,
    OnceLog,
    Parameters,
    RateLimitedLog,
    SilentInputs,
    check_camera_topic_names,
    diagnostic,
    input_reliability,
    reliable_qos,
    run,
    volatile_qos,
)


def _topic(prefix: str, camera: str) -> str:
    return camera_topic(camera, "image_raw", prefix)


class SynchronizerNode(Node):
    node_name = "synchronizer"

    def __init__(self):
        super().__init__(self.node_name)
        p = Parameters(self)
        self.cameras = p.declare(
            "cameras",
            ["vr03_7", "vr05_7", "vr07_7"],
            "camera names, in order",
            kind=Parameter.Type.STRING_ARRAY,
        )
        if not self.cameras or len(set(self.cameras)) != len(self.cameras):
            raise InputError("parameter 'cameras': give distinct camera names")
        check_camera_names(self.cameras, "parameter 'cameras'")
        slop = p.declare(
            "slop", 0.010, "largest spread of stamps in a set, seconds", low=0.0, high=10.0
        )
        queue = p.declare(
            "queue_size", 10, "images kept per camera while matching", low=1, high=10000
        )
        fps = p.declare(
            "expected_fps",
            0.0,
            "cameras' frame rate if known (emits sets without waiting for "
            "the next image); 0: unknown",
            low=0.0,
            high=10000.0,
        )
        jitter = p.declare(
            "expected_jitter",
            0.002,
            "stamp jitter allowed for expected_fps, seconds",
            low=0.0,
            high=1.0,
        )
        self.reset_after = p.declare(
            "reset_after",
            1.0,
            "a stamp this many seconds older than its topic's last resets the matcher",
            low=0.0,
            high=1e6,
        )
        jump_images = p.declare(
            "time_jump_images",
            2,
            "this many images in a row on one topic, each older "
            "than the topic's last but newer than the one before, mean time went back "
            "(a loop shorter than reset_after): the matching restarts",
            low=1,
            high=1000,
        )
        self.silent_after = p.declare(
            "silent_after",
            2.0,
            "seconds without images before a camera is reported silent",
            low=0.1,
            high=1e6,
        )
        self.wait_for = p.declare(
            "wait_for_subscribers",
            0,
            "hold sets (up to queue_size) until every output topic has this many subscribers",
            low=0,
            high=1000,
        )
        self.input_mode = p.declare(
            "input_reliability",
            "auto",
            "QoS reliability of the camera subscriptions: auto (reliable while every "
            "publisher on the topic offers it, as the replay node and bag playback do; "
            "best effort once one does not), best_effort (matches every driver; an image "
            "lost on the way loses its set), reliable (loses none; matches only reliable "
            "publishers)",
            choices=INPUT_RELIABILITY,
        )
        in_prefix = p.declare("input_prefix", "", "namespace of the camera image topics")
        out_prefix = p.declare(
            "output_prefix", SYNCHRONIZED, "namespace of the synchronized topics"
        )
        # before any topic is made: a bad name is one line, not rclpy's exception
        check_camera_topic_names(self, self.cameras, in_prefix, "input_prefix")
        check_camera_topic_names(self, self.cameras, out_prefix, "output_prefix")
        period = int(max(0.0, 1e9 / fps - 2e9 * jitter)) if fps > 0 else 0
        self.sync = ApproximateTimeSync(
            len(self.cameras), round(slop * 1e9), queue, min_period_ns=period
        )
        self.inputs = [_topic(in_prefix, c) for c in self.cameras]
        self.outputs = [
            self.create_publisher(Image, _topic(out_prefix, c), reliable_qos(queue))
            for c in self.cameras
        ]
        self.pub_diag = self.create_publisher(DiagnosticArray, "/diagnostics", reliable_qos(10))
        self.problems = OnceLog(self)
        self._lock = threading.Lock()
        self.watch = TimeJumpWatch(
            len(self.cameras),
            confirm=jump_images,
            reset_after_ns=round(self.reset_after * 1e9),
            hold=max(queue, jump_images),
        )
        self.jump_log = RateLimitedLog(self, "info")
        self._overflow_told: set = set()
        self._silent_told: set = set()
        self._last_seen: list[int | None] = [None] * len(self.cameras)
        self._started = self.get_clock().now().nanoseconds
        self._pending: collections.deque = collections.deque()
        self._queue = queue
        self.held_dropped = 0
        self._subscribed_since = None
        if self.wait_for:
            self.create_timer(0.05, self._flush)
        self._reliability: list = [None] * len(self.inputs)  # what each subscription asks
        self._incomplete_told = False
        # matched but silent camera topics (a restarted replay or driver unheard): subscribed again
        self.silence = SilentInputs(
            self, self.inputs, self._input_subscription, self._on_image, self.silent_after
        )
        self._subscribe_inputs()
        if self.input_mode == "auto":  # publishers come and go: follow what they offer
            self.create_timer(0.5, self._subscribe_inputs)
        self.create_timer(self.silence.period, self.silence.check)
        self.create_timer(1.0, self._diagnostics)
        self.get_logger().info(
            f"matching {', '.join(self.inputs)} within {slop * 1000:.1f} ms "
            f"-> {_topic(out_prefix, '<camera>')}"
        )

    def _subscribe_inputs(self) -> None:
        """Subscribe each camera topic with the reliability its publishers call for.

        With ``input_reliability`` auto a topic without publishers is subscribed once one
        appears, and a subscription is made again when what they offer changes (a
        best-effort driver joins a reliable replay's topic); images in flight then are lost.
        """
        for i, topic in enumerate(self.inputs):
            offered = (
                [e.qos_profile.reliability for e in self.get_publishers_info_by_topic(topic)]
                if self.input_mode == "auto"
                else []
            )
            want = input_reliability(self.input_mode, offered)
            if want is None or want == self._reliability[i]:
                continue
            before, self._reliability[i] = self._reliability[i], want
            self.silence.subscribe(i)
            if self.input_mode == "auto":
                why = (
                    "reliable (every publisher offers it)"
                    if want == ReliabilityPolicy.RELIABLE
                    else "best effort (a publisher offers nothing more)"
                )
                again = "" if before is None else " again: what its publishers offer changed"
                self.get_logger().info(f"{topic}: subscribed {why}{again}")

    def _input_subscription(self, i: int, callback):
        """Camera topic i's subscription, with the reliability chosen for it (None: none yet)."""
        if self._reliability[i] is None:
            return None
        return self.create_subscription(
            Image,
            self.inputs[i],
            callback,
            volatile_qos(self._reliability[i], self._queue),
            # auto: a publisher this subscription cannot match is followed within the
            # poll, not warned about by rclpy (reliable: its warning says what is wrong)
            event_callbacks=(
                SubscriptionEventCallbacks(incompatible_qos=lambda _event: None)
                if self.input_mode == "auto"
                else None
            ),
        )

    def _on_image(self, i: int, msg: Image) -> None:
        stamp = stamp_to_ns(msg.header.stamp)
        now = self.get_clock().now().nanoseconds
        if len(msg.data) < msg.step * msg.height:
            self.problems(
                self.inputs[i],
                "truncated",
                f"image data holds {len(msg.data)} bytes, "
                f"step x height is {msg.step * msg.height}",
            )
            return
        with self._lock:
            self._last_seen[i] = now
            verdict = self.watch.offer(i, stamp, msg)
            if verdict.discarded:
                self.problems(
                    self.inputs[i],
                    "order",
                    "stamp not after the last one on this topic (a stray "
                    "image: the ones after it were in order)",
                )
            if verdict.kind == "held":
                return
            if verdict.kind == "jump":
                self.sync.reset()
                self.jump_log(
                    f"{self.inputs[i]}: time went back by {verdict.back_ns / 1e9:.3f} s "
                    "(a looping "
                    f"or restarted source); matching afresh (reset {self.watch.jumps})"
                )
            for k, t, m in verdict.released:
                self._add(k, t, m)
            self._check_overflow()
        self._flush()

    def _add(self, i: int, stamp: int, msg: Image) -> None:
        for s in self.sync.add(i, stamp, msg):
            if len(self._pending) >= self._queue:
                self._pending.popleft()
                self.held_dropped += 1
                if self.held_dropped == 1:
                    self.get_logger().warning(
                        f"{self.held_dropped} set dropped while holding sets for subscribers "
                        f"(wait_for_subscribers {self.wait_for}, queue_size {self._queue}): "
                        "no tracker subscribed in time; "
                        "further drops are counted in /diagnostics (held_dropped)"
                    )
            self._pending.append(s)

    def _check_overflow(self) -> None:
        """Warn once per camera when its queue overflows: its partners' images do not come."""
        st = self.sync.stats
        for k, n in enumerate(st.overflow):
            if n and k not in self._overflow_told:
                self._overflow_told.add(k)
                quiet = [t for t, q in zip(self.inputs, self.sync.queued) if q == 0]
                cause = (
                    f"no images are waiting on {', '.join(quiet)}"
                    if quiet
                    else "the cameras' stamps never come within slop of each other"
                )
                self.get_logger().warning(
                    f"{self.inputs[k]}: {self.sync.queue_size} images waiting without a set, "
                    "dropping the oldest "
                    f"(likely cause: {cause}; "
                    f"check the cameras and 'slop' {self.sync.slop_ns / 1e9:g} s); "
                    "further overflow is counted in /diagnostics"
                )

    SETTLE_NS = 500_000_000  # the graph lists a subscriber before DDS has matched it to our writer

    def _flush(self) -> None:
        """Publish the sets formed so far.

        Publish the sets formed so far (once the outputs have had their subscribers for
        SETTLE_NS: sets published before the match would never reach them).
        """
        if self.wait_for:
            if min(pub.get_subscription_count() for pub in self.outputs) < self.wait_for:
                self._subscribed_since = None
                return
            now = self.get_clock().now().nanoseconds
            if self._subscribed_since is None:
                self._subscribed_since = now
            if now - self._subscribed_since < self.SETTLE_NS:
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
            queued = self.sync.queued
            jumps, strays, held = self.watch.jumps, self.watch.strays, self.watch.held
        never = [topic for topic, t in zip(self.inputs, seen) if t is None]
        quiet = [
            topic
            for topic, t in zip(self.inputs, seen)
            if t is not None and now - t > self.silent_after * 1e9
        ]
        values: dict = {
            "sets": st.emitted,
            "incomplete_instants": st.incomplete_instants,
            "resets": jumps,
            "held_dropped": self.held_dropped,
            "sets_waiting": len(self._pending),
            "images_held_back": held,
            "stray_images": strays,
            "problems": self.problems.total(),
            "resubscriptions": self.silence.resubscriptions,
        }
        names = {
            ReliabilityPolicy.RELIABLE: "reliable",
            ReliabilityPolicy.BEST_EFFORT: "best_effort",
        }
        for cam, r in zip(self.cameras, self._reliability):
            values[f"{cam}.subscription"] = names.get(r, "none yet")
        for cam, rec, drop, over, q in zip(
            self.cameras, st.received, st.dropped, st.overflow, queued
        ):
            values[f"{cam}.received"] = rec
            values[f"{cam}.dropped"] = drop
            values[f"{cam}.overflow"] = over
            values[f"{cam}.queued"] = q
        for topic, t in zip(self.inputs, seen):
            if t is not None and topic not in quiet:
                self._silent_told.discard(topic)  # heard again: a later silence is told again
        started_long_ago = now - self._started > self.silent_after * 1e9
        for topic in (never if started_long_ago else []) + quiet:
            if topic not in self._silent_told:
                self._silent_told.add(topic)
                what = (
                    "no images yet"
                    if topic in never
                    else f"no images for over {self.silent_after:g} s"
                )
                self.get_logger().warning(
                    f"{topic}: {what}; no sets can be formed without it (told once per "
                    "camera; /diagnostics keeps reporting it)"
                )
        # an instant left incomplete, not explained by an overflow or a camera never heard
        if (
            st.incomplete_instants
            and not self._incomplete_told
            and not self._overflow_told
            and not never
        ):
            self._incomplete_told = True
            best_effort = [
                t
                for t, r in zip(self.inputs, self._reliability)
                if r == ReliabilityPolicy.BEST_EFFORT
            ]
            self.get_logger().warning(
                "an instant without a whole set: an image of it never came "
                + (
                    f"(a camera skipped a frame, or one of the best-effort subscriptions "
                    f"{', '.join(best_effort)} lost it; input_reliability reliable keeps "
                    "every image a reliable publisher sends)"
                    if best_effort
                    else "(a camera skipped a frame)"
                )
                + "; told once, /diagnostics counts them (incomplete_instants)"
            )
        level, message = OK, f"{st.emitted} sets"
        if never or quiet:
            parts = (["no images yet on " + ", ".join(never)] if never else []) + (
                [f"silent for over {self.silent_after:g} s: " + ", ".join(quiet)] if quiet else []
            )
            level, message = WARN, "; ".join(parts) + ": no sets can be formed"
        self.pub_diag.publish(diagnostic(self, "sets", level, message, values))


def main(args=None) -> int:
    return run(SynchronizerNode, args=args, threads=1)


if __name__ == "__main__":
    raise SystemExit(main())
