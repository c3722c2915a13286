# SPDX-License-Identifier: BSD-3-Clause
"""What the three nodes share: start-up and shutdown, parameters, QoS, reporting.

Nodes are thin: they declare parameters (with descriptors and ranges), convert
messages and hand the work to the ROS-free core.  A bad parameter at start-up ends the
node with one line naming it and exit status 2; a bad message at run time is logged
once per topic and kind, counted, and skipped.
"""

from __future__ import annotations

import collections
import os
import re
import signal
import sys
import tempfile
import threading
import time
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
import rclpy
from rclpy.exceptions import (
    InvalidHandle,
    InvalidParameterTypeException,
    InvalidParameterValueException,
    InvalidTopicNameException,
    ParameterUninitializedException,
)
from rclpy.executors import (
    ExternalShutdownException,
    MultiThreadedExecutor,
    SingleThreadedExecutor,
)
from rclpy.expand_topic_name import expand_topic_name
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from rclpy.validate_topic_name import validate_topic_name

from ..calibration import Calibration, calibration_from_parameters, check_camera_names
from ..camera import TsaiCamera
from ..errors import InputError
from ..rosenv import release_orphaned_ports, remove_stale_segments
from ..settings import Setting
from ..topics import camera_topic

_TYPE_NAMES = {
    Parameter.Type.BOOL: "a boolean",
    Parameter.Type.INTEGER: "an integer",
    Parameter.Type.DOUBLE: "a double",
    Parameter.Type.STRING: "a string",
    Parameter.Type.STRING_ARRAY: "a list of strings",
    Parameter.Type.DOUBLE_ARRAY: "a list of doubles",
    Parameter.Type.INTEGER_ARRAY: "a list of integers",
}


def volatile_qos(reliability: ReliabilityPolicy, depth: int) -> QoSProfile:
    """Keep last ``depth``, volatile, with ``reliability``."""
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=depth,
        reliability=reliability,
        durability=DurabilityPolicy.VOLATILE,
    )


def sensor_qos(depth: int = 10) -> QoSProfile:
    """Best effort, volatile: matches reliable and best-effort camera drivers alike."""
    return volatile_qos(ReliabilityPolicy.BEST_EFFORT, depth)


INPUT_RELIABILITY = ("auto", "best_effort", "reliable")


def input_reliability(mode: str, offered) -> ReliabilityPolicy | None:
    """The reliability to subscribe a camera topic with, given its publishers' (``offered``).

    ``best_effort`` matches every publisher, but an image lost on the way (a busy
    subscriber, UDP without room in its socket) loses its whole set; ``reliable`` loses
    none and matches only reliable publishers.  ``auto`` asks reliable while every
    publisher offers it (the replay node, a bag's playback, most drivers' default QoS)
    and best effort once one does not (a sensor-data driver); None while the topic has
    no publisher yet (subscribe when one appears).
    """
    if mode == "reliable":
        return ReliabilityPolicy.RELIABLE
    if mode == "best_effort":
        return ReliabilityPolicy.BEST_EFFORT
    if mode != "auto":
        raise ValueError(
            f"input reliability {mode!r} is not one of {', '.join(INPUT_RELIABILITY)}"
        )
    offered = list(offered)
    if not offered:
        return None
    if all(r == ReliabilityPolicy.RELIABLE for r in offered):
        return ReliabilityPolicy.RELIABLE
    return ReliabilityPolicy.BEST_EFFORT


def reliable_qos(depth: int = 10) -> QoSProfile:
    """What our nodes publish with: serves reliable and best-effort subscribers."""
    return volatile_qos(ReliabilityPolicy.RELIABLE, depth)


