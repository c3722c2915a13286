# SPDX-License-Identifier: BSD-3-Clause
"""rosbag2 writing of MoBo sequences and reading of any rosbag2 bag (rosbags, no ROS)."""

import sqlite3
import struct

from conftest import tsai_camera
import cv2
import numpy as np
import pytest
from rosbags.highlevel import AnyReader
from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability
from rosbags.rosbag2 import StoragePlugin, Writer
import yaml

from body_tracker.bag import (
    CAMERA_INFO,
    COMPRESSED_IMAGE,
    IMAGE,
    INFINITE,
    RECORDED_QOS,
    BagReader,
    BagTopic,
    camera_info_fields,
    camera_topics,
    header_stamp_ns,
    ns_to_stamp,
    optical_frame,
    stamp_to_ns,
    typestore,
    write_mobo_bag,
)
from body_tracker.calibration import Calibration, load_calibration, save_calibration
from body_tracker.camera import OpenCVCamera
from body_tracker.errors import InputError
from body_tracker.mobo import MoboSequence, frame_path

CAMERAS = ["vr03_7", "vr05_7", "vr07_7"]
FRAMES, WIDTH, HEIGHT = 4, 64, 48


@pytest.fixture
def mobo(tmp_path, rng):
    """A MoBo sequence of 3 cameras x 4 frames of 64x48 and its calibration file."""
    root = tmp_path / "mobo"
    for cam in CAMERAS:
        for k in range(FRAMES):
            path = frame_path(root, "04002", "slowWalk", cam, 100 + k)
            path.parent.mkdir(parents=True, exist_ok=True)
            img = cv2.GaussianBlur(
                rng.integers(0, 256, (HEIGHT, WIDTH, 3), dtype=np.uint8), (5, 5), 0
            )
            assert cv2.imwrite(str(path), img)
        (path.parent / "Thumbs.db").write_bytes(b"stray")
    cameras = {
        "vr03_7": tsai_camera("vr03_7", width=WIDTH, height=HEIGHT, cx=32.0, cy=24.0),
        "vr05_7": OpenCVCamera(
            "vr05_7",
            WIDTH,
            HEIGHT,
            [[80.0, 0, 31.5], [0, 81.0, 23.5], [0, 0, 1]],
            [-0.1, 0.01, 0.001, -0.002, 0.003],
            [0.1, 0.2, 0.3],
            [0.0, 0.0, 4.0],
        ),
        "vr07_7": tsai_camera(
            "vr07_7", (3.0, -3.0, 1.5), width=WIDTH, height=HEIGHT, cx=31.0, cy=25.0, kappa1=-3e-4
        ),
    }
    cal_path = tmp_path / "calibration.yaml"
    save_calibration(cal_path, Calibration("world", cameras))
    return MoboSequence(root, "04002", "slowWalk", CAMERAS), load_calibration(cal_path)


def stamp(k, fps=30.0, start=0):
    return start + round(k * 1e9 / fps)


