# SPDX-License-Identifier: BSD-3-Clause
"""The tracker node: one particle-filter step per synchronized image set.

Subscribes ``<input_prefix>/<camera>/image_raw`` for every calibrated camera (the
synchronizer's output: one common stamp per set, so sets are joined exactly) and
publishes, stamped with the set's stamp, in the calibration's world frame:

- ``body_pose`` (geometry_msgs/PoseStamped): the root (pelvis) pose, i.e. the pose of
  ``body_frame`` (the URDF's base link); also on ``/tf`` when tf2_msgs is installed,
  with each camera's ``<camera>_optical_frame`` on ``/tf_static``;
- ``joint_states`` (sensor_msgs/JointState): the joint angles in radians, named as the
  URDF's joints (``joint_state_layout: full``: every degree of freedom, root position
  and Euler angles first, as before);
- ``robot_description`` (std_msgs/String, latched): the URDF of the tracked body;
- ``top_particles`` (geometry_msgs/PoseArray): root poses of the top-K particles,
  heaviest first;
- ``body_joints`` (geometry_msgs/PoseArray): the joints of the joint-positions CSV the
  model has, in formats.md §3's order (lower_body: pelvis, thorax, head, hips, knees,
  ankles; walking and full: all 15; joints the model lacks are left out, not NaN);
- ``body_markers`` (visualization_msgs/MarkerArray): the estimated body as cylinders;
- ``overlay/<camera>/image_raw`` (optional): the estimate drawn on each image, in the
  camera's optical frame ``<camera>_optical_frame``;
- ``/diagnostics``: ESS, step time, sets processed, skipped and rejected.

A set that arrives while a step runs waits; only the newest waiting set is kept
(``process_every_set: false``, for live cameras) and the skipped ones are counted, or
every set is queued (``true``, for replaying a recording at any rate) up to
``max_queued_sets``.  Images of sets not yet complete are kept for at most
``max_waiting_sets`` stamps: sets that never complete (the synchronizer publishes
other cameras than the calibration names) cost bounded memory, and the first drop is
warned about with the topics that never deliver; /diagnostics counts every drop.

Time going back (a looping replay, a restarted bag, camera or synchronizer; far-future
stamps followed by normal ones): ``time_jump_images`` images in a row older than their
topic's last (each newer than the one before) restart tracking; ``on_time_jump``
chooses between re-initialising from the initial pose and keeping the last estimate.
Each restart is logged, the first three and then at most one a minute.

Image topics whose publishers are matched but that deliver nothing for ``silent_after``
seconds (a synchronizer killed, or restarted and not heard:
:class:`body_tracker.nodes.common.SilentInputs`) are warned about in one line naming
them and subscribed again, then again at growing intervals while the silence lasts;
the images arriving again are told at INFO, and /diagnostics counts the
re-subscriptions.
"""

from __future__ import annotations

import collections
from dataclasses import replace
import queue
import threading
import time
from types import SimpleNamespace
from typing import Any

import cv2
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import Pose, PoseArray, PoseStamped, TransformStamped
import numpy as np
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import CameraInfo, Image, JointState
from std_msgs.msg import String
from visualization_msgs.msg import Marker, MarkerArray

try:  # TF only where tf2_msgs is installed (a ROS install; not among PyPI's ros-* wheels here)
    from tf2_msgs.msg import TFMessage
except ImportError:
    TFMessage = None

from ..background import METHODS, backgrounds_from_sets, estimate_method
from ..bag import optical_frame, stamp_to_ns
from ..body import JOINT_NAMES, build_model
from ..calibration import check_pose_in_views, scene_warnings
from ..errors import InputError
from ..fitting import fit_body
from ..imagemsg import ImageError, bgr_to_image_fields, image_to_bgr
from ..initialisation import (
    AUTO,
    LONG_TRAVEL_FRAMES,
    TRAVEL_FRAMES,
    auto_initialise,
    has_travelled,
    held_ghost,
)
from ..joints import JointsAppender, check_pose, read_joints
from ..measurements import NEEDS_BACKGROUND
from ..mobo import read_image
from ..overlay import draw_pose
from ..paths import check_output_dir, check_output_file
from ..settings import SETTINGS, TRACKER_SETTINGS, default_measurements, node_threads
from ..timesync import TimeJumpWatch, next_live
from ..topics import OVERLAY, camera_topic
from ..tracker import Tracker, config_from
from ..urdf import angle_dofs, model_urdf
from .common import (
    OK,
    WARN,
    OnceLog,
    Parameters,
    RateLimitedLog,
    SilentInputs,
    calibration_from_node,
    check_camera_topic_names,
    declare_setting,
    diagnostic,
    reliable_qos,
    run,
    sensor_qos,
)


