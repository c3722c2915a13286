# SPDX-License-Identifier: BSD-3-Clause
"""The calibration parameter file (docs/formats.md §2).

An ordinary ROS 2 parameters YAML file holding every camera; the offline tools read it
here and the nodes get the same values through ``--ros-args --params-file``.  Loading
checks every key, so a bad file fails with one line naming the file, the camera and
the key, never later inside the tracker.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from .camera import Camera, OpenCVCamera, TsaiCamera
from .errors import InputError


@dataclass
class Calibration:
    world_frame: str
    cameras: dict  # name -> Camera, in the file's order

    def select(self, names) -> list[Camera]:
        missing = [n for n in names if n not in self.cameras]
        if missing:
            raise InputError(
                f"calibration has no camera {', '.join(missing)} "
                f"(it has {', '.join(self.cameras) or 'none'})"
            )
        return [self.cameras[n] for n in names]


def parameters_from_file(path) -> dict:
    """The ``ros__parameters`` mapping of a ROS 2 params file (first node entry)."""
    path = Path(path)
    try:
        text = path.read_text()
    except FileNotFoundError:
        raise InputError(f"{path}: calibration file does not exist") from None
    except OSError as e:
        raise InputError(f"{path}: cannot read calibration file ({e.strerror})") from None
    try:
        doc = yaml.safe_load(text)
    except yaml.YAMLError as e:
        raise InputError(f"{path}: not valid YAML ({str(e).splitlines()[0]})") from None
    if not isinstance(doc, dict):
        raise InputError(f"{path}: expected a ROS 2 parameters file (a mapping of node names)")
    for entry in doc.values():
        if isinstance(entry, dict) and isinstance(entry.get("ros__parameters"), dict):
            return entry["ros__parameters"]
    raise InputError(
        f"{path}: no 'ros__parameters' section (expected '/**: ros__parameters: ...')"
    )


def _number(where: str, table: dict, key: str, positive: bool = False) -> float:
    if key not in table:
        raise InputError(f"{where}: missing key '{key}'")
    value = table[key]
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise InputError(f"{where}: '{key}' must be a number, not {value!r}")
    value = float(value)
    if not math.isfinite(value):
        raise InputError(f"{where}: '{key}' is not finite ({value})")
    if positive and value <= 0:
        raise InputError(f"{where}: '{key}' must be positive, not {value}")
    return value


def _vector(where: str, table: dict, key: str, sizes) -> np.ndarray:
    if key not in table:
        raise InputError(f"{where}: missing key '{key}'")
    value = table[key]
    if not isinstance(value, (list, tuple)) or len(value) not in sizes:
        raise InputError(
            f"{where}: '{key}' must be a list of {' or '.join(map(str, sizes))} numbers"
        )
    out = [_number(where, {key: v}, key) for v in value]
    return np.array(out)


# Sanity bounds: values outside them are typing or unit slips, not cameras.
MAX_IMAGE_SIDE = 100_000  # pixels
MAX_FOCAL_PIXELS = 1e6  # a 1 m telescope lens on 1 um pixels
MAX_ROTATION = 100.0  # radians: a rotation vector or Euler angle beyond this is no angle
MAX_CAMERA_DISTANCE = 1e4  # metres from the world origin
#: The scene's origin region (metres, z up): the world origin and the corners of a 2 m
#: x 2 m x 2 m box standing on it.  A camera must see at least one of them in front of it.
SCENE_POINTS = np.array(
    [[0.0, 0.0, 0.0]] + [[x, y, z] for x in (-1.0, 1.0) for y in (-1.0, 1.0) for z in (0.0, 2.0)]
)


def _image_size(where: str, table: dict, key: str) -> int:
    value = _number(where, table, key, positive=True)
    if value != int(value) or value > MAX_IMAGE_SIDE:
        raise InputError(
            f"{where}: '{key}' must be a whole number of pixels (1..{MAX_IMAGE_SIDE}), "
            f"not {value:g}"
        )
    return int(value)


def _check_principal_point(
    where: str, cx: float, cy: float, width: int, height: int, what: str
) -> None:
    if not (-width <= cx <= 2 * width and -height <= cy <= 2 * height):
        raise InputError(
            f"{where}: principal point {what} ({cx:g}, {cy:g}) lies far outside the "
            f"{width}x{height} image"
        )


def _check_rotation(where: str, values, keys: str) -> None:
    if np.linalg.norm(values) > MAX_ROTATION:
        raise InputError(
            f"{where}: {keys} is not a rotation in radians (norm "
            f"{np.linalg.norm(values):.3g} > {MAX_ROTATION:g})"
        )


def check_camera_pose(cam: Camera, where: str) -> None:
    """Check that the camera can see the scene.

    The camera stands within MAX_CAMERA_DISTANCE of the world origin and looks at
    the scene: some point of SCENE_POINTS lies in front of it (a camera behind the scene,
    or a world -> camera transform given inverted, sees none of them).
    """
    centre = np.asarray(cam.center, dtype=float)
    if not np.all(np.isfinite(centre)) or np.linalg.norm(centre) > MAX_CAMERA_DISTANCE:
        raise InputError(
            f"{where}: the camera stands {np.linalg.norm(centre):.3g} m from the world origin "
            f"(more than {MAX_CAMERA_DISTANCE:g} m: translation in the wrong unit?)"
        )
    if not np.any(cam.depth(SCENE_POINTS) > 0):
        raise InputError(
            f"{where}: the camera faces away from the scene (the world origin and the 2 m box "
            "around it are all behind it: rotation or translation inverted?)"
        )


def _seen(cam: Camera, points) -> bool:
    """Whether any of ``points`` (N, 3; NaN rows ignored) lies in front of ``cam`` and in view."""
    p = np.asarray(points, dtype=float).reshape(-1, 3)
    p = p[np.all(np.isfinite(p), axis=1)]
    if not len(p):
        return True
    with np.errstate(all="ignore"):
        pixels = cam.project(p)
    front = cam.depth(p) > 0
    return bool(np.any(front & np.all(np.isfinite(pixels), axis=-1) & cam.in_image(pixels)))


def scene_warnings(cameras) -> list[str]:
    """One line per camera that sees none of the scene's origin region (SCENE_POINTS).

    Where no initial pose is known (``auto``) this is the only check that a camera looks
    at the working volume; it warns, not refuses, since a calibration's origin may lie
    outside the capture volume (a corner of the room).
    """
    return [
        f"camera '{cam.name}': none of the world origin and the 2 m box around it is in "
        f"its {cam.width}x{cam.height} image (calibration wrong, or the scene elsewhere?)"
        for cam in cameras
        if not _seen(cam, SCENE_POINTS)
    ]


def check_pose_in_views(cameras, joints, where: str) -> None:
    """Refuse an initial pose that some camera does not see at all.

    Refuse, naming ``where`` and the camera, when no known joint of ``joints`` (15, 3)
    projects inside a camera's image (a camera at tz = 0 beside the person, a
    distortion or pose that sends the person out of view): the tracker could not use
    that camera, and the calibration or the pose is wrong.
    """
    for cam in cameras:
        if not _seen(cam, joints):
            raise InputError(
                f"{where}: camera '{cam.name}' sees none of its joints (each is behind the "
                f"camera or outside its {cam.width}x{cam.height} image): is the calibration "
                "or the pose wrong?"
            )


def camera_from_parameters(name: str, table, where: str) -> Camera:
    """One camera from its parameter mapping (as in the file, or from node parameters).

    Besides presence, type and finiteness of every key: whole-number image sizes,
    positive and plausible focal lengths, a principal point near the image, rotations
    in radians, a distortion that is a lens's over the image (monotonic, invertible,
    no more than a factor of ten: :meth:`body_tracker.camera.Camera.distortion_problem`),
    and a camera near the world origin that faces it (:func:`check_camera_pose`).
    """
    if not isinstance(table, dict):
        raise InputError(f"{where}: camera '{name}' has no parameters")
    where = f"{where}: camera '{name}'"
    width = _image_size(where, table, "image_width")
    height = _image_size(where, table, "image_height")
    cam = _camera(name, table, where, width, height)
    problem = cam.distortion_problem()
    if problem:
        raise InputError(f"{where}: {problem}")
    check_camera_pose(cam, where)
    return cam


def _camera(name: str, table: dict, where: str, width: int, height: int) -> Camera:
    model = table.get("model")
    if model == "tsai":
        t = table.get("tsai")
        if not isinstance(t, dict):
            raise InputError(f"{where}: missing key 'tsai'")
        sub = f"{where} tsai"
        positive = {"f", "dx", "dy", "dpx", "dpy", "sx", "ncx", "nfx"}
        p = {k: _number(sub, t, k, positive=k in positive) for k in TsaiCamera.PARAMS}
        focal = p["f"] / p["dpx"] * p["sx"]
        if focal > MAX_FOCAL_PIXELS:
            raise InputError(
                f"{sub}: f / dpx = {focal:.3g} pixels is not a plausible focal length"
            )
        _check_principal_point(sub, p["cx"], p["cy"], width, height, "cx, cy")
        _check_rotation(sub, [p["rx"], p["ry"], p["rz"]], "rx, ry, rz")
        return TsaiCamera(name, width, height, **p)
    if model == "opencv":
        o = table.get("opencv")
        if not isinstance(o, dict):
            raise InputError(f"{where}: missing key 'opencv'")
        sub = f"{where} opencv"
        k = _vector(sub, o, "k", (9,))
        if k[0] <= 0 or k[4] <= 0:
            raise InputError(f"{sub}: focal lengths k[0], k[4] must be positive")
        if max(k[0], k[4]) > MAX_FOCAL_PIXELS:
            raise InputError(
                f"{sub}: focal lengths k[0], k[4] ({k[0]:.3g}, {k[4]:.3g}) "
                "are not plausible pixels"
            )
        if k[3] != 0 or k[6] != 0 or k[7] != 0 or k[8] != 1:
            raise InputError(
                f"{sub}: 'k' is not a camera matrix (row-major [fx, s, cx, 0, fy, cy, 0, 0, 1])"
            )
        _check_principal_point(sub, k[2], k[5], width, height, "k[2], k[5]")
        d = _vector(sub, o, "d", (4, 5, 8))
        rvec = _vector(sub, o, "rvec", (3,))
        _check_rotation(sub, rvec, "'rvec'")
        return OpenCVCamera(
            name, width, height, k.reshape(3, 3), d, rvec, _vector(sub, o, "tvec", (3,))
        )
    if model is None:
        raise InputError(f"{where}: missing key 'model'")
    raise InputError(f"{where}: unknown model {model!r} (expected tsai or opencv)")


#: The longest camera name: it is a token of topic names (ROS 2 allows 247 characters in
#: all, and ``/synchronized/<camera>/image_raw`` adds 24) and of directory names.
MAX_CAMERA_NAME = 200


def check_camera_names(names, where: str) -> None:
    """Distinct names, each usable as a ROS parameter and topic name part."""
    seen = set()
    for n in names:
        if n in seen:
            raise InputError(
                f"{where}: 'cameras' names {n!r} twice; camera names must be distinct"
            )
        seen.add(n)
        if (
            not n
            or not all(ch.isascii() and (ch.isalnum() or ch == "_") for ch in n)
            or n[0].isdigit()
        ):
            raise InputError(
                f"{where}: camera name {n!r} must be letters, digits and '_' (not starting "
                "with a digit): it names parameters and topics"
            )
        if len(n) > MAX_CAMERA_NAME:
            raise InputError(
                f"{where}: camera name {n[:20]}... is {len(n)} characters, more than "
                f"{MAX_CAMERA_NAME}: it names topics, which ROS 2 limits to 247 characters"
            )


def calibration_from_parameters(params: dict, where: str) -> Calibration:
    names = params.get("cameras")
    if not isinstance(names, list) or not names or not all(isinstance(n, str) for n in names):
        raise InputError(f"{where}: 'cameras' must be a non-empty list of camera names")
    check_camera_names(names, where)
    cams = {n: camera_from_parameters(n, params.get(n), where) for n in names}
    frame = params.get("world_frame", "world")
    if not isinstance(frame, str) or not frame:
        raise InputError(f"{where}: 'world_frame' must be a non-empty string")
    return Calibration(world_frame=frame, cameras=cams)


def load_calibration(path) -> Calibration:
    return calibration_from_parameters(parameters_from_file(path), str(path))


def _camera_parameters(cam: Camera) -> dict:
    out = {"model": cam.model, "image_width": cam.width, "image_height": cam.height}
    if isinstance(cam, TsaiCamera):
        out["tsai"] = {k: float(cam.params[k]) for k in TsaiCamera.PARAMS}
    elif isinstance(cam, OpenCVCamera):
        out["opencv"] = {
            "k": [float(v) for v in cam.k.ravel()],
            "d": [float(v) for v in cam.d],
            "rvec": [float(v) for v in cam.rvec],
            "tvec": [float(v) for v in cam.translation],
        }
    else:
        raise TypeError(f"cannot write a {type(cam).__name__}")
    return out


class _Dumper(yaml.SafeDumper):
    pass


def _float(dumper, value):
    # ROS reads '1' as an integer: always write a decimal point (formats.md §2)
    text = repr(float(value))
    if "e" in text and "." not in text.split("e")[0]:
        mant, exp = text.split("e")
        text = f"{mant}.0e{exp}"
    return dumper.represent_scalar("tag:yaml.org,2002:float", text)


_Dumper.add_representer(float, _float)


def save_calibration(path, calibration: Calibration) -> None:
    params: dict[str, Any] = {
        "world_frame": calibration.world_frame,
        "cameras": list(calibration.cameras),
    }
    for name, cam in calibration.cameras.items():
        params[name] = _camera_parameters(cam)
    doc = {"/**": {"ros__parameters": params}}
    Path(path).write_text(yaml.dump(doc, Dumper=_Dumper, sort_keys=False, default_flow_style=None))