@pytest.mark.parametrize("storage", ["sqlite3", "mcap"])
def test_every_frame_on_every_topic_read_back_with_anyreader(mobo, tmp_path, storage):
    seq, cal = mobo
    calls = []
    summary = write_mobo_bag(
        seq,
        cal,
        tmp_path / "bag",
        storage=storage,
        progress=lambda done, total: calls.append((done, total)),
    )
    assert calls == [(k, FRAMES) for k in range(1, FRAMES + 1)]
    topics = {t for cam in CAMERAS for t in camera_topics(cam)}
    assert set(summary.topics) == topics
    assert all(count == FRAMES for _, count in summary.topics.values())
    assert (summary.frames, summary.start_ns, summary.end_ns) == (FRAMES, 0, stamp(FRAMES - 1))
    assert summary.duration_ns == stamp(FRAMES - 1) and summary.storage == storage

    seen = {t: [] for t in topics}
    with AnyReader([tmp_path / "bag"]) as reader:
        assert {c.topic for c in reader.connections} == topics
        for conn in reader.connections:
            assert conn.msgtype == (IMAGE if conn.topic.endswith("image_raw") else CAMERA_INFO)
            assert conn.ext.offered_qos_profiles == [RECORDED_QOS]
        for conn, log_time, raw in reader.messages():
            msg = reader.deserialize(raw, conn.msgtype)
            cam = conn.topic.split("/")[1]
            k = len(seen[conn.topic])
            assert log_time == stamp(k) == stamp_to_ns(msg.header.stamp)
            assert msg.header.frame_id == f"{cam}_optical_frame"
            assert (msg.width, msg.height) == (WIDTH, HEIGHT)
            if conn.msgtype == IMAGE:
                assert (msg.encoding, msg.step, msg.is_bigendian) == ("bgr8", 3 * WIDTH, 0)
                expected = cv2.imread(str(seq.files[cam][k]))
                np.testing.assert_array_equal(msg.data.reshape(HEIGHT, WIDTH, 3), expected)
            else:
                kmat, d, _ = cal.cameras[cam].plumb_bob()
                assert msg.distortion_model == "plumb_bob"
                np.testing.assert_array_equal(msg.k, kmat.ravel())
                np.testing.assert_array_equal(msg.d, d)
                np.testing.assert_array_equal(msg.r, np.eye(3).ravel())
                np.testing.assert_array_equal(
                    msg.p.reshape(3, 4), np.hstack([kmat, np.zeros((3, 1))])
                )
            seen[conn.topic].append(log_time)
    assert all(len(v) == FRAMES for v in seen.values())

    meta = yaml.safe_load((tmp_path / "bag" / "metadata.yaml").read_text())[
        "rosbag2_bagfile_information"
    ]
    assert meta["version"] == 9 and meta["storage_identifier"] == storage
    for entry in meta["topics_with_message_count"]:
        (qos,) = entry["topic_metadata"]["offered_qos_profiles"]
        assert (qos["reliability"], qos["durability"], qos["history"], qos["depth"]) == (
            "reliable",
            "volatile",
            "keep_last",
            10,
        )
        assert qos["deadline"] == {"sec": 9223372036, "nsec": 854775807}


def test_opencv_camera_info_is_exact(mobo):
    _, cal = mobo
    cam = cal.cameras["vr05_7"]
    info = camera_info_fields(cam)
    np.testing.assert_array_equal(info["k"].reshape(3, 3), cam.k)
    np.testing.assert_array_equal(info["d"], cam.d)
    assert (info["width"], info["height"], info["distortion_model"]) == (
        WIDTH,
        HEIGHT,
        "plumb_bob",
    )


def test_prefix_start_offset_fps_and_frame_subset(mobo, tmp_path):
    seq, cal = mobo
    start = 1_700_000_000_123_456_789
    summary = write_mobo_bag(
        seq, cal, tmp_path / "bag", fps=25.0, topic_prefix="mobo/", start_ns=start, frames=[3, 1]
    )
    assert summary.frames == 2 and summary.start_ns == stamp(1, 25.0, start)
    with BagReader(tmp_path / "bag") as bag:
        assert bag.image_topics == [f"/mobo/{c}/image_raw" for c in CAMERAS]
        stamps = sorted({m.log_time_ns for m in bag.messages()})
        assert stamps == [stamp(1, 25.0, start), stamp(3, 25.0, start)]
        first = next(bag.messages(["/mobo/vr07_7/image_raw"]))
        np.testing.assert_array_equal(
            first.message().data.reshape(HEIGHT, WIDTH, 3), cv2.imread(str(seq.files["vr07_7"][1]))
        )


@pytest.mark.parametrize("storage", ["sqlite3", "mcap"])
def test_bag_reader(mobo, tmp_path, storage):
    seq, cal = mobo
    write_mobo_bag(seq, cal, tmp_path / "bag", storage=storage, start_ns=5 * 10**9)
    with BagReader(tmp_path / "bag") as bag:
        assert bag.image_topics == [f"/{c}/image_raw" for c in CAMERAS]
        assert bag.camera_info_topics == [f"/{c}/camera_info" for c in CAMERAS]
        assert bag.message_count == 2 * len(CAMERAS) * FRAMES
        assert (bag.start_ns, bag.end_ns) == (5 * 10**9, stamp(FRAMES - 1, start=5 * 10**9))
        assert bag.duration_ns == stamp(FRAMES - 1)
        topic = bag.topics["/vr03_7/image_raw"]
        assert (topic.msgtype, topic.message_count) == (IMAGE, FRAMES)
        assert topic.offered_qos == (RECORDED_QOS,)
        assert topic.playback_qos().__dict__ == {
            "reliability": "reliable",
            "durability": "volatile",
            "depth": 10,
        }
        messages = list(bag.messages())
        times = [m.log_time_ns for m in messages]
        assert times == sorted(times) and len(messages) == bag.message_count
        for m in messages:
            assert isinstance(m.data, bytes)
            assert m.header_stamp_ns() == m.log_time_ns == stamp_to_ns(m.message().header.stamp)
        infos = list(
            bag.messages(
                ["/vr05_7/camera_info"],
                start_ns=stamp(1, start=5 * 10**9),
                stop_ns=stamp(3, start=5 * 10**9),
            )
        )
        assert [m.log_time_ns for m in infos] == [stamp(k, start=5 * 10**9) for k in (1, 2)]
        assert infos[0].message().header.frame_id == optical_frame("vr05_7")
        assert list(bag.messages([])) == []
        with pytest.raises(InputError, match="no topic /nope in the bag"):
            bag.messages(["/nope"])


