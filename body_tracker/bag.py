# SPDX-License-Identifier: BSD-3-Clause
"""rosbag2 bags, written from MoBo sequences and read back, with rosbags (no rclpy).

Writing (:func:`write_mobo_bag`)
--------------------------------
Each camera ``c`` of a MoBo sequence (docs/formats.md §1) becomes two topics,

- ``<prefix>/c/image_raw``: ``sensor_msgs/msg/Image``, ``bgr8``, rows packed, and
- ``<prefix>/c/camera_info``: ``sensor_msgs/msg/CameraInfo``, one per frame,

both stamped (header stamp and bag time alike) ``start_ns + round(k * 1e9 / fps)`` for
frame ``k``, as formats.md defines frame k's stamp.  ``header.frame_id`` is
``c_optical_frame`` (:func:`optical_frame`): REP-103's optical frame (z forward, x
right, y down), the frame the calibration's world -> camera transform maps into.  The
CameraInfo is the camera's closest plumb_bob model (``Camera.plumb_bob()``: exact for
OpenCV cameras with up to 5 coefficients, a least-squares fit of Tsai's distortion
otherwise), with R = identity and P = [K | 0] (a monocular camera).

Each topic's offered QoS is recorded in the metadata as rosbag2 records it (format
9): ``RECORDED_QOS``, rclpy's default publisher profile (reliable, volatile, keep
last 10, automatic liveliness, infinite deadline/lifespan/lease as rosbag2 writes
them).  Reliable is what a recorder would have seen from a default publisher, and on
replay it serves reliable and best-effort subscribers alike (a best-effort offer
serves only best-effort ones).

Reading (:class:`BagReader`)
----------------------------
Any rosbag2 bag: a directory with ``metadata.yaml`` (sqlite3 or mcap storage, ours or
recorded on a robot), or a bare ``.mcap`` / ``.db3`` file.  Messages come in bag-time
order as raw CDR bytes, which is what a replay node republishes (rclpy's
``Publisher.publish`` takes serialized bytes); deserializing is on demand.  Types come
from the definitions stored in the bag, else from rosbags' ROS 2 Kilted store.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import lru_cache
import math
import os
from pathlib import Path
import re
import shutil
import struct

import numpy as np
from rosbags.highlevel import AnyReader
from rosbags.interfaces import (
    Qos,
    QosDurability,
    QosHistory,
    QosLiveliness,
    QosReliability,
    QosTime,
)
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore
import yaml

from .calibration import Calibration
from .camera import Camera
from .errors import InputError
from .imagemsg import bgr_to_image_fields
from .mobo import MoboSequence
from .topics import camera_topic

IMAGE = "sensor_msgs/msg/Image"
COMPRESSED_IMAGE = "sensor_msgs/msg/CompressedImage"
CAMERA_INFO = "sensor_msgs/msg/CameraInfo"

STORAGES = {"sqlite3": StoragePlugin.SQLITE3, "mcap": StoragePlugin.MCAP}

#: rmw's infinite duration as rosbag2 writes it in metadata.yaml
INFINITE = QosTime(sec=9223372036, nsec=854775807)
RECORDED_QOS = Qos(
    history=QosHistory.KEEP_LAST,
    depth=10,
    reliability=QosReliability.RELIABLE,
    durability=QosDurability.VOLATILE,
    deadline=INFINITE,
    lifespan=INFINITE,
    liveliness=QosLiveliness.AUTOMATIC,
    liveliness_lease_duration=INFINITE,
    avoid_ros_namespace_conventions=False,
)

_NAME_TOKEN = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")
_MAX_SEC = 2**31 - 1  # builtin_interfaces/Time.sec is an int32


@lru_cache(maxsize=1)
def typestore():
    """The message types rosbags reads and writes with.

    The rosbags message types for the ROS 2 release our wheels are (Kilted), or the
    newest one an older rosbags knows.
    """
    for name in ("ROS2_KILTED", "ROS2_JAZZY", "ROS2_HUMBLE"):
        if hasattr(Stores, name):
            return get_typestore(getattr(Stores, name))
    raise RuntimeError("rosbags has no ROS 2 Humble or newer type store")


# -- names, stamps, CameraInfo ------------------------------------------------------


def optical_frame(camera: str) -> str:
    """The frame_id of a camera's images and CameraInfo."""
    return f"{camera}_optical_frame"


