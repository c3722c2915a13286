"""The tracker node: one particle-filter step per synchronized image set.

Subscribes ``<input_prefix>/<camera>/image_raw`` for every calibrated camera (the
synchronizer's output: one common stamp per set, so sets are joined exactly) and
publishes, stamped with the set's stamp, in the calibration's world frame:

- ``joint_states`` (sensor_msgs/JointState): the model's degrees of freedom, radians
  and metres, of the estimate;
- ``top_particles`` (geometry_msgs/PoseArray): root poses of the top-K particles,
  heaviest first;
- ``body_joints`` (geometry_msgs/PoseArray): the 15 joints of the joint-positions CSV
  in its order (formats.md §3), NaN where the model has no such joint;
- ``body_markers`` (visualization_msgs/MarkerArray): the estimated body as cylinders;
- ``overlay/<camera>/image_raw`` (optional): the estimate drawn on each image;
- ``/diagnostics``: ESS, step time, sets processed, skipped and rejected.

A set that arrives while a step runs waits; only the newest waiting set is kept
(``process_every_set: false``, for live cameras) and the skipped ones are counted, or
every set is queued (``true``, for replaying a recording at any rate).
"""

from __future__ import annotations

import collections
import threading

import cv2
import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import Pose, PoseArray
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import CameraInfo, Image, JointState
from visualization_msgs.msg import Marker, MarkerArray

from ..bag import stamp_to_ns
from ..body import JOINT_LIMITS, JOINT_NAMES, MODEL_NAMES
from ..errors import InputError
from ..imagemsg import ImageError, bgr_to_image_fields, image_to_bgr
from ..joints import HEADER, read_joints
from ..likelihood import DEFAULT_LAMBDAS
from ..measurements import EXPOSURES, MEASUREMENTS, NEEDS_BACKGROUND, THESIS_MEASUREMENTS
from ..mobo import read_image
from ..overlay import draw_pose
from ..prior import PriorConfig
from ..recovery import RecoveryConfig
from ..resampling import SCHEMES
from ..tracker import Tracker, TrackerConfig
from .common import OK, WARN, OnceLog, Parameters, calibration_from_node, diagnostic, reliable_qos, run