def test_bare_mcap_file_opens(mobo, tmp_path):
    seq, cal = mobo
    write_mobo_bag(seq, cal, tmp_path / "bag", storage="mcap")
    (mcap,) = (tmp_path / "bag").glob("*.mcap")
    with BagReader(mcap) as bag:
        assert bag.image_topics == [f"/{c}/image_raw" for c in CAMERAS]
        assert len(list(bag.messages())) == 2 * len(CAMERAS) * FRAMES


def test_a_foreign_recording(tmp_path):
    """A bag as a robot records it.

    A bag as a robot records it: format 8, history unknown / depth 0, compressed
    images, a best-effort publisher next to a reliable one, a topic without header.
    """
    store = typestore()
    T = store.types
    unknown = lambda rel: Qos(  # noqa: E731
        QosHistory.UNKNOWN,
        0,
        rel,
        QosDurability.VOLATILE,
        INFINITE,
        INFINITE,
        QosLiveliness.AUTOMATIC,
        INFINITE,
        False,
    )
    png = np.frombuffer(cv2.imencode(".png", np.zeros((4, 4, 3), np.uint8))[1].tobytes(), np.uint8)
    with Writer(tmp_path / "robot", version=8, storage_plugin=StoragePlugin.SQLITE3) as w:
        cam = w.add_connection(
            "/cam/image_raw/compressed",
            COMPRESSED_IMAGE,
            typestore=store,
            offered_qos_profiles=[
                unknown(QosReliability.RELIABLE),
                unknown(QosReliability.BEST_EFFORT),
            ],
        )
        text = w.add_connection("/chatter", "std_msgs/msg/String", typestore=store)
        for i, t in enumerate([30, 10, 20]):
            header = T["std_msgs/msg/Header"](
                stamp=T["builtin_interfaces/msg/Time"](sec=7, nanosec=i), frame_id="cam"
            )
            w.write(
                cam,
                t,
                store.serialize_cdr(
                    T[COMPRESSED_IMAGE](header=header, format="png", data=png), COMPRESSED_IMAGE
                ),
            )
        w.write(
            text,
            15,
            store.serialize_cdr(T["std_msgs/msg/String"](data="hi"), "std_msgs/msg/String"),
        )
    with BagReader(tmp_path / "robot") as bag:
        assert bag.image_topics == ["/cam/image_raw/compressed"] and bag.camera_info_topics == []
        qos = bag.topics["/cam/image_raw/compressed"].playback_qos()
        assert (qos.reliability, qos.durability, qos.depth) == ("best_effort", "volatile", 10)
        messages = list(bag.messages())
        assert [m.log_time_ns for m in messages] == [10, 15, 20, 30]
        assert [m.header_stamp_ns() for m in messages if m.topic != "/chatter"] == [
            7 * 10**9 + 1,
            7 * 10**9 + 2,
            7 * 10**9,
        ]
        with pytest.raises(ValueError, match="no std_msgs/Header"):
            messages[1].header_stamp_ns()
        assert messages[1].message().data == "hi"


def test_playback_qos_rule():
    def offer(rel, dur, history=QosHistory.KEEP_LAST, depth=5):
        return Qos(
            history, depth, rel, dur, INFINITE, INFINITE, QosLiveliness.AUTOMATIC, INFINITE, False
        )

    latched = BagTopic(
        "/t",
        IMAGE,
        1,
        (
            offer(QosReliability.RELIABLE, QosDurability.TRANSIENT_LOCAL),
            offer(QosReliability.RELIABLE, QosDurability.TRANSIENT_LOCAL, depth=1),
        ),
    )
    assert latched.playback_qos().__dict__ == {
        "reliability": "reliable",
        "durability": "transient_local",
        "depth": 5,
    }
    assert BagTopic("/t", IMAGE, 1, ()).playback_qos(3).__dict__ == {
        "reliability": "reliable",
        "durability": "volatile",
        "depth": 3,
    }