def _prefix(topic_prefix: str) -> str:
    """``''`` or ``'/a/b'`` from ``topic_prefix`` ('a/b', '/a/b/' ...), checked."""
    stripped = topic_prefix.strip("/")
    tokens = stripped.split("/") if stripped else []
    bad = [t for t in tokens if not _NAME_TOKEN.match(t)]
    if bad:
        raise InputError(
            f"topic_prefix {topic_prefix!r}: {bad[0]!r} is not a valid ROS name "
            f"(letters, digits and '_', not starting with a digit)"
        )
    return "".join("/" + t for t in tokens)


def camera_topics(camera: str, topic_prefix: str = "") -> tuple[str, str]:
    """(image topic, camera_info topic) of ``camera``.

    ``<prefix>/<camera>/image_raw`` and ``<prefix>/<camera>/camera_info``.
    """
    if not _NAME_TOKEN.match(camera):
        raise InputError(
            f"camera {camera!r}: not usable in a ROS topic name (letters, digits "
            f"and '_', not starting with a digit)"
        )
    prefix = _prefix(topic_prefix)
    return (
        camera_topic(camera, "image_raw", prefix, absolute=True),
        camera_topic(camera, "camera_info", prefix, absolute=True),
    )


def ns_to_stamp(ns: int) -> tuple[int, int]:
    """(sec, nanosec) of a builtin_interfaces/Time."""
    return divmod(int(ns), 10**9)


def stamp_to_ns(stamp) -> int:
    """Nanoseconds of a builtin_interfaces/Time.

    rclpy's, rosbags' or any with ``sec`` and ``nanosec``.
    """
    return int(stamp.sec) * 10**9 + int(stamp.nanosec)


def header_stamp_ns(raw: bytes) -> int:
    """The header stamp of a serialized message, from its CDR bytes.

    The header stamp of a serialized message whose first field is a std_msgs/Header
    (Image, CompressedImage, CameraInfo and most sensor messages), read from the CDR
    bytes without deserializing the rest (an image's pixels).
    """
    if len(raw) < 12:
        raise ValueError(f"{len(raw)} bytes is too short for a CDR message with a header")
    endian = "<" if raw[1] & 1 else ">"  # CDR encapsulation: 0x0001 little, 0x0000 big endian
    sec, nanosec = struct.unpack_from(endian + "iI", raw, 4)
    return sec * 10**9 + nanosec


def camera_info_fields(camera: Camera) -> dict:
    """The sensor_msgs/CameraInfo fields (all but ``header``) of ``camera``.

    plumb_bob from ``camera.plumb_bob()``, R = identity, P = [K | 0], no binning, full
    ROI.  Arrays are float64 numpy arrays, which rosbags requires and rclpy accepts
    (with ``ROS_PYTHON_CHECK_FIELDS=1`` rclpy wants ``d`` as a list).
    """
    k, d, _ = camera.plumb_bob()
    return {
        "height": camera.height,
        "width": camera.width,
        "distortion_model": "plumb_bob",
        "d": np.asarray(d, dtype=np.float64).copy(),
        "k": np.asarray(k, dtype=np.float64).reshape(9).copy(),
        "r": np.eye(3).reshape(9),
        "p": np.hstack([np.asarray(k, dtype=np.float64), np.zeros((3, 1))]).reshape(12),
        "binning_x": 0,
        "binning_y": 0,
    }


def _first_line(error: Exception) -> str:
    return (str(error).strip().splitlines() or [type(error).__name__])[0]


# -- writing --------------------------------------------------------------------------


@dataclass(frozen=True)
class BagSummary:
    """What :func:`write_mobo_bag` wrote: message counts per topic, bag times in ns."""

    path: Path
    storage: str
    topics: dict  # topic -> (message type, message count)
    frames: int
    start_ns: int
    end_ns: int

    @property
    def duration_ns(self) -> int:
        return self.end_ns - self.start_ns