def _quaternion(r: np.ndarray) -> tuple[float, float, float, float]:
    """(x, y, z, w) of a rotation matrix."""
    q = np.empty(4)
    tr = np.trace(r)
    if tr > 0:
        s = 2.0 * np.sqrt(tr + 1.0)
        q[:] = [(r[2, 1] - r[1, 2]) / s, (r[0, 2] - r[2, 0]) / s, (r[1, 0] - r[0, 1]) / s, 0.25 * s]
    else:
        i = int(np.argmax(np.diag(r)))
        j, k = (i + 1) % 3, (i + 2) % 3
        s = 2.0 * np.sqrt(1.0 + r[i, i] - r[j, j] - r[k, k])
        q[i] = 0.25 * s
        q[j] = (r[j, i] + r[i, j]) / s
        q[k] = (r[k, i] + r[i, k]) / s
        q[3] = (r[k, j] - r[j, k]) / s
    return tuple(float(v) for v in q)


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
        p = Parameters(self)
        d, pr = TrackerConfig(), PriorConfig()
        self.calibration = calibration_from_node(p)
        model = p.declare("model", "walking", "body model", choices=MODEL_NAMES)
        legs_only = p.declare("legs_only", False, "lower_body without torso and head")
        measurements = p.declare("measurements", [], "subset of " + ", ".join(MEASUREMENTS) +
                                 " (empty: the thesis's four for walking and full, else edge and background)",
                                 kind=Parameter.Type.STRING_ARRAY) or (
            list(THESIS_MEASUREMENTS) if model in ("walking", "full") else ["edge", "background"])
        lambdas = {m: p.declare(f"lambda_{m}", DEFAULT_LAMBDAS[m], f"lambda of the {m} likelihood (§3.1.3)",
                                low=0.01, high=0.99) for m in MEASUREMENTS}
        config = TrackerConfig(
            model=model, torso=not legs_only,
            particles=p.declare("particles", d.particles, "number of particles", low=1, high=1_000_000),
            measurements=tuple(measurements), lambdas=lambdas,
            window=p.declare("window", d.window, "frames of measurements behind each likelihood", low=1, high=1000),
            outlier_z=p.declare("outlier_z", d.outlier_z, "robust likelihood: no limb costs more than this many "
                                "sigmas (.inf: the thesis's mapping)"),
            exposure=p.declare("exposure", d.exposure, "gain: frames brought to the background's (or first "
                               "frame's) exposure before measuring; thesis: as they are", choices=EXPOSURES),
            background_threshold=p.declare("background_threshold", d.background_threshold,
                                           "background subtraction threshold, intensities in [0, 1]",
                                           low=0.001, high=0.999),
            prior=PriorConfig(
                position_sigma=p.declare("position_sigma", pr.position_sigma, "metres per frame", low=0.0, high=10.0),
                angle_sigma=p.declare("angle_sigma", pr.angle_sigma, "radians per frame", low=0.0, high=3.2),
                root_angle_sigma=p.declare("root_angle_sigma", pr.root_angle_sigma, "radians per frame",
                                           low=0.0, high=3.2),
                neck_sigma=p.declare("neck_sigma", pr.neck_sigma, "radians per frame, neck joints", low=0.0, high=3.2),
                velocity=p.declare("velocity", pr.velocity, "constant-velocity factor", low=0.0, high=1.0)),
            static_weights=p.declare("static_weights", d.static_weights,
                                     "the thesis's static limb weights (Tables 3.2, 3.3); false: all limbs alike"),
            joint_limits=p.declare("joint_limits", d.joint_limits, "anatomical: ranges a person obeys; thesis: "
                                   "the thesis's", choices=JOINT_LIMITS),
            ground_sigma=p.declare("ground_sigma", d.ground_sigma, "metres: the lower ankle stays near its height "
                                   "above the floor z = 0 (0: off)", low=0.0, high=100.0),
            arm_sigma=p.declare("arm_sigma", d.arm_sigma, "radians: the arms swing in opposition about their "
                                "initial pose (walking; 0: off)", low=0.0, high=100.0),
            recovery=RecoveryConfig(
                enabled=p.declare("recovery", d.recovery.enabled, "detect a lost person (body off the foreground "
                                  "in most views) and search again around the foreground"),
                loss_support=p.declare("loss_support", d.recovery.loss_support, "a view has lost the body below "
                                       "this fraction of its recent foreground support", low=0.01, high=0.99)),
            layers=p.declare("layers", d.layers, "annealing layers per frame (1: plain CONDENSATION)",
                             low=1, high=20),
            resampling=p.declare("resampling", d.resampling, "resampling scheme", choices=SCHEMES),
            estimate=p.declare("estimate", d.estimate, "published state", choices=("mean", "best")),
            top_k=p.declare("top_k", d.top_k, "particles in top_particles", low=1, high=10000),
            seed=p.declare("seed", d.seed, "random seed", low=0, high=2**31 - 1),
        )
        self.world_frame = self.calibration.world_frame
        cams = self.calibration.select(list(self.calibration.cameras))
        init_file = p.declare("initial_pose", "", "joints CSV holding the initial pose")
        init_frame = p.declare("initial_frame", 0, "row (frame) of initial_pose to start from", low=0, high=10**9)
        init_values = p.declare("initial_joints", [], "45 doubles: the 15 joints x, y, z (alternative to "
                                "initial_pose)", kind=Parameter.Type.DOUBLE_ARRAY)
        joints0, where = self._initial_joints(init_file, init_frame, init_values)
        backgrounds = p.declare("backgrounds", [], "one background image file per camera, in camera order",
                                kind=Parameter.Type.STRING_ARRAY)
        needs_bg = any(m in NEEDS_BACKGROUND for m in config.measurements)
        bg_images = self._backgrounds(backgrounds, cams) if needs_bg else None
        self.tracker = Tracker(config, cams, joints0, bg_images, init_source=where)
        self.process_every_set = p.declare("process_every_set", False,
                                           "queue every set (replay) instead of keeping only the newest")
        self.publish_overlays = p.declare("publish_overlays", False, "publish overlay/<camera>/image_raw")
        self.overlay_particles = p.declare("overlay_particles", 10, "particles drawn on overlays", low=0, high=1000)
        self.output_csv = p.declare("output_csv", "", "also append the estimated joints to this CSV")
        self.overlay_dir = p.declare("overlay_dir", "", "also write overlay PNGs here")
        self.fps = p.declare("fps", 30.0, "frame rate for CSV frame numbers (0: count sets)", low=0.0, high=10000.0)
        self.initial_frame = init_frame
        self.exit_after = p.declare("exit_after", 0, "stop after this many sets (0: never)", low=0, high=10**9)
        prefix = p.declare("input_prefix", "synchronized", "namespace of the synchronized image topics")

        self.cameras = [c.name for c in cams]
        self.topics = [f"{prefix.strip('/')}/{c}/image_raw" if prefix.strip("/") else f"{c}/image_raw"
                       for c in self.cameras]
        self.problems = OnceLog(self)
        qos = reliable_qos(10)
        self.pub_joints = self.create_publisher(JointState, "joint_states", qos)
        self.pub_particles = self.create_publisher(PoseArray, "top_particles", qos)
        self.pub_body = self.create_publisher(PoseArray, "body_joints", qos)
        self.pub_markers = self.create_publisher(MarkerArray, "body_markers", qos)
        self.pub_diag = self.create_publisher(DiagnosticArray, "/diagnostics", qos)
        self.pub_overlays = [self.create_publisher(Image, f"overlay/{c}/image_raw", qos) for c in self.cameras] \
            if self.publish_overlays else []
        depth = 200 if self.process_every_set else 10  # replaying at any rate must not drop sets
        for i, topic in enumerate(self.topics):
            self.create_subscription(Image, topic, lambda m, i=i: self._on_image(i, m), reliable_qos(depth))
            self.create_subscription(CameraInfo, f"{self.cameras[i]}/camera_info",
                                     lambda m, i=i: self._on_camera_info(i, m), reliable_qos(5))

        self._lock = threading.Condition()
        self._partial: dict = {}  # stamp -> {camera index: Image}
        self._ready: collections.deque = collections.deque()
        self._last_joined = -1
        self.stats = {"sets": 0, "skipped": 0, "incomplete": 0, "rejected": 0, "late": 0}
        self._last_estimate = None
        self._running = True
        self._csv = open(self.output_csv, "w") if self.output_csv else None
        if self._csv:
            self._csv.write(",".join(HEADER) + "\n")
        self._t0_stamp = None
        self._worker = threading.Thread(target=self._work, name="tracker-steps", daemon=True)
        self._worker.start()
        self.create_timer(1.0, self._publish_diagnostics)
        self.get_logger().info(
            f"tracking {self.tracker.model.name} ({self.tracker.model.dim} DOF) with {config.particles} particles, "
            f"measurements {', '.join(config.measurements)}, cameras {', '.join(self.cameras)}; "
            f"listening on {', '.join(self.topics)}")

    # -- start-up helpers ---------------------------------------------------------
    @staticmethod
    def _initial_joints(path: str, frame: int, values):
        if path:
            track = read_joints(path)
            try:
                return track.row(frame), f"parameter 'initial_pose' ({path} frame {frame})"
            except KeyError:
                raise InputError(f"parameter 'initial_frame': {path} has no row for frame {frame}") from None
        if values:
            if len(values) != 3 * len(JOINT_NAMES):
                raise InputError(f"parameter 'initial_joints': needs {3 * len(JOINT_NAMES)} values "
                                 f"(15 joints x, y, z; NaN for unknown), not {len(values)}")
            return np.asarray(values, float).reshape(-1, 3), "parameter 'initial_joints'"
        raise InputError("parameter 'initial_pose' (a joints CSV) or 'initial_joints' is required")

    @staticmethod
    def _backgrounds(paths, cams):
        if len(paths) != len(cams):
            raise InputError(f"parameter 'backgrounds': the background measurement needs one image per camera "
                             f"({len(cams)}), got {len(paths)}")
        return [read_image(p) for p in paths]

    # -- input --------------------------------------------------------------------
    def _on_camera_info(self, i: int, msg: CameraInfo) -> None:
        cam = self.tracker.cameras[i]
        if (msg.width, msg.height) != (cam.width, cam.height):
            self.problems(f"{self.cameras[i]}/camera_info", "size",
                          f"CameraInfo is {msg.width}x{msg.height}, the calibration says {cam.width}x{cam.height}")

    def _on_image(self, i: int, msg: Image) -> None:
        stamp = stamp_to_ns(msg.header.stamp)
        with self._lock:
            if stamp <= self._last_joined:
                self.stats["late"] += 1
                self.problems(self.topics[i], "order", "image older than the last set joined")
                return
            entry = self._partial.setdefault(stamp, {})
            entry[i] = msg
            if len(entry) < len(self.topics):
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
            self._ready.append((stamp, [entry[k] for k in range(len(self.topics))]))
            self._lock.notify()

    # -- the work -------------------------------------------------------------------
    def _work(self) -> None:
        while True:
            with self._lock:
                while self._running and not self._ready:
                    self._lock.wait(0.5)
                if not self._running:
                    return
                stamp, msgs = self._ready.popleft()
            try:
                self._process(stamp, msgs)
            except Exception as e:  # a bug must not silently stop tracking: report it, go on
                self.stats["rejected"] += 1
                self.get_logger().error(f"set at {stamp / 1e9:.6f} s: step failed: {type(e).__name__}: {e}")

    def _process(self, stamp: int, msgs) -> None:
        images = []
        for topic, msg in zip(self.topics, msgs):
            try:
                images.append(image_to_bgr(msg))
            except ImageError as e:
                self.stats["rejected"] += 1
                self.problems(topic, e.kind, str(e))
                return
        try:
            est = self.tracker.step(images)
        except InputError as e:
            self.stats["rejected"] += 1
            self.problems(self._topic_named(str(e)), "size", str(e))
            return
        self.stats["sets"] += 1
        self._last_estimate = est
        if est.event == "lost":
            self.get_logger().warning(f"set {est.index}: lost the person (foreground support "
                                      + " ".join(f"{v:.2f}" for v in est.support) + "); searching again")
        elif est.event == "recovered":
            self.get_logger().info(f"set {est.index}: recovered the person")
        self._publish(stamp, est, images, msgs[0].header.stamp)
        if self.exit_after and self.stats["sets"] >= self.exit_after:
            self.get_logger().info(f"processed {self.stats['sets']} sets; exiting (exit_after)")
            self._publish_diagnostics()
            self._running = False
            self.context.try_shutdown()

    def _topic_named(self, text: str) -> str:
        for cam, topic in zip(self.cameras, self.topics):
            if f"camera {cam}:" in text:
                return topic
        return self.topics[0]

    # -- output ---------------------------------------------------------------------
    def _publish(self, stamp: int, est, images, header_stamp) -> None:
        model = self.tracker.model
        js = JointState()
        js.header.stamp = header_stamp
        js.header.frame_id = self.world_frame
        js.name = list(model.dof_names)
        js.position = [float(v) for v in est.state]
        self.pub_joints.publish(js)

        rot, pos = model.forward(est.top_states)
        pa = PoseArray()
        pa.header = js.header
        pa.poses = [_pose(pos[k, 0], rot[k, 0]) for k in range(len(est.top_states))]
        self.pub_particles.publish(pa)

        bj = PoseArray()
        bj.header = js.header
        bj.poses = [_pose(p) for p in est.joints]
        self.pub_body.publish(bj)
        self.pub_markers.publish(self._markers(est.state, js.header))

        if self._csv:
            if self._t0_stamp is None:
                self._t0_stamp = stamp
            frame = self.initial_frame + (round((stamp - self._t0_stamp) * self.fps / 1e9) if self.fps > 0
                                          else est.index)
            vals = ["" if not np.isfinite(v) else f"{v:.6f}" for v in est.joints.ravel()]
            self._csv.write(",".join([str(frame)] + vals) + "\n")
            self._csv.flush()
        if self.pub_overlays or self.overlay_dir:
            others = est.top_states[: self.overlay_particles]
            tiles = [draw_pose(img, model, cam, est.state, others, cam.name)
                     for img, cam in zip(images, self.tracker.cameras)]
            for pub, tile in zip(self.pub_overlays, tiles):
                msg = Image(header=js.header, **bgr_to_image_fields(tile))
                pub.publish(msg)
            if self.overlay_dir:
                cv2.imwrite(f"{self.overlay_dir}/overlay_{est.index:05d}.png", np.hstack(tiles))
        self._publish_diagnostics(est)

    def _markers(self, state, header) -> MarkerArray:
        geom = self.tracker.model.limb_geometry(state[None])
        out = MarkerArray()
        for li, limb in enumerate(self.tracker.model.limbs):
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
        values = dict(self.stats)
        values["problems"] = self.problems.total()
        level, message = OK, "tracking"
        if est is not None:
            values.update(ess=f"{est.ess:.1f}", step_ms=f"{est.seconds * 1000:.1f}",
                          eccentricity=f"{est.eccentricity:.3f}", status=est.status,
                          support=" ".join(f"{v:.2f}" for v in est.support))
            mon = self.tracker.monitor
            if mon is not None:
                values.update(losses=mon.losses, recoveries=mon.recoveries)
            if est.status == "lost":
                level, message = WARN, "lost the person: searching around the foreground"
        else:
            level, message = WARN, "waiting for synchronized image sets"
        if self.problems.total():
            level = max(level, WARN)
            message += f"; {self.problems.total()} bad messages skipped"
        if est is not None and est.ess < 2.0:
            level, message = max(level, WARN), message + "; particle set collapsed (ESS < 2)"
        self.pub_diag.publish(diagnostic(self, "filter", level, message, values))

    def close(self) -> None:
        with self._lock:
            self._running = False
            self._lock.notify_all()
        if self._worker.is_alive() and threading.current_thread() is not self._worker:
            self._worker.join(timeout=30)
        if self._csv:
            self._csv.close()
            self._csv = None


def main(args=None) -> int:
    return run(TrackerNode, args=args, threads=2)


if __name__ == "__main__":
    raise SystemExit(main())