class Parameters:
    """Declares a node's parameters with descriptors and turns errors into InputError."""

    def __init__(self, node: Node):
        self.node = node

    def declare(
        self,
        name: str,
        default,
        description: str,
        *,
        low=None,
        high=None,
        choices=None,
        read_only: bool = True,
        kind: Parameter.Type | None = None,
        constraints: str = "",
    ):
        kind = kind or _parameter_type(default)
        desc = ParameterDescriptor(
            name=name, type=kind.value, description=description, read_only=read_only
        )
        if choices:
            desc.additional_constraints = "one of: " + ", ".join(choices)
        elif constraints:
            desc.additional_constraints = constraints
        if low is not None or high is not None:
            if kind == Parameter.Type.INTEGER:
                desc.integer_range = [
                    IntegerRange(from_value=int(low), to_value=int(high), step=0)
                ]
            else:
                desc.floating_point_range = [
                    FloatingPointRange(from_value=float(low), to_value=float(high), step=0.0)
                ]
        try:
            if isinstance(default, (list, tuple)) and not default:
                # an empty list has no type of its own: declare the type, default to []
                value: Any
                try:
                    value = self.node.declare_parameter(name, kind, desc).value
                except ParameterUninitializedException:
                    value = None
                value = [] if value is None else list(value)
            else:
                value = self.node.declare_parameter(name, default, desc).value
        except InvalidParameterTypeException:
            raise InputError(
                f"parameter '{name}': must be {_TYPE_NAMES.get(kind, kind.name)}"
                + (
                    " (write doubles with a decimal point, e.g. 1.0)"
                    if kind == Parameter.Type.DOUBLE
                    else ""
                )
            ) from None
        except InvalidParameterValueException:
            raise InputError(f"parameter '{name}': must lie in [{low}, {high}]") from None
        if choices and value not in choices:
            raise InputError(f"parameter '{name}': {value!r} is not one of {', '.join(choices)}")
        return value

    def any_value(self, name: str, description: str):
        """A parameter of any type that must be given (calibration keys)."""
        desc = ParameterDescriptor(
            name=name, description=description, dynamic_typing=True, read_only=True
        )
        try:
            return self.node.declare_parameter(name, None, desc).value
        except ParameterUninitializedException:
            return None


_KINDS = {
    bool: Parameter.Type.BOOL,
    int: Parameter.Type.INTEGER,
    float: Parameter.Type.DOUBLE,
    str: Parameter.Type.STRING,
}
_ARRAY_KINDS = {
    str: Parameter.Type.STRING_ARRAY,
    float: Parameter.Type.DOUBLE_ARRAY,
    int: Parameter.Type.INTEGER_ARRAY,
}


def declare_setting(params: Parameters, s: Setting):
    """Declare the parameter of schema setting ``s`` (body_tracker.settings) and check its value.

    The descriptor carries the schema's description, choices and (where a ROS range can
    state it: closed and finite) range; the schema checks the value either way.
    """
    is_list = s.kind is list
    kind = _ARRAY_KINDS[s.item] if is_list else _KINDS[s.kind]
    default = list(s.default) if is_list else s.default
    rng = s.closed_finite_range()
    value = params.declare(
        s.name,
        default,
        s.description,
        low=rng[0] if rng else None,
        high=rng[1] if rng else None,
        choices=None if is_list else s.choices or None,
        kind=kind,
        constraints=f"in {s.range_text()}" if s.has_range else "",
    )
    return s.check(value, f"parameter '{s.name}'")


def _parameter_type(default) -> Parameter.Type:
    if isinstance(default, Parameter.Type):
        return default
    return Parameter.Type.from_parameter_value(default)