def _frame_indices(frames, count: int, where: str) -> list[int]:
    if frames is None:
        return list(range(count))
    picked = sorted({int(k) for k in frames})
    if not picked:
        raise InputError(f"frames: no frame selected for {where}")
    bad = [k for k in picked if not 0 <= k < count]
    if bad:
        raise InputError(
            f"frames: frame {bad[0]} out of range for {where} (it has {count}, 0..{count - 1})"
        )
    return picked


_BAG_FILE_SUFFIXES = (".db3", ".db3-shm", ".db3-wal", ".db3-journal", ".mcap")


def _bag_files(out: Path) -> list[Path]:
    """The files of a rosbag2 bag directory.

    The files of the rosbag2 bag directory ``out``: metadata.yaml, the storage files it
    lists and any .db3 / .mcap file (what rosbag2 or :func:`write_mobo_bag` writes).
    InputError when the directory holds anything else: that is not ours to delete.
    """
    listed = set()
    try:
        meta = yaml.safe_load((out / "metadata.yaml").read_text())
        listed = {str(p) for p in meta["rosbag2_bagfile_information"]["relative_file_paths"]}
    except Exception:  # an unreadable metadata.yaml: only the suffix rule below applies
        pass
    ours, others = [], []
    for p in sorted(out.iterdir()):
        if (
            p.is_file()
            and not p.is_symlink()
            and (
                p.name == "metadata.yaml"
                or p.name in listed
                or p.name.endswith(_BAG_FILE_SUFFIXES)
            )
        ):
            ours.append(p)
        else:
            others.append(p.name)
    if others:
        raise InputError(
            f"{out}: holds files that are not the bag's ({', '.join(others[:3])}"
            f"{', ...' if len(others) > 3 else ''}); not replacing it"
        )
    return ours


def _prepare_output(out: Path, overwrite: bool) -> None:
    """Make way for a new bag at ``out``.

    Make way for a new bag at ``out``: nothing there, or (``overwrite``) a bag
    directory of which only the bag's own files are removed.
    """
    if not (out.exists() or out.is_symlink()):
        parent = out.parent if str(out.parent) else Path(".")
        if not parent.is_dir():
            raise InputError(f"{out}: directory {parent} does not exist")
        if not os.access(parent, os.W_OK | os.X_OK):
            raise InputError(f"{out}: directory {parent} is not writable")
        return
    if not overwrite:
        raise InputError(f"{out}: already exists (pass overwrite to replace a bag)")
    if out.is_symlink() or not out.is_dir() or not (out / "metadata.yaml").is_file():
        raise InputError(f"{out}: exists and is not a rosbag2 bag directory; not replacing it")
    files = _bag_files(out)
    if not os.access(out, os.W_OK | os.X_OK):
        raise InputError(f"{out}: directory is not writable")
    for p in files:
        p.unlink()
    out.rmdir()


def _check_sequence_args(seq: MoboSequence, fps, start_ns, frames) -> tuple[list[int], list[int]]:
    if not (isinstance(fps, (int, float)) and math.isfinite(fps) and fps > 0):
        raise InputError(f"fps: must be a positive number, not {fps!r}")
    if not isinstance(start_ns, int) or start_ns < 0:
        raise InputError(f"start_ns: must be an integer >= 0, not {start_ns!r}")
    indices = _frame_indices(frames, len(seq), str(seq.root / "moboJpg" / seq.subject / seq.walk))
    stamps = [start_ns + round(k * 1e9 / fps) for k in indices]
    if stamps[-1] // 10**9 > _MAX_SEC:
        raise InputError(f"start_ns: {start_ns} puts stamps past the int32 seconds of a ROS time")
    return indices, stamps