def test_header_stamp_from_cdr_bytes():
    store = typestore()
    T = store.types
    msg = T[CAMERA_INFO](
        header=T["std_msgs/msg/Header"](
            stamp=T["builtin_interfaces/msg/Time"](sec=12, nanosec=345), frame_id="x"
        ),
        **camera_info_fields(tsai_camera(width=8, height=6)),
        roi=T["sensor_msgs/msg/RegionOfInterest"](0, 0, 0, 0, False),
    )
    assert header_stamp_ns(bytes(store.serialize_cdr(msg, CAMERA_INFO))) == 12 * 10**9 + 345
    big_endian = b"\x00\x00\x00\x00" + struct.pack(">iI", 3, 9) + b"\x00" * 8
    assert header_stamp_ns(big_endian) == 3 * 10**9 + 9
    with pytest.raises(ValueError, match="too short"):
        header_stamp_ns(b"\x00\x01\x00\x00")
    assert ns_to_stamp(12 * 10**9 + 345) == (12, 345)


def test_reader_errors(tmp_path):
    with pytest.raises(InputError, match=f"^{tmp_path / 'missing'}: no such bag$"):
        BagReader(tmp_path / "missing")
    (tmp_path / "dir").mkdir()
    with pytest.raises(InputError, match=r"dir: not a rosbag2 bag \(no metadata.yaml\)$"):
        BagReader(tmp_path / "dir")
    (tmp_path / "notes.txt").write_text("hello")
    with pytest.raises(InputError, match=r"notes.txt: not a rosbag2 bag \("):
        BagReader(tmp_path / "notes.txt")
    (tmp_path / "fake.db3").write_text("not sqlite")
    with pytest.raises(InputError, match=r"fake.db3: not a rosbag2 bag \("):
        BagReader(tmp_path / "fake.db3")
    (tmp_path / "broken").mkdir()
    (tmp_path / "broken" / "metadata.yaml").write_text(
        "rosbag2_bagfile_information: {version: 9}\n"
    )
    with pytest.raises(InputError, match=r"broken: not a rosbag2 bag \(") as err:
        BagReader(tmp_path / "broken")
    assert "\n" not in str(err.value)
    (tmp_path / "old.bag").write_text("")
    with pytest.raises(InputError, match="ROS 1"):
        BagReader(tmp_path / "old.bag")


def test_damage_found_while_reading_is_an_input_error(mobo, tmp_path, monkeypatch):
    seq, cal = mobo
    write_mobo_bag(seq, cal, tmp_path / "bag")

    def damaged(*args, **kwargs):
        yield from ()
        raise sqlite3.DatabaseError("database disk image is malformed\nmore detail")

    with BagReader(tmp_path / "bag") as bag:
        monkeypatch.setattr(bag._reader, "messages", damaged)
        with pytest.raises(
            InputError, match=r"bag: damaged bag \(database disk image is malformed\)$"
        ):
            list(bag.messages())


def test_writer_refuses_bad_inputs(mobo, tmp_path):
    seq, cal = mobo
    out = tmp_path / "bag"
    write_mobo_bag(seq, cal, out, frames=[0])
    with pytest.raises(InputError, match="bag: already exists"):
        write_mobo_bag(seq, cal, out)
    assert write_mobo_bag(seq, cal, out, overwrite=True).frames == FRAMES
    (tmp_path / "precious").mkdir()
    with pytest.raises(InputError, match="precious: exists and is not a rosbag2 bag"):
        write_mobo_bag(seq, cal, tmp_path / "precious", overwrite=True)
    assert (tmp_path / "precious").is_dir()
    for kwargs, match in [
        ({"storage": "bag1"}, "storage 'bag1': unknown"),
        ({"fps": 0.0}, "fps: must be a positive number"),
        ({"fps": float("nan")}, "fps: must be a positive number"),
        ({"start_ns": -1}, "start_ns: must be an integer >= 0"),
        ({"start_ns": 2**31 * 10**9}, "start_ns: .* int32 seconds"),
        ({"frames": [4]}, "frames: frame 4 out of range .*it has 4, 0..3"),
        ({"frames": []}, "frames: no frame selected"),
        ({"topic_prefix": "/2d"}, "topic_prefix '/2d': '2d' is not a valid ROS name"),
    ]:
        with pytest.raises(InputError, match=match):
            write_mobo_bag(seq, cal, tmp_path / "new", **kwargs)
        assert not (tmp_path / "new").exists()
    partial = Calibration("world", {c: cal.cameras[c] for c in CAMERAS[:2]})
    with pytest.raises(InputError, match="calibration has no camera vr07_7"):
        write_mobo_bag(seq, partial, tmp_path / "new")