def calibration_from_node(params: Parameters, cameras_default=None) -> Calibration:
    """The calibration parameter file (formats.md §2) as loaded by ``--params-file``.

    Reads the same keys the offline tools read from the YAML file and checks them with
    the same code, so both report bad calibrations alike.
    """
    names = params.any_value("cameras", "camera names, in order; each has its own parameters")
    if names is None:
        names = cameras_default
    table = {"cameras": list(names) if isinstance(names, (list, tuple)) else names}
    frame = params.any_value("world_frame", "frame_id of every 3D output")
    if frame is not None:
        table["world_frame"] = frame
    if not isinstance(table["cameras"], list) or not table["cameras"]:
        raise InputError(
            "parameter 'cameras': give the camera names (load the calibration with "
            "--ros-args --params-file calibration.yaml)"
        )
    if not all(isinstance(n, str) for n in table["cameras"]):
        raise InputError("parameter 'cameras': must be a list of strings")
    check_camera_names(
        table["cameras"], "parameter 'cameras'"
    )  # before declaring '<camera>.*' twice
    for cam in table["cameras"]:
        entry = {}
        for key in ("model", "image_width", "image_height"):
            v = params.any_value(f"{cam}.{key}", f"camera {cam}: {key}")
            if v is not None:
                entry[key] = v
        if entry.get("model") == "tsai":
            entry["tsai"] = {}
            for key in TsaiCamera.PARAMS:
                v = params.any_value(f"{cam}.tsai.{key}", f"camera {cam}: Tsai {key}")
                if v is not None:
                    entry["tsai"][key] = v
        elif entry.get("model") == "opencv":
            entry["opencv"] = {}
            for key in ("k", "d", "rvec", "tvec"):
                v = params.any_value(f"{cam}.opencv.{key}", f"camera {cam}: OpenCV {key}")
                if v is not None:
                    entry["opencv"][key] = list(v)
        table[cam] = entry if entry else None
    return calibration_from_parameters(table, "parameters")


#: The longest topic name ROS 2 takes once expanded (rmw's 255 characters less 8 for DDS).
MAX_TOPIC_LENGTH = 247
TOPIC_RULE = (
    "ROS 2 topic names are '/'-separated tokens of letters, digits and '_', no token "
    f"starting with a digit, at most {MAX_TOPIC_LENGTH} characters once expanded"
)
_RESOLVE_ERROR = re.compile(r"failed to resolve name: (.*?)(?:, at /|$)")


def _shown(name: str) -> str:
    return name if len(name) <= 60 else f"{name[:40]}...{name[-12:]} ({len(name)} characters)"


def topic_name_error(node: Node, name: str) -> str | None:
    """Why ROS 2 would refuse topic ``name`` for ``node``, or None when it takes it.

    rclpy's own rules: :func:`rclpy.validate_topic_name.validate_topic_name` for the
    name as given, then the node's expansion and remapping
    (:meth:`rclpy.node.Node.resolve_topic_name`), which also bounds the length.
    """
    try:
        validate_topic_name(name)
    except InvalidTopicNameException as e:
        first = str(e).splitlines()[0].removeprefix("Invalid topic name: ")
        return first.rstrip(":")
    try:
        node.resolve_topic_name(name)
    except RuntimeError as e:  # rclpy's RCLError
        m = _RESOLVE_ERROR.search(str(e))
        why = m.group(1) if m else str(e).splitlines()[0]
        if "length" in why:
            full = expand_topic_name(name, node.get_name(), node.get_namespace())
            return f"{len(full)} characters once expanded, more than {MAX_TOPIC_LENGTH}"
        return why
    return None


def check_camera_topic_names(
    node: Node,
    cameras,
    prefix: str,
    prefix_parameter: str,
    leaves=("image_raw",),
    *,
    cameras_parameter: str = "cameras",
    absolute: bool = False,
) -> None:
    """Refuse, naming the parameter, topics ``<prefix>/<camera>/<leaf>`` ROS 2 would refuse.

    Checked before the node creates any of them, so that a bad ``prefix_parameter`` or
    camera name (``cameras_parameter``) is one line, not rclpy's exception.
    ``absolute`` as in :func:`body_tracker.topics.camera_topic`.
    """
    tokens = [t for t in prefix.strip("/").split("/") if t]
    if tokens:
        why = topic_name_error(node, "/".join(tokens))
        if why:
            raise InputError(
                f"parameter '{prefix_parameter}': {_shown(prefix)!r} is not a valid topic "
                f"namespace ({why}; {TOPIC_RULE})"
            )
    for cam in cameras:
        for leaf in leaves:
            topic = camera_topic(cam, leaf, prefix, absolute=absolute)
            why = topic_name_error(node, topic)
            if why:
                blame = prefix_parameter if tokens else cameras_parameter
                raise InputError(
                    f"parameter '{blame}': camera {_shown(cam)!r} gives topic {_shown(topic)!r}, "
                    f"which ROS 2 refuses ({why}; {TOPIC_RULE})"
                )