def mobo_messages(
    seq: MoboSequence,
    calibration: Calibration,
    fps: float = 30.0,
    topic_prefix: str = "",
    start_ns: int = 0,
    frames=None,
):
    """The messages of ``seq`` as a bag would hold them, serialized, in time order.

    Yields :class:`BagMessage` (topic, type, bag time, CDR bytes): per frame, for each
    camera its Image then its CameraInfo, all stamped ``start_ns + round(k * 1e9 /
    fps)``.  :func:`write_mobo_bag` writes exactly these; the replay node publishes
    them live.  Every image must have its camera's calibrated size.
    """
    indices, stamps = _check_sequence_args(seq, fps, start_ns, frames)
    cameras = calibration.select(seq.cameras)
    topics = [camera_topics(c, topic_prefix) for c in seq.cameras]
    store = typestore()
    types = store.types
    infos = [camera_info_fields(cam) for cam in cameras]
    roi = types["sensor_msgs/msg/RegionOfInterest"](0, 0, 0, 0, False)
    for k, stamp in zip(indices, stamps):
        sec, nanosec = ns_to_stamp(stamp)
        time = types["builtin_interfaces/msg/Time"](sec=sec, nanosec=nanosec)
        for cam, (image_topic, info_topic), info, path, image in zip(
            cameras, topics, infos, seq.frame_files(k), seq.frame(k)
        ):
            if image.shape[:2] != (cam.height, cam.width):
                raise InputError(
                    f"{path}: image is {image.shape[1]}x{image.shape[0]} but camera "
                    f"'{cam.name}' is calibrated for {cam.width}x{cam.height}"
                )
            header = types["std_msgs/msg/Header"](stamp=time, frame_id=optical_frame(cam.name))
            fields = bgr_to_image_fields(image)
            fields["data"] = np.frombuffer(fields["data"], dtype=np.uint8)
            yield BagMessage(
                image_topic,
                IMAGE,
                stamp,
                bytes(store.serialize_cdr(types[IMAGE](header=header, **fields), IMAGE)),
            )
            yield BagMessage(
                info_topic,
                CAMERA_INFO,
                stamp,
                bytes(
                    store.serialize_cdr(
                        types[CAMERA_INFO](header=header, roi=roi, **info), CAMERA_INFO
                    )
                ),
            )