def _quaternion(r: np.ndarray) -> tuple[float, float, float, float]:
    """(x, y, z, w) of a rotation matrix."""
    q = np.empty(4)
    tr = np.trace(r)
    if tr > 0:
        s = 2.0 * np.sqrt(tr + 1.0)
        q[:] = [
            (r[2, 1] - r[1, 2]) / s,
            (r[0, 2] - r[2, 0]) / s,
            (r[1, 0] - r[0, 1]) / s,
            0.25 * s,
        ]
    else:
        i = int(np.argmax(np.diag(r)))
        j, k = (i + 1) % 3, (i + 2) % 3
        s = 2.0 * np.sqrt(1.0 + r[i, i] - r[j, j] - r[k, k])
        q[i] = 0.25 * s
        q[j] = (r[j, i] + r[i, j]) / s
        q[k] = (r[k, i] + r[i, k]) / s
        q[3] = (r[k, j] - r[j, k]) / s
    x, y, z, w = (float(v) for v in q)
    return x, y, z, w


def camera_pose(cam) -> tuple[np.ndarray, tuple]:
    """The camera's optical frame in the world: (position, quaternion x, y, z, w).

    The calibration maps world -> camera (p_cam = R p_world + t, REP-103's optical
    frame: z forward, x right, y down); the frame's pose is the inverse: at the centre,
    rotated by R^T.
    """
    return np.asarray(cam.center, dtype=float), _quaternion(np.asarray(cam.rotation).T)


def _transform(parent: str, child: str, position, quaternion, stamp) -> TransformStamped:
    t = TransformStamped()
    t.header.stamp = stamp
    t.header.frame_id = parent
    t.child_frame_id = child
    t.transform.translation.x, t.transform.translation.y, t.transform.translation.z = (
        float(v) for v in position
    )
    r = t.transform.rotation
    r.x, r.y, r.z, r.w = (float(v) for v in quaternion)
    return t


def _pose(position, rotation=None) -> Pose:
    p = Pose()
    p.position.x, p.position.y, p.position.z = (float(v) for v in position)
    if rotation is not None:
        p.orientation.x, p.orientation.y, p.orientation.z, p.orientation.w = _quaternion(rotation)
    return p