class OnceLog:
    """Logs a problem once per (topic, kind), counts every occurrence."""

    def __init__(self, node: Node):
        self.node = node
        self.counts: dict = {}
        self._lock = threading.Lock()

    def __call__(self, topic: str, kind: str, message: str) -> None:
        with self._lock:
            key = (topic, kind)
            first = key not in self.counts
            self.counts[key] = self.counts.get(key, 0) + 1
        if first:
            self.node.get_logger().warning(
                f"{topic}: {message} (skipped; further '{kind}' problems on this "
                "topic are counted in the diagnostics)"
            )

    def total(self) -> int:
        return sum(self.counts.values())


class RateLimitedLog:
    """A log for events that may repeat without end.

    For events that may repeat without end (time jumps of a looping replay): the
    first ``burst`` are logged, then at most one every ``period`` seconds, saying how
    many were not logged in between.  ``count`` counts them all (for diagnostics).
    """

    def __init__(self, node: Node, level: str = "info", burst: int = 3, period: float = 60.0):
        self.node = node
        self.level = level
        self.burst = burst
        self.period = period
        self.count = 0
        self._logged = 0
        self._quiet = 0
        self._last = -float("inf")
        self._lock = threading.Lock()

    def __call__(self, message: str) -> bool:
        """Log ``message`` unless rate-limited; True when it was logged."""
        now = time.monotonic()
        with self._lock:
            self.count += 1
            if self._logged >= self.burst and now - self._last < self.period:
                self._quiet += 1
                return False
            quiet, self._quiet = self._quiet, 0
            self._logged += 1
            self._last = now
        if quiet:
            message += f" ({quiet} more like this in the last {self.period:g} s not logged)"
        elif self._logged == self.burst:
            message += f" (from now on at most one such line every {self.period:g} s)"
        getattr(self.node.get_logger(), self.level)(message)
        return True


def _message_id(info) -> tuple:
    """What tells one message from another: its publisher and that publisher's sequence number."""
    gid = info.get("publisher_gid") if isinstance(info, dict) else None
    seq = info.get("publication_sequence_number") if isinstance(info, dict) else None
    if seq is None and isinstance(info, dict):
        seq = info.get("source_timestamp")
    return (tuple(gid["data"]) if isinstance(gid, dict) and "data" in gid else None, seq)


