"""The calibration parameter file (../shared/spec/formats.md §2).

An ordinary ROS 2 parameters YAML file holding every camera; the offline tools read it
here and the nodes get the same values through ``--ros-args --params-file``.  Loading
checks every key, so a bad file fails with one line naming the file, the camera and
the key, never later inside the tracker.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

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
            raise InputError(f"calibration has no camera {', '.join(missing)} "
                             f"(it has {', '.join(self.cameras) or 'none'})")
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
    raise InputError(f"{path}: no 'ros__parameters' section (expected '/**: ros__parameters: ...')")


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
        raise InputError(f"{where}: '{key}' must be a list of {' or '.join(map(str, sizes))} numbers")
    out = [_number(where, {key: v}, key) for v in value]
    return np.array(out)


def camera_from_parameters(name: str, table, where: str) -> Camera:
    """One camera from its parameter mapping (as in the file, or from node parameters)."""
    if not isinstance(table, dict):
        raise InputError(f"{where}: camera '{name}' has no parameters")
    where = f"{where}: camera '{name}'"
    width = int(_number(where, table, "image_width", positive=True))
    height = int(_number(where, table, "image_height", positive=True))
    model = table.get("model")
    if model == "tsai":
        t = table.get("tsai")
        if not isinstance(t, dict):
            raise InputError(f"{where}: missing key 'tsai'")
        sub = f"{where} tsai"
        positive = {"f", "dx", "dy", "dpx", "dpy", "sx", "ncx", "nfx"}
        p = {k: _number(sub, t, k, positive=k in positive) for k in TsaiCamera.PARAMS}
        return TsaiCamera(name, width, height, **p)
    if model == "opencv":
        o = table.get("opencv")
        if not isinstance(o, dict):
            raise InputError(f"{where}: missing key 'opencv'")
        sub = f"{where} opencv"
        k = _vector(sub, o, "k", (9,))
        if k[0] <= 0 or k[4] <= 0:
            raise InputError(f"{sub}: focal lengths k[0], k[4] must be positive")
        d = _vector(sub, o, "d", (4, 5, 8))
        return OpenCVCamera(name, width, height, k.reshape(3, 3), d,
                            _vector(sub, o, "rvec", (3,)), _vector(sub, o, "tvec", (3,)))
    if model is None:
        raise InputError(f"{where}: missing key 'model'")
    raise InputError(f"{where}: unknown model {model!r} (expected tsai or opencv)")


def calibration_from_parameters(params: dict, where: str) -> Calibration:
    names = params.get("cameras")
    if not isinstance(names, list) or not names or not all(isinstance(n, str) for n in names):
        raise InputError(f"{where}: 'cameras' must be a non-empty list of camera names")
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
    params = {"world_frame": calibration.world_frame, "cameras": list(calibration.cameras)}
    for name, cam in calibration.cameras.items():
        params[name] = _camera_parameters(cam)
    doc = {"/**": {"ros__parameters": params}}
    Path(path).write_text(yaml.dump(doc, Dumper=_Dumper, sort_keys=False, default_flow_style=None))