class TrackerNode(Node):
    node_name = "tracker"

    def __init__(self):
        super().__init__(self.node_name)
        self.exit_code = 0
        self.done = False
        p = Parameters(self)
        self.calibration = calibration_from_node(p)
        # every setting of the schema (body_tracker.settings), declared and checked in one place
        v = {s.name: declare_setting(p, s) for s in SETTINGS}
        model, backgrounds = v["model"], list(v["backgrounds"])
        bg_sets = 0 if backgrounds else v["background_sets"]  # images given: nothing to estimate
        if bg_sets == 1:
            raise InputError(
                "parameter 'background_sets': 0 (off) or at least 2 (the still-pixel mode "
                "compares consecutive sets)"
            )
        measurements = v["measurements"]
        self._measurement_note = ""
        if not measurements:
            measurements = default_measurements(model)
            if not backgrounds and not bg_sets:
                # The default set must run as configured out of the box: no background image
                # and none to estimate (background_sets 0), no background measurement.
                dropped = [m for m in measurements if m in NEEDS_BACKGROUND]
                measurements = tuple(m for m in measurements if m not in NEEDS_BACKGROUND)
                self._measurement_note = (
                    f" ({', '.join(dropped)} left out: no 'backgrounds' given)" if dropped else ""
                )
        config = config_from(
            {**{s.name: v[s.name] for s in TRACKER_SETTINGS}, "measurements": measurements}
        )
        if config.threads == 0:  # automatic: leave a core to the nodes beside this one
            config.threads = node_threads()
        self.world_frame = self.calibration.world_frame
        cams = self.calibration.select(list(self.calibration.cameras))
        init_file, init_frame = v["initial_pose"], v["initial_frame"]
        self.auto = init_file == AUTO
        if self.auto:
            if not backgrounds and not bg_sets:
                raise InputError(
                    "parameter 'initial_pose': auto finds the person in the foreground and "
                    "needs 'backgrounds' (one image per camera) or 'background_sets'"
                )
            joints0, where = None, "the auto initialisation"
            for line in scene_warnings(cams):  # no pose known: the origin region must be seen
                self.get_logger().warning(f"calibration: {line}")
        else:
            joints0, where = self._initial_joints(init_file, init_frame, v["initial_joints"])
            check_pose_in_views(cams, joints0, where)
        needs_bg = self.auto or any(m in NEEDS_BACKGROUND for m in config.measurements)
        # sets still to hold before the backgrounds are estimated from them (background_sets)
        self._bg_wanted = bg_sets if needs_bg else 0
        self._bg_held: list = []
        bg_images = self._backgrounds(backgrounds, cams) if needs_bg and not bg_sets else None
        self._config, self._cams, self._bg_images = config, cams, bg_images
        self._estimated = [False] * len(cams)  # per camera: background estimated from the sets
        self._joints0 = joints0
        self._ground_height = None  # the ground prior's: the initial pose's, or auto's hull
        self._auto_sets: list = []  # the first sets, held while the auto initialisation waits

        def new_tracker():
            if self._joints0 is None:
                raise RuntimeError("no tracker before the initial pose is known")
            try:
                return Tracker(
                    self._config,
                    cams,
                    self._joints0,
                    self._bg_images,
                    init_source=where,
                    estimated=self._estimated,
                    ground_height=self._ground_height,
                )
            except ValueError as e:  # the body fit on a pose it cannot use
                raise InputError(f"{where}: cannot fit the body model to it ({e})") from None

        self._new_tracker = new_tracker
        # with initial_pose auto, or backgrounds to estimate, the tracker starts once the
        # first sets have come; a given pose the body cannot fit is refused now all the same
        if joints0 is not None and self._bg_wanted:
            try:
                fit_body(config.model, joints0, where=where, limits=config.joint_limits)
            except ValueError as e:
                raise InputError(f"{where}: cannot fit the body model to it ({e})") from None
        self.tracker = new_tracker() if joints0 is not None and not self._bg_wanted else None
        self.on_time_jump = v["on_time_jump"]
        jump_images = v["time_jump_images"]
        self.max_waiting = v["max_waiting_sets"]
        self.max_queued = v["max_queued_sets"]
        self.process_every_set = v["process_every_set"]
        self.publish_overlays = v["publish_overlays"]
        self.overlay_particles = v["overlay_particles"]
        self.output_csv = v["output_csv"]
        self.overlay_dir = v["overlay_dir"]
        if self.output_csv:
            check_output_file(
                self.output_csv,
                "parameter 'output_csv':",
                {
                    "parameter 'initial_pose'": None if self.auto else (init_file or None),
                    **{f"background {k}": b for k, b in enumerate(backgrounds)},
                },
                create_parents=False,
            )
        if self.overlay_dir:
            check_output_dir(self.overlay_dir, "parameter 'overlay_dir':", create=False)
        self.fps = v["fps"]
        self.initial_frame = init_frame
        self.exit_after = v["exit_after"]
        prefix = v["input_prefix"]

        self.cameras = [c.name for c in cams]
        self.topics = [camera_topic(c, "image_raw", prefix) for c in self.cameras]
        # before any topic is made: a bad name is one line, not rclpy's exception
        check_camera_topic_names(self, self.cameras, prefix, "input_prefix")
        check_camera_topic_names(self, self.cameras, "", "cameras", ("camera_info",))
        check_camera_topic_names(self, self.cameras, OVERLAY, "cameras")
        self.problems = OnceLog(self)
        self.joint_state_layout = v["joint_state_layout"]
        self.body_frame = v["body_frame"]
        model = (
            self.tracker.model
            if self.tracker is not None
            else build_model(config.model, limits=config.joint_limits, spine=config.spine)
        )
        self._js_index = (
            list(range(model.dim)) if self.joint_state_layout == "full" else angle_dofs(model)
        )
        self._known = [i for i, known in enumerate(model.known_joints()) if known]
        self.robot_description = model_urdf(model, base_link=self.body_frame)
        qos = reliable_qos(10)
        latched = QoSProfile(
            history=HistoryPolicy.KEEP_LAST,
            depth=1,
            reliability=ReliabilityPolicy.RELIABLE,
            durability=DurabilityPolicy.TRANSIENT_LOCAL,
        )
        self.pub_description = self.create_publisher(String, "robot_description", latched)
        self.pub_description.publish(String(data=self.robot_description))
        self.pub_pose = self.create_publisher(PoseStamped, "body_pose", qos)
        self.pub_tf = (
            self.create_publisher(TFMessage, "/tf", reliable_qos(100)) if TFMessage else None
        )
        if TFMessage is not None:
            self.pub_tf_static = self.create_publisher(
                TFMessage,
                "/tf_static",
                QoSProfile(
                    history=HistoryPolicy.KEEP_LAST,
                    depth=1,
                    reliability=ReliabilityPolicy.RELIABLE,
                    durability=DurabilityPolicy.TRANSIENT_LOCAL,
                ),
            )
            self.pub_tf_static.publish(
                TFMessage(
                    transforms=[
                        _transform(
                            self.world_frame,
                            optical_frame(c.name),
                            *camera_pose(c),
                            self.get_clock().now().to_msg(),
                        )
                        for c in cams
                    ]
                )
            )
        self.pub_joints = self.create_publisher(JointState, "joint_states", qos)
        self.pub_particles = self.create_publisher(PoseArray, "top_particles", qos)
        self.pub_body = self.create_publisher(PoseArray, "body_joints", qos)
        self.pub_markers = self.create_publisher(MarkerArray, "body_markers", qos)
        self.pub_diag = self.create_publisher(DiagnosticArray, "/diagnostics", qos)
        self.pub_overlays = (
            [
                self.create_publisher(Image, camera_topic(c, "image_raw", OVERLAY), qos)
                for c in self.cameras
            ]
            if self.publish_overlays
            else []
        )
        # replaying at any rate must not drop sets: the reader keeps up to max_queued_sets
        depth = min(self.max_queued, 1000) if self.process_every_set else 10
        # matched but silent image topics (a restarted synchronizer unheard): told, made again
        self.silence = SilentInputs(
            self,
            self.topics,
            lambda i, callback: self.create_subscription(
                Image, self.topics[i], callback, reliable_qos(depth)
            ),
            self._on_image,
            v["silent_after"],
        )
        for i in range(len(self.topics)):
            self.silence.subscribe(i)
            self.create_subscription(
                CameraInfo,
                camera_topic(self.cameras[i], "camera_info"),
                lambda m, i=i: self._on_camera_info(i, m),
                sensor_qos(5),
            )

        self._lock = threading.Condition()
        self._partial: dict = {}  # stamp -> {camera index: Image}, at most max_waiting_sets stamps
        self._ready: collections.deque = collections.deque()  # (epoch, stamp, images)
        self._last_joined = -1
        self.watch = TimeJumpWatch(
            len(self.topics), confirm=jump_images, hold=max(jump_images, self.max_waiting)
        )
        self.jump_log = RateLimitedLog(self, "info")
        self._epoch = (
            0  # time jumps seen by the reader; the worker re-initialises when it sees a newer one
        )
        self._worker_epoch = 0
        self._received = [0] * len(self.topics)
        self._incomplete_cause = ""
        self.stats = {
            "sets": 0,
            "skipped": 0,
            "incomplete": 0,
            "rejected": 0,
            "late": 0,
            "resets": 0,
            "waiting_dropped": 0,
            "queue_dropped": 0,
        }
        self._last_estimate = None
        self._running = True
        self._csv = JointsAppender(self.output_csv) if self.output_csv else None
        self._t0_stamp = None
        self._worker = threading.Thread(target=self._work, name="tracker-steps", daemon=True)
        self._worker.start()
        self._overlay_files: queue.Queue = queue.Queue(
            maxsize=8
        )  # bounded: the steps wait if writing lags
        self._writer = threading.Thread(
            target=self._write_overlays, name="tracker-overlays", daemon=True
        )
        self._writer.start()
        self.create_timer(1.0, self._publish_diagnostics)
        # its own group: the check runs beside a callback of the others that takes long
        own = MutuallyExclusiveCallbackGroup()
        self.create_timer(self.silence.period, self.silence.check, callback_group=own)
        progress = v["progress_period"]
        if progress > 0:
            self.create_timer(progress, self._log_progress)
        self.get_logger().info(
            f"tracking {model.name} ({model.dim} DOF) "
            f"with {config.effective_particles} particles, "
            f"measurements {', '.join(config.measurements)}{self._measurement_note}, "
            f"cameras {', '.join(self.cameras)}; "
            f"listening on {', '.join(self.topics)}"
            + (
                ""
                if TFMessage is not None
                else "; no TF (tf2_msgs not installed): the root pose is on body_pose"
            )
        )

    # -- start-up helpers ---------------------------------------------------------
    @staticmethod
    def _initial_joints(path: str, frame: int, values):
        if path:
            track = read_joints(path)
            try:
                row = track.row(frame)
            except KeyError:
                raise InputError(
                    f"parameter 'initial_frame': {path} has no row for frame {frame}"
                ) from None
            where = f"parameter 'initial_pose' ({path} frame {frame})"
            return check_pose(row, where), where
        if values:
            if len(values) != 3 * len(JOINT_NAMES):
                raise InputError(
                    f"parameter 'initial_joints': needs {3 * len(JOINT_NAMES)} values "
                    f"(15 joints x, y, z; NaN for unknown), not {len(values)}"
                )
            return check_pose(
                np.asarray(values, float).reshape(-1, 3), "parameter 'initial_joints'"
            ), "parameter 'initial_joints'"
        raise InputError("parameter 'initial_pose' (a joints CSV) or 'initial_joints' is required")

    @staticmethod
    def _backgrounds(paths, cams):
        if len(paths) != len(cams):
            raise InputError(
                f"parameter 'backgrounds': the background measurement needs one image per camera "
                f"({len(cams)}), got {len(paths)}"
            )
        return [read_image(p) for p in paths]

    # -- input --------------------------------------------------------------------
    def _on_camera_info(self, i: int, msg: CameraInfo) -> None:
        cam = self._cams[i]
        if (msg.width, msg.height) != (cam.width, cam.height):
            self.problems(
                camera_topic(self.cameras[i], "camera_info"),
                "size",
                f"CameraInfo is {msg.width}x{msg.height}, "
                f"the calibration says {cam.width}x{cam.height}",
            )

    def _on_image(self, i: int, msg: Image) -> None:
        stamp = stamp_to_ns(msg.header.stamp)
        with self._lock:
            self._received[i] += 1
            verdict = self.watch.offer(i, stamp, msg)
            self.stats["late"] += verdict.discarded
            if verdict.kind == "held":
                self.problems(
                    self.topics[i],
                    "order",
                    "image older than the last one on this topic (held back: "
                    "if more such images follow, the source restarted and so does tracking)",
                )
                return
            if verdict.kind == "jump":
                self._time_jump(i, verdict.back_ns)
            for k, t, m in verdict.released:
                self._join(k, t, m)

    def _time_jump(self, i: int, back_ns: int) -> None:
        """Time went back on topic i: forget waiting images, restart (in the worker, in order)."""
        self.stats["incomplete"] += len(self._partial)
        self._partial.clear()
        self._last_joined = -1
        self._epoch += 1
        self.stats["resets"] += 1
        what = (
            "re-initialising from the initial pose"
            if self.on_time_jump == "initial_pose"
            else "keeping the last estimate"
        )
        self.jump_log(
            f"{self.topics[i]}: time went back by {back_ns / 1e9:.3f} s (a looping or restarted "
            f"source); {what} (reset {self.stats['resets']})"
        )

    def _join(self, i: int, stamp: int, msg: Image) -> None:
        if stamp <= self._last_joined:
            self.stats["late"] += 1
            self.problems(
                self.topics[i], "late", "image older than the last set joined (its set is gone)"
            )
            return
        entry = self._partial.setdefault(stamp, {})
        entry[i] = msg
        if len(entry) < len(self.topics):
            if len(self._partial) > self.max_waiting:
                self._drop_oldest_waiting()
            return
        del self._partial[stamp]
        stale = [s for s in self._partial if s < stamp]
        for s in stale:
            del self._partial[s]
        self.stats["incomplete"] += len(stale)
        self._last_joined = stamp
        if not self.process_every_set and self._ready:
            self.stats["skipped"] += len(self._ready)
            self._ready.clear()
        if len(self._ready) >= self.max_queued:
            self._ready.popleft()
            self.stats["queue_dropped"] += 1
            if self.stats["queue_dropped"] == 1:
                self.get_logger().warning(
                    f"{self.max_queued} complete sets wait for a step (max_queued_sets): "
                    "the tracker falls behind its input, dropping the oldest "
                    "(lower the replay rate or the particles, or set process_every_set false); "
                    "further drops are counted in /diagnostics (queue_dropped)"
                )
        self._ready.append((self._epoch, stamp, [entry[k] for k in range(len(self.topics))]))
        self._lock.notify()

    def _drop_oldest_waiting(self) -> None:
        oldest = min(self._partial)
        have = self._partial.pop(oldest)
        self.stats["waiting_dropped"] += 1
        missing = [t for k, t in enumerate(self.topics) if k not in have]
        silent = [t for k, t in enumerate(self.topics) if not self._received[k]]
        if silent:
            cause = (
                f"nothing ever arrived on {', '.join(silent)}: "
                "the synchronizer's cameras probably differ "
                f"from the calibration's ({', '.join(self.cameras)}), "
                "or its output_prefix from input_prefix"
            )
        else:
            cause = (
                f"sets miss {', '.join(missing)}: its images came late or not at all "
                "(one set's images "
                "must carry one common stamp: feed the tracker from the synchronizer)"
            )
        self._incomplete_cause = cause
        if self.stats["waiting_dropped"] == 1:
            self.get_logger().warning(
                f"{self.max_waiting} incomplete sets waiting (max_waiting_sets), "
                f"dropping the oldest: {cause}; "
                "further drops are counted in /diagnostics (waiting_dropped)"
            )

    # -- the work -------------------------------------------------------------------
    def _work(self) -> None:
        while True:
            with self._lock:
                while self._running and not self._ready:
                    self._lock.wait(0.5)
                if not self._running:
                    return
                epoch, stamp, msgs = self._ready.popleft()
            try:
                if epoch != self._worker_epoch:
                    self._worker_epoch = epoch
                    self._t0_stamp = None
                    self._bg_held = []  # the backgrounds are estimated from one run of sets
                    if (
                        self.on_time_jump == "initial_pose"
                        and self._joints0 is not None
                        and not self._bg_wanted
                    ):
                        self.tracker = self._new_tracker()
                self._process(stamp, msgs)
            except Exception as e:  # a bug must not silently stop tracking: report it, go on
                self.stats["rejected"] += 1
                self.get_logger().error(
                    f"set at {stamp / 1e9:.6f} s: step failed: {type(e).__name__}: {e}"
                )

    def _process(self, stamp: int, msgs) -> None:
        images = []
        for topic, msg in zip(self.topics, msgs):
            try:
                images.append(image_to_bgr(msg))
            except ImageError as e:
                self.stats["rejected"] += 1
                self.problems(topic, e.kind, str(e))
                return
        if self._bg_wanted:
            self._hold_for_backgrounds(stamp, msgs, images)
            return
        self._after_backgrounds(stamp, msgs, images)

    def _after_backgrounds(self, stamp: int, msgs, images) -> None:
        if self.tracker is None:
            self._auto_initialise(stamp, msgs, images)
            return
        self._track(stamp, msgs, images)

    def _hold_for_backgrounds(self, stamp: int, msgs, images) -> None:
        """Hold the first ``background_sets`` sets; with them, estimate each camera's background.

        As ``body-tracker track`` estimates a missing background (offline.py), from the held
        sets instead of the whole sequence: the still-pixel mode for ``initial_pose: auto``,
        the temporal median where the pose is given, and ``ghost: auto`` decided by whether
        the person stays in place over them.  Then every held set is tracked (or searched
        by the auto initialisation) in order, and the node goes on live.
        """
        for topic, cam, img in zip(self.topics, self._cams, images):
            if img.shape[:2] != (cam.height, cam.width):
                self.stats["rejected"] += 1
                self.problems(
                    topic,
                    "size",
                    f"image is {img.shape[1]}x{img.shape[0]}, "
                    f"the calibration says {cam.width}x{cam.height}",
                )
                return
        held = self._bg_held
        # held: the decoded images and the header its outputs are stamped with, not the messages
        held.append((stamp, [SimpleNamespace(header=msgs[0].header)], images))
        if len(held) == 1:
            self.get_logger().info(
                f"estimating the backgrounds: holding the first {self._bg_wanted} sets "
                "(background_sets; the person must uncover the scene behind them meanwhile)"
            )
        if len(held) < self._bg_wanted:
            return
        self._bg_held, self._bg_wanted = [], 0
        sets = [imgs for _, _, imgs in held]
        method = estimate_method(self.auto)
        self._bg_images = backgrounds_from_sets(sets, method)
        self._estimated = [True] * len(self._cams)
        cfg = self._config
        span = (held[-1][0] - held[0][0]) / 1e9
        ghost, why = held_ghost(
            cfg.ghost, self._cams, sets, span, self._bg_images, cfg.background_threshold
        )
        self._config = replace(cfg, ghost=ghost)
        self.get_logger().info(
            f"backgrounds estimated from {len(sets)} sets ({METHODS[method]}); "
            f"ghost: {ghost} ({why})"
        )
        if self._joints0 is not None:
            self.tracker = self._new_tracker()
            self.robot_description = model_urdf(self.tracker.model, base_link=self.body_frame)
            self.pub_description.publish(String(data=self.robot_description))
            self._catch_up(held, self._track)
        else:  # the automatic start holds its own sets: every one goes to it
            for item in held:
                self._after_backgrounds(*item)

    def _active(self) -> Tracker:
        """The tracker; there is one once the initial pose is known (initial_pose auto)."""
        if self.tracker is None:
            raise RuntimeError("no tracker before the initial pose is known")
        return self.tracker

    def _auto_initialise(self, stamp: int, msgs, images) -> None:
        """Hold the first sets; with enough, find the initial pose and track them all.

        As ``body-tracker track --init auto``: the pose from the first set's foreground,
        the direction of travel from the set TRAVEL_FRAMES later, or LONG_TRAVEL_FRAMES
        later where the person had not moved enough by the first (only then are the
        sets up to that one held too).
        """
        self._auto_sets.append((stamp, msgs, images))
        sets, cfg = self._auto_sets, self._config
        backgrounds = list(self._bg_images or ())
        if len(sets) == 1:
            self.get_logger().info(
                f"auto initialisation: holding the first {TRAVEL_FRAMES + 1} sets"
            )
        if len(sets) <= TRAVEL_FRAMES:
            return
        if len(sets) == TRAVEL_FRAMES + 1:
            if not has_travelled(
                self._cams, sets[0][2], sets[-1][2], backgrounds, cfg.background_threshold
            ):
                self.get_logger().info(
                    f"auto initialisation: the person moved little in {TRAVEL_FRAMES} sets: "
                    f"holding the first {LONG_TRAVEL_FRAMES + 1}"
                )
                return
        elif len(sets) <= LONG_TRAVEL_FRAMES:
            return
        held, self._auto_sets = sets, []
        later = [held[TRAVEL_FRAMES][2]] + ([held[-1][2]] if len(held) > TRAVEL_FRAMES + 1 else [])
        try:
            found = auto_initialise(
                self._cams,
                held[0][2],
                backgrounds,
                model=cfg.model,
                later=later,
                config=cfg,
            )
            self._joints0 = check_pose(found.joints, "the auto initialisation")
            self._ground_height = found.ground_height
            self.tracker = self._new_tracker()
        except (InputError, ValueError) as e:  # no person found yet: try the next sets
            self._joints0 = self._ground_height = None
            self.get_logger().warning(f"auto initialisation failed ({e}); trying the next sets")
            return
        self.get_logger().info(
            f"auto initialisation: stature {found.stature:.2f} m, yaw "
            f"{np.degrees(found.yaw):.0f} deg (facing by {found.facing}), model/foreground "
            f"overlap {found.score:.2f}; tracking from the first held set"
        )
        self.robot_description = model_urdf(self._active().model, base_link=self.body_frame)
        self.pub_description.publish(String(data=self.robot_description))
        self._catch_up(held, self._track)

    def _catch_up(self, held: list, track) -> None:
        """Track held sets (the backgrounds' or the automatic start's), the first one first.

        With ``process_every_set`` every one; live, as the node tracks the sets that
        arrive: after each step the newest held set whose stamp the step's own duration
        has reached (the next one at least), the others counted as skipped.  So the first
        estimate comes one step after the sets are held, not one step per held set.
        """
        stamps = [item[0] for item in held]
        i = 0
        while i < len(held):
            t0 = time.monotonic()
            track(*held[i])
            if self.process_every_set:
                i += 1
                continue
            j = next_live(stamps, i, stamps[i] + int((time.monotonic() - t0) * 1e9))
            self.stats["skipped"] += j - i - 1
            i = j

    def _track(self, stamp: int, msgs, images) -> None:
        try:
            est = self._active().step(images)
        except InputError as e:
            self.stats["rejected"] += 1
            topic = (
                self.topics[self.cameras.index(e.camera)]
                if e.camera in self.cameras
                else self.topics[0]
            )
            self.problems(topic, "size", str(e))
            return
        self.stats["sets"] += 1
        self._last_estimate = est
        if est.event == "lost":
            self.get_logger().warning(
                f"set {est.index}: lost the person (foreground support "
                + " ".join(f"{v:.2f}" for v in est.support)
                + "); searching again"
            )
        elif est.event == "recovered":
            self.get_logger().info(f"set {est.index}: recovered the person")
        if est.searched:  # the limb search moved particles (recovery.py)
            self.get_logger().debug(f"set {est.index}: searched again: {', '.join(est.searched)}")
        self._publish(stamp, est, images, msgs[0].header.stamp)
        if self.exit_after and self.stats["sets"] >= self.exit_after:
            self.get_logger().info(f"processed {self.stats['sets']} sets; exiting (exit_after)")
            self._publish_diagnostics()
            self._running = False
            self.done = True  # common.run stops spinning and closes the node

    # -- output ---------------------------------------------------------------------
    def _publish(self, stamp: int, est, images, header_stamp) -> None:
        model = self._active().model
        js = JointState()
        js.header.stamp = header_stamp
        js.header.frame_id = self.world_frame
        js.name = [model.dof_names[k] for k in self._js_index]
        js.position = [float(est.state[k]) for k in self._js_index]
        self.pub_joints.publish(js)

        rot0, pos0 = model.forward(est.state[None])
        root = PoseStamped()
        root.header = js.header
        root.pose = _pose(pos0[0, 0], rot0[0, 0])
        self.pub_pose.publish(root)
        if self.pub_tf is not None:
            self.pub_tf.publish(
                TFMessage(
                    transforms=[
                        _transform(
                            self.world_frame,
                            self.body_frame,
                            pos0[0, 0],
                            _quaternion(rot0[0, 0]),
                            header_stamp,
                        )
                    ]
                )
            )

        rot, pos = model.forward(est.top_states)
        pa = PoseArray()
        pa.header = js.header
        pa.poses = [_pose(pos[k, 0], rot[k, 0]) for k in range(len(est.top_states))]
        self.pub_particles.publish(pa)

        bj = PoseArray()
        bj.header = js.header
        bj.poses = [
            _pose(est.joints[i]) for i in self._known
        ]  # the joints the model has, in formats.md order
        self.pub_body.publish(bj)
        self.pub_markers.publish(self._markers(est.state, js.header))

        if self._csv:
            if self._t0_stamp is None:
                self._t0_stamp = stamp
            frame = self.initial_frame + (
                round((stamp - self._t0_stamp) * self.fps / 1e9) if self.fps > 0 else est.index
            )
            self._csv.write(frame, est.joints)
        if self.pub_overlays or self.overlay_dir:
            others = est.top_states[: self.overlay_particles]
            tiles = [
                draw_pose(img, model, cam, est.state, others, cam.name)
                for img, cam in zip(images, self._active().cameras)
            ]
            for pub, tile, cam in zip(self.pub_overlays, tiles, self.cameras):
                msg = Image(**bgr_to_image_fields(tile))
                msg.header.stamp = header_stamp
                msg.header.frame_id = optical_frame(
                    cam
                )  # an image lives in its camera's optical frame
                pub.publish(msg)
            if (
                self.overlay_dir
            ):  # PNG encoding takes about as long as a step: another thread does it
                self._overlay_files.put(
                    (f"{self.overlay_dir}/overlay_{est.index:05d}.png", np.hstack(tiles))
                )
        self._publish_diagnostics(est)

    def _markers(self, state, header) -> MarkerArray:
        geom = self._active().model.limb_geometry(state[None])
        out = MarkerArray()
        for li, limb in enumerate(self._active().model.limbs):
            a, b = geom.start[0, li], geom.end[0, li]
            axis = (b - a) / np.linalg.norm(b - a)
            # rotation taking z to the limb axis, x to its first cross-section axis
            x = geom.cross1[0, li]
            rot = np.stack([x, np.cross(axis, x), axis], axis=1)
            m = Marker()
            m.header = header
            m.ns = "body"
            m.id = li
            m.type = Marker.CYLINDER
            m.action = Marker.ADD
            m.pose = _pose(0.5 * (a + b), rot)
            r = 0.5 * (geom.radii0[li] + geom.radii1[li])
            m.scale.x, m.scale.y, m.scale.z = 2 * float(r[0]), 2 * float(r[1]), float(limb.length)
            m.color.r, m.color.g, m.color.b, m.color.a = 0.1, 0.4, 0.9, 0.8
            out.markers.append(m)
        return out

    def _publish_diagnostics(self, est=None) -> None:
        est = est or self._last_estimate
        with self._lock:
            values: dict[str, Any] = dict(self.stats)
            values.update(
                waiting_sets=len(self._partial),
                queued_sets=len(self._ready),
                held_back=self.watch.held,
                max_waiting_sets=self.max_waiting,
            )
            cause = self._incomplete_cause
        values["problems"] = self.problems.total()
        values["resubscriptions"] = self.silence.resubscriptions
        silent = self.silence.silent()
        level, message = OK, "tracking"
        if est is not None:
            values.update(
                ess=f"{est.ess:.1f}",
                step_ms=f"{est.seconds * 1000:.1f}",
                eccentricity=f"{est.eccentricity:.3f}",
                status=est.status,
                support=" ".join(f"{v:.2f}" for v in est.support),
            )
            mon = self._active().monitor
            if mon is not None:
                values.update(losses=mon.losses, recoveries=mon.recoveries)
            if est.status == "lost":
                level, message = WARN, "lost the person: searching around the foreground"
        elif self._bg_held:
            level = OK
            message = f"estimating the backgrounds: {len(self._bg_held)} of {self._bg_wanted} held"
        else:
            level, message = WARN, "waiting for synchronized image sets"
        if silent:
            level = max(level, WARN)
            message += f"; publishers matched but silent: {', '.join(silent)}"
        if self.problems.total():
            level = max(level, WARN)
            message += f"; {self.problems.total()} bad messages skipped"
        if values["waiting_dropped"]:
            level, message = max(level, WARN), message + f"; incomplete sets dropped: {cause}"
        if est is not None and est.ess < 2.0:
            level, message = max(level, WARN), message + "; particle set collapsed (ESS < 2)"
        self.pub_diag.publish(diagnostic(self, "filter", level, message, values))

    def _log_progress(self) -> None:
        with self._lock:
            st = dict(self.stats)
            waiting = len(self._partial)
        est = self._last_estimate
        if not st["sets"] and not waiting:
            self.get_logger().info(f"no complete set yet on {', '.join(self.topics)}")
            return
        tail = (
            f", ESS {est.ess:.0f}, last step {est.seconds * 1000:.0f} ms"
            if est is not None
            else ""
        )
        self.get_logger().info(
            f"{st['sets']} sets processed, {st['skipped']} skipped (newest kept), "
            f"{st['incomplete'] + st['waiting_dropped']} incomplete, {st['resets']} resets{tail}"
        )

    def _write_overlays(self) -> None:
        while True:
            item = self._overlay_files.get()
            if item is None:
                return
            path, image = item
            if not cv2.imwrite(path, image):
                self.problems(self.overlay_dir, "write", f"cannot write {path}")

    def close(self) -> None:
        with self._lock:
            self._running = False
            self._lock.notify_all()
        if self._worker.is_alive() and threading.current_thread() is not self._worker:
            self._worker.join(timeout=30)
        if self._writer.is_alive():
            self._overlay_files.put(None)  # after the worker: every overlay it queued is written
            self._writer.join(timeout=30)
        if self._csv:
            self._csv.close()
            self._csv = None


def main(args=None) -> int:
    return run(TrackerNode, args=args, threads=2)


if __name__ == "__main__":
    raise SystemExit(main())