class SilentInputs:
    """Subscriptions with matched publishers that deliver nothing: told, and made again.

    A subscription can have matched publishers and still receive nothing: a publisher
    killed stays matched until its participant's lease runs out (about 20 s), and one
    restarted beside it can stay unheard, as when Fast DDS removed this process's
    shared-memory input port while it listened (taking it for a dead process's):
    writers then fill a new port nobody reads.  ``check`` (on a timer) finds the topics
    whose subscription has a matched publisher but has heard nothing for
    ``silent_after`` seconds (since the last message, the subscription or a publisher
    joining), warns once per silence in one line naming them, and makes their
    subscriptions again, then again after twice as long each time (at most
    ``MAX_WAIT`` s) while the silence lasts.  Each check also looks for such a removed
    port and releases its lock (:func:`body_tracker.rosenv.release_orphaned_ports`,
    told in its own line), then makes every subscription again at once, which opens
    the port afresh.  The subscription replaced stays until its successor is matched, so
    that nothing an idle but healthy publisher sends meanwhile is lost (it goes
    ``GRACE`` seconds after that: the publishers match the new one a little later than
    it matches them); a message both deliver is passed on once (told apart by
    publisher and sequence number).  The first message after a silence is told at
    INFO, with how long it lasted.

    ``create(i, callback)`` makes topic i's subscription with ``callback(msg, info)``
    (or returns None: not subscribed for now); ``on_message(i, msg)`` gets each message.
    """

    MAX_WAIT = 60.0
    GRACE = 1.0  # seconds a replaced subscription stays once its successor is matched
    KEEP_IDS = 64  # message ids remembered per topic, to drop the copy a second subscription gets

    def __init__(self, node: Node, topics, create, on_message, silent_after: float, what="images"):
        self.node = node
        self.topics = list(topics)
        self._create = create
        self._on_message = on_message
        self.silent_after = float(silent_after)
        self.what = what
        self.period = max(0.05, min(0.5, self.silent_after / 4))
        n = len(self.topics)
        now = time.monotonic()
        self.subs: list = [None] * n
        self._old: list = [None] * n  # a replaced subscription, kept until its successor matches
        self._old_since = [now] * n
        self._heard: list[float | None] = [None] * n
        self._ref = [now] * n  # silence counts from here (subscribed, a publisher joined)
        self._count = [0] * n  # matched publishers at the last check
        self._wait = [self.silent_after] * n
        self._silent: list[float | None] = [None] * n  # when the current silence began
        self._tries = [0] * n
        self._recovered: list = []  # (topic index, seconds, re-subscriptions), told by check
        self._ids: list[collections.deque] = [collections.deque() for _ in range(n)]
        self._id_sets: list[set] = [set() for _ in range(n)]
        self._tick: float | None = None
        self.resubscriptions = 0
        self._lock = threading.Lock()  # the state _deliver shares
        self._edit = threading.Lock()  # making and dropping subscriptions (check's own thread)

    def subscribe(self, i: int) -> None:
        """Make topic i's subscription now (at start, or for other QoS), dropping the old ones."""
        with self._edit:
            for old in (self._old[i], self.subs[i]):
                if old is not None:
                    self.node.destroy_subscription(old)
            self._old[i] = None
            self.subs[i] = self._create(i, self._callback(i))
            with self._lock:
                self._ref[i] = time.monotonic()

    def silent(self) -> list[str]:
        """The topics silent now (matched publishers, nothing for ``silent_after``)."""
        with self._lock:
            return [t for t, s in zip(self.topics, self._silent) if s is not None]

    def _callback(self, i: int):
        return lambda msg, info: self._deliver(i, msg, info)

    def _deliver(self, i: int, msg, info) -> None:
        key = _message_id(info)
        with self._lock:
            if key[1] is not None:
                if key in self._id_sets[i]:
                    return  # the copy the other subscription of this topic delivered
                self._ids[i].append(key)
                self._id_sets[i].add(key)
                if len(self._ids[i]) > self.KEEP_IDS:
                    self._id_sets[i].discard(self._ids[i].popleft())
            now = time.monotonic()
            self._heard[i] = now
            began = self._silent[i]
            if began is not None:
                self._recovered.append((i, now - began, self._tries[i]))
                self._silent[i] = None
                self._tries[i] = 0
                self._wait[i] = self.silent_after
        self._on_message(i, msg)

    def check(self) -> None:
        """Find the silent topics; warn, subscribe again, tell recoveries (a timer's callback).

        On a multi-threaded executor, best on a timer of its own callback group, so that it
        runs beside a callback of the node's that takes long.
        """
        with self._edit:
            self._check()

    def _check(self) -> None:
        now = time.monotonic()
        # the executor was held up: what was sent meanwhile may still wait in the reader
        late = self._tick is not None and now - self._tick > max(2 * self.period, 1.0)
        self._tick = now
        newly, again = [], []
        # this node's shared-memory input port removed under it: nothing can arrive until it is
        # opened afresh, which its lock prevents; released, every subscription is made again now
        released = release_orphaned_ports()
        if released:
            for i, sub in enumerate(self.subs):
                if sub is not None:
                    with self._lock:
                        self._ref[i] = now
                    self._resubscribe(i, now)
        for i, sub in enumerate(self.subs):
            old = self._old[i]
            if old is not None:
                # the successor matched as many publishers: they match it a little later (what
                # they send before is lost to it), so the old one goes after GRACE seconds
                if sub is None or old.get_publisher_count() == 0:
                    self._retire(i)
                elif sub.get_publisher_count() < max(1, old.get_publisher_count()):
                    self._old_since[i] = now
                elif now - self._old_since[i] >= self.GRACE:
                    self._retire(i)
            if sub is None:
                continue
            n = sub.get_publisher_count()
            with self._lock:
                if late:
                    self._ref[i] = now
                if n > self._count[i]:  # a publisher joined: it gets silent_after of its own
                    self._ref[i] = now
                    self._wait[i] = self.silent_after
                self._count[i] = n
                if n == 0:
                    continue
                heard = self._heard[i]
                last = self._ref[i] if heard is None else max(self._ref[i], heard)
                if now - last < self._wait[i]:
                    continue
                if self._silent[i] is None:
                    self._silent[i] = last
                    newly.append((i, now - last, heard is None))
                else:
                    again.append(i)
                self._tries[i] += 1
                self._ref[i] = now
                self._wait[i] = min(2 * self._wait[i], self.MAX_WAIT)
            self._resubscribe(i, now)
        with self._lock:
            recovered, self._recovered = self._recovered, []
        log = self.node.get_logger()
        if released:
            log.warning(
                f"shared-memory input port{'s' if len(released) > 1 else ''} "
                f"{', '.join(map(str, released))} of this node removed while it listened "
                "(Fast DDS took it for a dead process's): nothing sent to it arrived, and Fast "
                "DDS could not open it again ('open_and_lock_file failed') while the old "
                "listener held its lock; lock released, subscribing again to open it afresh"
            )
        if newly:
            longest = max(s for _, s, _ in newly)
            since = " since subscribing" if all(never for *_, never in newly) else ""
            log.warning(
                f"{', '.join(self.topics[i] for i, _, _ in newly)}: publishers matched but no "
                f"{self.what} for {longest:.1f} s{since} (silent_after {self.silent_after:g} s): "
                "the publisher stopped, was killed (it stays matched until its lease runs "
                "out) or its connection broke when it restarted; subscribing again, and again "
                "while it lasts"
            )
        for i in again:
            log.debug(f"{self.topics[i]}: still silent; subscribing again ({self._tries[i]})")
        if recovered:
            longest = max(s for _, s, _ in recovered)
            tries = max(k for *_, k in recovered)
            log.info(
                f"{', '.join(self.topics[i] for i, _, _ in recovered)}: {self.what} arrive "
                f"again after {longest:.1f} s of silence (subscribed again "
                f"{tries} time{'s' if tries != 1 else ''})"
            )

    def _resubscribe(self, i: int, now: float) -> None:
        """Make topic i's subscription again, keeping the old one until the new one matches."""
        fresh = self._create(i, self._callback(i))
        self._retire(i)
        self._old[i], self._old_since[i] = self.subs[i], now
        self.subs[i] = fresh
        self.resubscriptions += 1

    def _retire(self, i: int) -> None:
        if self._old[i] is not None:
            self.node.destroy_subscription(self._old[i])
            self._old[i] = None