def test_image_of_the_wrong_size_leaves_no_partial_bag(mobo, tmp_path):
    seq, cal = mobo
    bad = seq.files["vr05_7"][2]
    cv2.imwrite(str(bad), np.zeros((HEIGHT + 2, WIDTH, 3), np.uint8))
    with pytest.raises(
        InputError, match=f"{bad.name}: image is 64x50 but camera 'vr05_7' is calibrated for 64x48"
    ):
        write_mobo_bag(seq, cal, tmp_path / "bag")
    assert not (tmp_path / "bag").exists()


@pytest.mark.parametrize("storage", ["sqlite3", "mcap"])
def test_overwrite_removes_only_the_bags_files(mobo, tmp_path, storage):
    seq, cal = mobo
    out = tmp_path / "bag"
    write_mobo_bag(seq, cal, out, frames=[0], storage=storage)
    notes = out / "notes.txt"
    notes.write_text("my notes\n")
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    with pytest.raises(
        InputError,
        match=r"bag: holds files that are not the bag's \(notes.txt\); not replacing it",
    ):
        write_mobo_bag(seq, cal, out, overwrite=True, storage=storage)
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before  # nothing touched
    notes.unlink()
    assert write_mobo_bag(seq, cal, out, overwrite=True, storage=storage).frames == FRAMES


def test_a_directory_with_only_a_metadata_yaml_and_other_files_is_left_alone(mobo, tmp_path):
    seq, cal = mobo
    d = tmp_path / "work"
    d.mkdir()
    (d / "metadata.yaml").write_text("mine: true\n")
    (d / "thesis.tex").write_text("chapter 1\n")
    with pytest.raises(InputError, match="thesis.tex"):
        write_mobo_bag(seq, cal, d, overwrite=True)
    assert (d / "thesis.tex").read_text() == "chapter 1\n" and (
        d / "metadata.yaml"
    ).read_text() == "mine: true\n"


def test_a_bag_in_a_missing_directory_is_refused_at_start(mobo, tmp_path):
    seq, cal = mobo
    with pytest.raises(InputError, match="does not exist"):
        write_mobo_bag(seq, cal, tmp_path / "no" / "such" / "bag")


def test_bags_that_cannot_feed_the_cameras_are_refused_naming_the_topic(mobo, tmp_path):
    from body_tracker.bag import check_camera_topics

    seq, cal = mobo
    write_mobo_bag(seq, cal, tmp_path / "bag", frames=[0])
    with BagReader(tmp_path / "bag") as bag:
        check_camera_topics(bag, CAMERAS)
        check_camera_topics(bag)
        with pytest.raises(
            InputError, match=r"no topic /left/image_raw for camera 'left'.*/vr03_7/image_raw"
        ):
            check_camera_topics(bag, ["left"])
        with pytest.raises(InputError, match="no topic /robot/vr03_7/image_raw"):
            check_camera_topics(bag, CAMERAS, "robot")
    store = typestore()
    with Writer(tmp_path / "wrong", version=9, storage_plugin=StoragePlugin.SQLITE3) as w:
        c = w.add_connection("/vr03_7/image_raw", "std_msgs/msg/String", typestore=store)
        w.write(
            c,
            1,
            store.serialize_cdr(
                store.types["std_msgs/msg/String"](data="hi"), "std_msgs/msg/String"
            ),
        )
    with BagReader(tmp_path / "wrong") as bag:
        with pytest.raises(
            InputError,
            match="topic /vr03_7/image_raw carries std_msgs/msg/String, expected "
            "sensor_msgs/msg/Image",
        ):
            check_camera_topics(bag)