def write_mobo_bag(
    seq: MoboSequence,
    calibration: Calibration,
    out_path,
    fps: float = 30.0,
    storage: str = "sqlite3",
    topic_prefix: str = "",
    start_ns: int = 0,
    frames=None,
    progress=None,
    overwrite: bool = False,
) -> BagSummary:
    """Write ``seq``'s frames (all, or the indices in ``frames``) to a new rosbag2 bag.

    The messages are :func:`mobo_messages`.  Frame k keeps its own stamp ``start_ns +
    round(k * 1e9 / fps)`` when only some frames are written.  ``progress(done,
    total)`` is called after each frame.  An existing ``out_path`` is refused unless
    ``overwrite`` and it is a rosbag2 bag.  A failure part way removes the partial bag.
    """
    out = Path(out_path)
    if storage not in STORAGES:
        raise InputError(f"storage {storage!r}: unknown (expected {' or '.join(STORAGES)})")
    indices, stamps = _check_sequence_args(seq, fps, start_ns, frames)
    calibration.select(seq.cameras)
    topics = [camera_topics(c, topic_prefix) for c in seq.cameras]
    _prepare_output(out, overwrite)
    store = typestore()
    created = False
    per_frame = 2 * len(seq.cameras)
    try:
        with Writer(out, version=9, storage_plugin=STORAGES[storage]) as writer:
            created = True
            conns = {}
            for pair in topics:
                for topic, msgtype in zip(pair, (IMAGE, CAMERA_INFO)):
                    conns[topic] = writer.add_connection(
                        topic, msgtype, typestore=store, offered_qos_profiles=[RECORDED_QOS]
                    )
            for i, msg in enumerate(
                mobo_messages(seq, calibration, fps, topic_prefix, start_ns, frames), 1
            ):
                writer.write(conns[msg.topic], msg.log_time_ns, msg.data)
                if progress is not None and i % per_frame == 0:
                    progress(i // per_frame, len(indices))
    except BaseException as e:
        if created:
            shutil.rmtree(out, ignore_errors=True)
        if isinstance(e, OSError):
            raise InputError(f"{out}: cannot write the bag ({e.strerror or e})") from None
        raise
    written = {
        t: (msgtype, len(indices))
        for pair in topics
        for t, msgtype in zip(pair, (IMAGE, CAMERA_INFO))
    }
    return BagSummary(
        path=out,
        storage=storage,
        topics=written,
        frames=len(indices),
        start_ns=stamps[0],
        end_ns=stamps[-1],
    )


# -- reading --------------------------------------------------------------------------


@dataclass(frozen=True)
class PlaybackQos:
    """The QoS to republish a topic with.

    The QoS to republish a topic with, ROS-free: reliability ``'reliable'`` or
    ``'best_effort'``, durability ``'volatile'`` or ``'transient_local'``, keep-last
    ``depth``.
    """

    reliability: str
    durability: str
    depth: int


@dataclass(frozen=True)
class BagTopic:
    name: str
    msgtype: str | None  # None: the bag does not say
    message_count: int
    offered_qos: tuple  # rosbags Qos profiles recorded for the topic (maybe none)

    def playback_qos(self, default_depth: int = 10) -> PlaybackQos:
        """The QoS rosbag2 play would offer for this topic.

        rosbag2 play's rule: reliable only if every recorded publisher offered
        reliable, transient_local only if every one offered it.  Real recordings store
        history 'unknown', depth 0 (DDS does not report them), so the depth is the
        largest keep-last depth recorded, else ``default_depth``.
        """
        offers = self.offered_qos
        reliable = all(q.reliability == QosReliability.RELIABLE for q in offers)
        latched = bool(offers) and all(
            q.durability == QosDurability.TRANSIENT_LOCAL for q in offers
        )
        depths = [q.depth for q in offers if q.history == QosHistory.KEEP_LAST and q.depth > 0]
        return PlaybackQos(
            "reliable" if reliable else "best_effort",
            "transient_local" if latched else "volatile",
            max(depths, default=default_depth),
        )


@dataclass(frozen=True)
class BagMessage:
    """One message: its topic and type, bag time (ns) and serialized CDR bytes."""

    topic: str
    msgtype: str
    log_time_ns: int
    data: bytes
    _reader: "BagReader | None" = field(default=None, repr=False, compare=False)  # None: made here

    def message(self):
        """The deserialized message (a rosbags dataclass), made on each call."""
        if self._reader is None:
            return typestore().deserialize_cdr(self.data, self.msgtype)
        return self._reader.deserialize(self.data, self.msgtype)

    def header_stamp_ns(self) -> int:
        """The header stamp (ns), read straight from the CDR bytes."""
        if self._reader is not None and not self._reader.has_header(self.msgtype):
            raise ValueError(f"{self.topic}: {self.msgtype} has no std_msgs/Header first")
        return header_stamp_ns(self.data)


class BagReader:
    """An open rosbag2 bag (use as a context manager, or call :meth:`close`).

    ``start_ns`` / ``end_ns`` are the bag times of the first and last message and
    ``duration_ns`` their difference, as ``ros2 bag info`` shows (0 for an empty bag).
    """

    def __init__(self, path):
        self.path = Path(path)
        p = self.path
        if not (p.exists() or p.is_symlink()):
            raise InputError(f"{p}: no such bag")
        if p.suffix == ".bag":  # rosbags takes any '*.bag' for a ROS 1 bag
            raise InputError(
                f"{p}: not a rosbag2 bag (a '.bag' name means ROS 1 to rosbags; "
                f"rename a rosbag2 directory that ends in .bag)"
            )
        if p.is_dir() and not (p / "metadata.yaml").is_file():
            raise InputError(f"{p}: not a rosbag2 bag (no metadata.yaml)")
        if not p.is_dir() and p.suffix not in (".mcap", ".db3"):
            raise InputError(f"{p}: not a rosbag2 bag (a file, neither .mcap nor .db3)")
        try:
            self._reader = AnyReader([p], default_typestore=typestore())
            self._reader.open()
        except Exception as e:  # whatever rosbags, sqlite or the file system report
            raise InputError(f"{p}: not a rosbag2 bag ({_first_line(e)})") from None
        self._open = True
        self._connections = self._reader.connections
        self.topics: dict[str, BagTopic] = {}
        for name, info in self._reader.topics.items():
            # rosbag2 connections record their publishers' QoS (rosbag1's have none)
            offers = tuple(
                q for c in info.connections for q in getattr(c.ext, "offered_qos_profiles", ())
            )
            self.topics[name] = BagTopic(name, info.msgtype, info.msgcount, offers)
        self.message_count = self._reader.message_count
        if self.message_count:
            self.start_ns = self._reader.start_time
            self.end_ns = self._reader.end_time - 1  # rosbags' end is one past the last
        else:
            self.start_ns = self.end_ns = 0

    @property
    def duration_ns(self) -> int:
        return self.end_ns - self.start_ns

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False

    def close(self) -> None:
        if self._open:
            self._open = False
            self._reader.close()

    def topics_of_type(self, *msgtypes: str) -> list[str]:
        """Names of the topics of any of ``msgtypes``, sorted."""
        return sorted(t.name for t in self.topics.values() if t.msgtype in msgtypes)

    @property
    def image_topics(self) -> list[str]:
        """Raw and compressed image topics."""
        return self.topics_of_type(IMAGE, COMPRESSED_IMAGE)

    @property
    def camera_info_topics(self) -> list[str]:
        return self.topics_of_type(CAMERA_INFO)

    def messages(self, topics=None, start_ns: int | None = None, stop_ns: int | None = None):
        """The bag's messages in bag-time order.

        An iterator of :class:`BagMessage` in bag-time order, of ``topics`` (all if
        None), with ``start_ns <= log_time_ns < stop_ns`` where given.  An unknown topic
        raises InputError here, not when iterating.
        """
        if topics is None:
            return self._iterate(self._connections, start_ns, stop_ns)
        wanted = set(topics)
        missing = sorted(wanted - set(self.topics))
        if missing:
            raise InputError(
                f"{self.path}: no topic {missing[0]} in the bag "
                f"(it has {', '.join(sorted(self.topics)) or 'none'})"
            )
        connections = [c for c in self._connections if c.topic in wanted]
        return self._iterate(connections, start_ns, stop_ns) if connections else iter(())

    def _iterate(self, connections, start_ns, stop_ns):
        try:
            for conn, log_time, raw in self._reader.messages(
                connections, start=start_ns, stop=stop_ns
            ):
                yield BagMessage(conn.topic, conn.msgtype, log_time, bytes(raw), self)
        except Exception as e:  # rosbags' or sqlite's report of a damaged file
            raise InputError(f"{self.path}: damaged bag ({_first_line(e)})") from None

    def deserialize(self, raw: bytes, msgtype: str):
        """A message of ``msgtype`` from its CDR bytes (rosbags dataclass)."""
        return self._reader.deserialize(raw, msgtype)

    def has_header(self, msgtype: str) -> bool:
        """Whether ``msgtype``'s first field is a std_msgs/Header."""
        definitions = self._reader.typestore.fielddefs
        if msgtype not in definitions:
            return False
        fields = definitions[msgtype][1]
        return (
            bool(fields) and fields[0][0] == "header" and fields[0][1][1] == "std_msgs/msg/Header"
        )


# -- what a bag must hold to feed the tracker -----------------------------------------


def check_camera_topics(reader: "BagReader", cameras=None, topic_prefix: str = "") -> None:
    """Refuse (InputError naming the topic) a bag that cannot feed these cameras.

    Any topic named ``.../image_raw`` must carry sensor_msgs/msg/Image and any
    ``.../camera_info`` sensor_msgs/msg/CameraInfo (the names promise it; a consumer
    would choke on anything else).  With ``cameras`` (the calibration's names), each
    camera's image topic must be in the bag.
    """
    for name, topic in sorted(reader.topics.items()):
        leaf = name.rstrip("/").rsplit("/", 1)[-1]
        wanted = {"image_raw": IMAGE, "camera_info": CAMERA_INFO}.get(leaf)
        if wanted is not None and topic.msgtype != wanted:
            raise InputError(
                f"{reader.path}: topic {name} carries {topic.msgtype}, expected {wanted}"
            )
    if cameras:
        images = sorted(n for n, t in reader.topics.items() if t.msgtype == IMAGE)
        for cam in cameras:
            image_topic, _ = camera_topics(cam, topic_prefix)
            if image_topic not in reader.topics:
                raise InputError(
                    f"{reader.path}: no topic {image_topic} for camera '{cam}' of the calibration "
                    f"(image topics in the bag: {', '.join(images) or 'none'}; "
                    "remap or set topic_prefix)"
                )