def diagnostic(node: Node, name: str, level: int, message: str, values: dict) -> DiagnosticArray:
    arr = DiagnosticArray()
    arr.header.stamp = node.get_clock().now().to_msg()
    st = DiagnosticStatus(
        level=bytes([level]),
        name=f"{node.get_name()}: {name}",
        message=message,
        hardware_id=node.get_fully_qualified_name(),
    )
    st.values = [KeyValue(key=str(k), value=str(v)) for k, v in values.items()]
    arr.status = [st]
    return arr


OK, WARN, ERROR = DiagnosticStatus.OK[0], DiagnosticStatus.WARN[0], DiagnosticStatus.ERROR[0]


def run(factory, args=None, threads: int = 2) -> int:
    """Start a node, spin it until Ctrl-C, SIGTERM or its own end, clean up; exit status.

    An InputError while the node starts (a bad parameter, a missing bag) and arguments
    rcl cannot parse (a broken params file) are one line on stderr and status 2.  Before
    rclpy starts, the shared-memory segments of Fast DDS processes that died are removed
    (:func:`body_tracker.rosenv.remove_stale_segments`).

    A stop signal only sets a flag that the spin loop reads (within 0.1 s).  It never
    raises: an exception thrown into the main thread at an arbitrary point could leave
    a node half built, its threads running and never joined (a daemon thread still
    inside rclpy or OpenCV when the interpreter exits aborts the process), or surface
    inside rclpy's own calls.  A signal while the node is built waits until it is whole,
    then the node is closed like any other.  Shutdown order: the node's ``close()``
    stops and joins its threads, then the executor, the node and the context are
    destroyed (rclpy's own handler would invalidate the context while those threads
    still publish).  A node ends itself by setting ``done`` (``exit_at_end``,
    ``exit_after``).  A second stop signal ends the process at once (status 130).
    """
    # a node killed (SIGKILL) leaves its shared-memory segments behind: the dead ones go first
    stale = [n for n in remove_stale_segments() if not n.endswith("_el")]
    try:
        _init(args)
    except InputError as e:
        print(f"{_name(factory)}: error: {e}", file=sys.stderr)
        return 2
    _STOP.clear()
    previous = (
        {sig: signal.signal(sig, _interrupt) for sig in (signal.SIGINT, signal.SIGTERM)}
        if threading.current_thread() is threading.main_thread()
        else None
    )
    node = None
    executor = None
    code = 0
    try:
        node = factory()
        if stale:
            node.get_logger().info(
                f"removed {len(stale)} shared-memory segment{'s' if len(stale) != 1 else ''} "
                "of ended processes (Fast DDS leaves them behind a process killed)"
            )
        executor = (
            MultiThreadedExecutor(num_threads=threads) if threads > 1 else SingleThreadedExecutor()
        )
        executor.add_node(node)
        while not _STOP.is_set() and rclpy.ok() and not getattr(node, "done", False):
            try:
                executor.spin_once(timeout_sec=0.1)
            except InvalidHandle:
                # a callback on another thread destroyed an entity (a subscription made again,
                # SilentInputs) while this one gathered the work: gather it again without it
                continue
        code = getattr(node, "exit_code", 0)
    except InputError as e:
        print(f"{_name(factory)}: error: {e}", file=sys.stderr)
        code = 2
    except ExternalShutdownException:
        pass
    finally:
        if node is not None:
            close = getattr(node, "close", None)
            if close is not None:
                close()
        if executor is not None:
            executor.shutdown(timeout_sec=5.0)
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
        if previous is not None:
            for sig, handler in previous.items():
                signal.signal(sig, handler)
    return code


