# SPDX-License-Identifier: BSD-3-Clause
"""Image message <-> numpy conversion on plain objects, rclpy-like and rosbags messages."""

import array
from types import SimpleNamespace

import cv2
import numpy as np
import pytest
from rosbags.typesys import Stores, get_typestore

from body_tracker.imagemsg import ENCODINGS, bgr_to_image_fields, image_to_bgr


@pytest.fixture
def bgr(rng):
    return rng.integers(0, 256, size=(5, 7, 3), dtype=np.uint8)


def message(**fields):
    return SimpleNamespace(**fields)


@pytest.mark.parametrize("encoding", list(ENCODINGS))
def test_round_trip_every_encoding(bgr, encoding):
    fields = bgr_to_image_fields(bgr, encoding)
    channels = ENCODINGS[encoding][0]
    assert fields["encoding"] == encoding and fields["is_bigendian"] == 0
    assert (fields["height"], fields["width"], fields["step"]) == (5, 7, 7 * channels)
    assert isinstance(fields["data"], bytes) and len(fields["data"]) == 5 * 7 * channels
    back = image_to_bgr(message(**fields))
    expected = (
        cv2.cvtColor(cv2.cvtColor(bgr, cv2.COLOR_BGR2GRAY), cv2.COLOR_GRAY2BGR)
        if encoding == "mono8"
        else bgr
    )
    np.testing.assert_array_equal(back, expected)


def test_channel_order_is_interpreted():
    red = {
        "rgb8": [255, 0, 0],
        "bgr8": [0, 0, 255],
        "rgba8": [255, 0, 0, 7],
        "bgra8": [0, 0, 255, 7],
    }
    for encoding, pixel in red.items():
        img = image_to_bgr(
            message(height=1, width=1, encoding=encoding, step=len(pixel), data=pixel)
        )
        assert img.tolist() == [[[0, 0, 255]]], encoding
    gray = image_to_bgr(message(height=1, width=2, encoding="mono8", step=2, data=b"\x10\x20"))
    assert gray.tolist() == [[[16, 16, 16], [32, 32, 32]]]


def test_any_data_container_and_row_padding(bgr):
    packed = bgr.tobytes()
    padded = b"".join(packed[r * 21 : (r + 1) * 21] + b"\xee" * 3 for r in range(5))  # step 24
    for data in (
        padded,
        bytearray(padded),
        array.array("B", padded),
        np.frombuffer(padded, np.uint8),
        memoryview(padded),
        list(padded),
    ):
        img = image_to_bgr(message(height=5, width=7, encoding="bgr8", step=24, data=data))
        np.testing.assert_array_equal(img, bgr)


def test_output_is_a_writable_copy(bgr):
    data = array.array("B", bgr.tobytes())  # what an rclpy message holds
    msg = message(height=5, width=7, encoding="bgr8", step=21, data=data)
    img = image_to_bgr(msg)
    assert img.flags.c_contiguous and img.flags.writeable and img.shape == (5, 7, 3)
    img[:] = 0
    assert bytes(data) == bgr.tobytes()


def test_rosbags_message_round_trip(bgr):
    store = get_typestore(Stores.ROS2_KILTED)
    Image = store.types["sensor_msgs/msg/Image"]
    Header = store.types["std_msgs/msg/Header"]
    Time = store.types["builtin_interfaces/msg/Time"]
    fields = bgr_to_image_fields(bgr, "rgb8")
    fields["data"] = np.frombuffer(fields["data"], np.uint8)
    msg = Image(header=Header(stamp=Time(sec=3, nanosec=4), frame_id="cam"), **fields)
    raw = bytes(store.serialize_cdr(msg, "sensor_msgs/msg/Image"))
    np.testing.assert_array_equal(
        image_to_bgr(store.deserialize_cdr(raw, "sensor_msgs/msg/Image")), bgr
    )


@pytest.mark.parametrize(
    "change, match",
    [
        ({"encoding": "yuv422"}, "unsupported image encoding 'yuv422'"),
        ({"encoding": "16UC1"}, "unsupported image encoding"),
        ({"data": bytes(104)}, "truncated: 104 bytes, expected step \\* height = 105"),
        ({"data": bytes(106)}, "too long: 106 bytes"),
        ({"step": 20}, "step 20 is less than width \\* channels = 21"),
        ({"height": 0, "data": b""}, "empty image \\(7x0\\)"),
    ],
)
def test_bad_messages_say_what_is_wrong(change, match):
    fields = {"height": 5, "width": 7, "encoding": "bgr8", "step": 21, "data": bytes(105)}
    fields.update(change)
    with pytest.raises(ValueError, match=match):
        image_to_bgr(message(**fields))


def test_bad_images_are_refused(bgr):
    for image in (bgr.astype(np.float32), bgr[:, :, 0], np.zeros((0, 4, 3), np.uint8)):
        with pytest.raises(ValueError, match="expected a non-empty"):
            bgr_to_image_fields(image)
    with pytest.raises(ValueError, match="unsupported image encoding 'jpeg'"):
        bgr_to_image_fields(bgr, "jpeg")
