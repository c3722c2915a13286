# SPDX-License-Identifier: BSD-3-Clause
"""sensor_msgs/Image and CompressedImage <-> numpy BGR images, without ROS or cv_bridge.

The functions read plain attributes and return plain fields, so rclpy messages,
rosbags messages and any object with the same fields work alike:

- :func:`image_to_bgr` reads ``height``, ``width``, ``encoding``, ``step`` and ``data``
  (bytes, bytearray, array.array, numpy array, memoryview or a list of ints);
- :func:`bgr_to_image_fields` returns those fields (plus ``is_bigendian``) as a dict
  for ``Image(header=..., **fields)``.  Its ``data`` is ``bytes``: rclpy turns bytes
  into its ``array.array('B')`` with one copy (a numpy array would be converted element
  by element), and rosbags, which wants a numpy array, takes
  ``np.frombuffer(fields["data"], np.uint8)``.

Only 8-bit encodings are handled (byte order does not matter for them, so
``is_bigendian`` is ignored on input).  Every image comes out as a new, writable,
C-contiguous ``(height, width, 3)`` uint8 BGR array, the layout OpenCV and the
tracker use.  A message that does not hold what it claims raises ``ValueError``
saying what is wrong; a node logs it (once per topic) and drops the message.
"""

from __future__ import annotations

import cv2
import numpy as np

#: encoding -> (channels, cv2 conversion to BGR or None, cv2 conversion from BGR or None)
ENCODINGS = {
    "bgr8": (3, None, None),
    "rgb8": (3, cv2.COLOR_RGB2BGR, cv2.COLOR_BGR2RGB),
    "mono8": (1, cv2.COLOR_GRAY2BGR, cv2.COLOR_BGR2GRAY),
    "bgra8": (4, cv2.COLOR_BGRA2BGR, cv2.COLOR_BGR2BGRA),
    "rgba8": (4, cv2.COLOR_RGBA2BGR, cv2.COLOR_BGR2RGBA),
}


def _supported() -> str:
    return ", ".join(ENCODINGS)


class ImageError(ValueError):
    """An Image message that cannot be decoded.

    ``kind`` says what is wrong with it (encoding, layout or data), so a node can report
    each kind once per topic.
    """

    def __init__(self, kind: str, message: str):
        super().__init__(message)
        self.kind = kind


def _bytes_of(data) -> np.ndarray:
    """The message's data as a flat uint8 array (no copy for buffer objects)."""
    if isinstance(data, (list, tuple)):
        return np.asarray(data, dtype=np.uint8)
    return np.frombuffer(data, dtype=np.uint8)


def image_to_bgr(msg) -> np.ndarray:
    """A sensor_msgs/Image (any object with its fields) as a BGR uint8 image."""
    encoding = str(msg.encoding)
    if encoding not in ENCODINGS:
        raise ImageError(
            "encoding", f"unsupported image encoding {encoding!r} (supported: {_supported()})"
        )
    channels, to_bgr, _ = ENCODINGS[encoding]
    height, width, step = int(msg.height), int(msg.width), int(msg.step)
    if height <= 0 or width <= 0:
        raise ImageError("layout", f"empty image ({width}x{height})")
    row = width * channels
    if step < row:
        raise ImageError(
            "layout", f"step {step} is less than width * channels = {row} ({encoding})"
        )
    data = _bytes_of(msg.data)
    expected = step * height
    if data.size < expected:
        raise ImageError(
            "data", f"image data truncated: {data.size} bytes, expected step * height = {expected}"
        )
    if data.size > expected:
        raise ImageError(
            "data", f"image data too long: {data.size} bytes, expected step * height = {expected}"
        )
    pixels = data.reshape(height, step)[:, :row].reshape(height, width, channels)
    if to_bgr is None:
        return pixels.copy()  # C-contiguous, writable, independent of the message
    return cv2.cvtColor(np.ascontiguousarray(pixels), to_bgr)


def bgr_to_image_fields(image: np.ndarray, encoding: str = "bgr8") -> dict:
    """The sensor_msgs/Image fields (all but ``header``) of a BGR uint8 image.

    The image is stored in ``encoding`` (converted from BGR), rows packed
    (``step = width * channels``).
    """
    if encoding not in ENCODINGS:
        raise ValueError(f"unsupported image encoding {encoding!r} (supported: {_supported()})")
    image = np.asarray(image)
    if image.dtype != np.uint8 or image.ndim != 3 or image.shape[2] != 3 or image.size == 0:
        raise ValueError(
            f"expected a non-empty (height, width, 3) uint8 BGR image, "
            f"not {image.dtype} of shape {image.shape}"
        )
    channels, _, from_bgr = ENCODINGS[encoding]
    out = image if from_bgr is None else cv2.cvtColor(image, from_bgr)
    height, width = image.shape[:2]
    return {
        "height": height,
        "width": width,
        "encoding": encoding,
        "is_bigendian": 0,
        "step": width * channels,
        "data": np.ascontiguousarray(out).tobytes(),
    }