_STOP = threading.Event()  # a stop signal arrived (see run)


def _interrupt(signum, frame):
    if _STOP.is_set():  # the second one: the user wants out now
        os.write(2, b"stopped at once (a second stop signal)\n")
        os._exit(130)
    _STOP.set()


_RCL_PARAMS = re.compile(
    r"Couldn't parse params file: '--params-file (.*?)'\. Error: (.*?)(?:, at /|$)"
)


def _init(args) -> None:
    """Initialise rclpy for a node.

    rclpy.init without rclpy's signal handlers; what rcl says about arguments it
    cannot parse (rcl also logs it to stderr: that is held back) becomes an InputError.
    """
    with tempfile.TemporaryFile() as held:
        sys.stderr.flush()
        saved = os.dup(2)
        os.dup2(held.fileno(), 2)
        failure = None
        try:
            rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
        except Exception as e:  # RCLError: bad --ros-args
            failure = e
        finally:
            os.dup2(saved, 2)
            os.close(saved)
        if failure is None:
            held.seek(0)
            data = held.read()
            if data:  # not ours to swallow
                os.write(2, data)
            return
    text = str(failure)
    m = _RCL_PARAMS.search(text)
    if m:
        raise InputError(f"params file {m.group(1)}: cannot be parsed ({m.group(2)})")
    raise InputError(
        f"bad --ros-args ({text.splitlines()[0] if text else type(failure).__name__})"
    )


def _name(factory) -> str:
    return getattr(factory, "node_name", getattr(factory, "__name__", "node"))
