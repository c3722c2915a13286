# SPDX-License-Identifier: BSD-3-Clause
"""Real footage in: videos, a Pose2Sim calibration and its keypoints as a MoBo sequence.

The work behind ``body-tracker import``.  Inputs as Pose2Sim (and many capture
systems) leave them:

- one video per camera (anything ``cv2.VideoCapture`` decodes), synchronised: frame k
  of every video is the same instant, unless ``--sync`` says where each starts;
- ``Calib.toml``: per camera a section with ``name``, ``size`` [width, height],
  ``matrix`` (K), ``distortions`` (OpenCV's k1 k2 p1 p2 [k3 ...]), ``rotation``
  (Rodrigues) and ``translation`` (metres), world to camera as ``cv2.projectPoints``
  takes them; other sections (``metadata``) are ignored;
- optionally a ``.trc`` of 3D keypoints (Pose2Sim's triangulation).

Outputs (``OUT``):

- ``OUT/moboJpg/<subject>/<walk>/<camera>/im22_<8 digits>.jpg`` (formats.md §1), one
  directory per camera named as in the toml;
- ``OUT/calibration.yaml`` (formats.md §2, ``model: opencv``, ``cameras:`` in the
  order of the videos);
- with a .trc, ``OUT/joints.csv`` (formats.md §3).

Rules:

- Videos are paired with the toml's cameras by name when every video's file name
  matches one camera (``cam01.mp4`` is ``cam_01``: case, ``_`` and ``-`` ignored),
  otherwise in the order both are given.
- A video a few pixels (at most :data:`MAX_SIZE_MISMATCH`) off its calibration's
  size keeps video pixel (0, 0) at calibration pixel (0, 0) (codecs pad to multiples
  of 8 or 16 on the right and bottom; on the shared capture this convention is the
  one the subject's markers and the tracker agree with) unless ``--offset`` says
  otherwise; frames are padded by replicating the border (or cropped) to the
  calibration's size, so every pixel is where the calibration expects it.  A larger
  mismatch is refused: the video is not the calibrated one.
- ``scale`` resizes the (padded) frames by that factor and scales the intrinsics to
  match, with OpenCV's pixel-centre convention: u' = (u + 0.5) s - 0.5.
  Distortion and extrinsics do not change (distortion acts on normalised
  coordinates).
- The .trc is Y-up (OpenSim's convention); the calibration's world frame is z-up, as
  the tracker needs: a .trc point (X, Y, Z) is the world point (Z, X, Y) (checked on
  the shared capture by reprojection, test/test_import.py).  The i-th data row is
  sequence frame i.  Joints: pelvis is the midpoint of RHip and LHip, thorax is Neck, head is
  Head, the others by name (RKnee is right_knee, ...).  Units ``mm`` are converted
  to metres.
- Synchronisation (``--sync``).  Sequence frame k of camera c is its video frame
  k + s_c.  With keypoints and no ``--sync CAM:N``, the starts s_c are found from the
  keypoints (:mod:`.footage_sync`: the keypoints' moving limbs drawn on each view's
  foreground for shifts of -5..+5 frames), as the frames are imported, and said in
  one notice with each camera's sureness (low ones warned about); a camera that
  started after the keypoints' first row leaves that many rows of the keypoints out
  instead of a negative start.  ``--sync CAM:N`` sets them (a camera not named starts
  at 0), ``--sync off`` keeps every camera at 0, as does an import without
  keypoints: then the videos are taken as in step.  Cameras that are not
  frame-locked (consumer cameras, separate recorders) and keypoints whose first row is
  a later instant than the videos' first frame need it: on the shared capture the
  peer's keypoints fit cam_01, cam_02 and cam_04's video frame r + 1 and cam_03's
  frame r + 2 best for the .trc's row r (``scripts/sync_check.py`` prints the scores;
  docs/experiments/sync.md, *Cameras out of step*).  The sequence ends with the camera
  whose video, from its start, is shortest.
- An ``OUT`` that holds a calibration.yaml (or, with keypoints, a joints.csv) of
  another sequence, or that is the videos' own folder, is refused unless ``--overwrite``
  says to replace them: nothing is written.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
import re
import shutil
import sys
import tomllib

import cv2
import numpy as np

from .body import JOINT_NAMES
from .calibration import Calibration, save_calibration
from .camera import OpenCVCamera
from .errors import InputError
from .footage_sync import SEARCH_ROWS, SHIFTS, UNSURE, Probe, Starts, find_starts
from .joints import write_joints
from .mobo import FRAME_RE, frame_path
from .paths import same_file

MAX_SIZE_MISMATCH = 16  # pixels per axis a video may differ from its calibration
JPEG_QUALITY = 95
MIN_SYNC_ROWS = 30  # keypoint rows the search for the starts needs, at least

# .trc axis mapping: world[i] = trc[TRC_TO_WORLD[i]]  (Y-up trc -> z-up world)
TRC_TO_WORLD = (2, 0, 1)

# our joint -> Pose2Sim marker; pelvis is the midpoint of the hips
TRC_MARKERS = {
    "thorax": "Neck",
    "head": "Head",
    "right_hip": "RHip",
    "right_knee": "RKnee",
    "right_ankle": "RAnkle",
    "left_hip": "LHip",
    "left_knee": "LKnee",
    "left_ankle": "LAnkle",
    "right_shoulder": "RShoulder",
    "right_elbow": "RElbow",
    "right_wrist": "RWrist",
    "left_shoulder": "LShoulder",
    "left_elbow": "LElbow",
    "left_wrist": "LWrist",
}
PELVIS_MARKERS = ("RHip", "LHip")

_NAME_RE = re.compile(r"^[A-Za-z][A-Za-z0-9_]*$")  # a ROS name token and a YAML key


@dataclass
class ImportJob:
    videos: list
    calib: Path
    out: Path
    trc: Path | None = None
    subject: str = "00001"
    walk: str = "trial"
    offsets: dict = field(
        default_factory=dict
    )  # camera name -> (dx, dy): video (0,0) at calibration (dx, dy)
    sync: dict = field(
        default_factory=dict
    )  # camera name -> its video frame that is sequence frame 0 (default 0)
    find_sync: bool = True  # with keypoints and no ``sync``: the starts found from them
    frames: int | None = None  # import at most this many frames
    scale: float = 1.0
    overwrite: bool = False
    notice: Callable[[str], None] | None = None  # one-line notices (default: stderr)


@dataclass
class ImportSummary:
    root: Path
    subject: str
    walk: str
    cameras: list  # names, in video order
    frames: int
    fps: float
    size: list[tuple[int, int]]  # (width, height) of the written frames, per camera
    calibration_path: Path
    joints_path: Path | None
    notices: list
    sync: dict = field(default_factory=dict)  # camera name -> its first video frame
    # how ``sync`` was set: "keypoints" (found), "given" (--sync CAM:N), "off" (--sync off),
    # "no keypoints" (no .trc: taken as in step), "too few rows" (too short to search)
    sync_how: str = "given"
    sync_search: Starts | None = None  # the search's scores and sureness, where it ran
    first_row: int = 0  # the keypoints' row that is joints.csv's row 0


# -- the calibration -------------------------------------------------------------------


def _toml_number_list(where: str, value, shape=None, sizes=None) -> np.ndarray:
    """Numbers of a fixed ``shape``, or a flat list of one of ``sizes``."""
    try:
        a = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise InputError(f"{where} must be numbers") from None
    if shape is not None and a.shape != shape:
        raise InputError(f"{where} must hold {'x'.join(map(str, shape))} numbers, not {value!r}")
    if sizes is not None and (a.ndim != 1 or a.size not in sizes):
        raise InputError(
            f"{where} must hold {' or '.join(map(str, sizes))} numbers, not {value!r}"
        )
    if not np.all(np.isfinite(a)):
        raise InputError(f"{where} is not finite")
    return a


def read_toml_calibration(path) -> list[OpenCVCamera]:
    """The toml's cameras in file order (the calibrated size, unpadded, unscaled)."""
    path = Path(path)
    try:
        doc = tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise InputError(f"{path}: calibration file does not exist") from None
    except (OSError, UnicodeDecodeError) as e:
        raise InputError(f"{path}: cannot read calibration file ({e})") from None
    except tomllib.TOMLDecodeError as e:
        raise InputError(f"{path}: not valid TOML ({e})") from None
    cams = []
    for key, sec in doc.items():
        if not isinstance(sec, dict) or "matrix" not in sec:
            continue  # metadata and the like
        name = sec.get("name", key)
        where = f"{path}: camera [{key}]"
        if not isinstance(name, str) or not _NAME_RE.match(name):
            raise InputError(
                f"{where}: name {name!r} is not usable as a camera name "
                "(letters, digits and _, starting with a letter)"
            )
        if sec.get("fisheye", False):
            raise InputError(f"{where}: fisheye calibrations are not supported")
        for key in ("size", "distortions", "rotation", "translation"):
            if key not in sec:
                raise InputError(f"{where}: missing key '{key}'")
        size = _toml_number_list(f"{where} 'size'", sec["size"], (2,))
        k = _toml_number_list(f"{where} 'matrix'", sec["matrix"], (3, 3))
        d = _toml_number_list(f"{where} 'distortions'", sec["distortions"], sizes=(4, 5, 8))
        r = _toml_number_list(f"{where} 'rotation'", sec["rotation"], (3,))
        t = _toml_number_list(f"{where} 'translation'", sec["translation"], (3,))
        if np.any(size < 1) or np.any(size != np.round(size)):
            raise InputError(
                f"{where}: 'size' must be two positive whole numbers, not {sec['size']}"
            )
        if k[0, 0] <= 0 or k[1, 1] <= 0:
            raise InputError(f"{where}: focal lengths matrix[0][0], matrix[1][1] must be positive")
        cams.append(OpenCVCamera(name, int(size[0]), int(size[1]), k, d, r, t))
    if not cams:
        raise InputError(f"{path}: no camera sections (tables with 'matrix', 'distortions', ...)")
    names = [c.name for c in cams]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise InputError(f"{path}: camera name {dup[0]} appears twice")
    return cams


def _key(text: str) -> str:
    return re.sub(r"[_\-\s]", "", text).lower()


def pair_videos(videos: list[Path], cameras: list[OpenCVCamera], calib_path) -> list[OpenCVCamera]:
    """The camera of each video (see the module docstring)."""
    if len(videos) != len(cameras):
        raise InputError(
            f"{calib_path}: {len(cameras)} cameras ({', '.join(c.name for c in cameras)}) "
            f"but {len(videos)} videos given"
        )
    by_key = {_key(c.name): c for c in cameras}
    found = [by_key.get(_key(Path(v).stem)) for v in videos]
    named = [c for c in found if c is not None]
    if len(named) == len(found) and len({id(c) for c in named}) == len(named):
        return named
    return list(cameras)


def scaled_camera(cam: OpenCVCamera, width: int, height: int) -> OpenCVCamera:
    """``cam`` for its image resized to width x height (pixel centres kept)."""
    sx, sy = width / cam.width, height / cam.height
    k = cam.k.copy()
    k[0, 0] *= sx
    k[0, 1] *= sx
    k[0, 2] = (k[0, 2] + 0.5) * sx - 0.5
    k[1, 1] *= sy
    k[1, 2] = (k[1, 2] + 0.5) * sy - 0.5
    return OpenCVCamera(cam.name, width, height, k, cam.d, cam.rvec, cam.translation)


# -- the videos -----------------------------------------------------------------------


class _Video:
    """One video, decoded frame by frame, placed on its calibration's pixel grid."""

    def __init__(self, path: Path, cam: OpenCVCamera, offset, notice):
        self.path, self.cam = path, cam
        if not path.is_file():
            raise InputError(f"{path}: video does not exist")
        self.cap = cv2.VideoCapture(str(path))
        ok, first = self.cap.read() if self.cap.isOpened() else (False, None)
        if not ok or first is None:
            self.cap.release()
            raise InputError(f"{path}: not a video OpenCV can read")
        self.first = first
        self.fps = float(self.cap.get(cv2.CAP_PROP_FPS) or 0.0)
        h, w = first.shape[:2]
        self.video_size = (w, h)
        dw, dh = cam.width - w, cam.height - h
        if (dw, dh) != (0, 0) or offset is not None:
            if abs(dw) > MAX_SIZE_MISMATCH or abs(dh) > MAX_SIZE_MISMATCH:
                raise InputError(
                    f"{path}: video is {w}x{h}, calibration of camera {cam.name} says "
                    f"{cam.width}x{cam.height} (more than {MAX_SIZE_MISMATCH} pixels apart)"
                )
        dx, dy = offset if offset is not None else (0, 0)
        if max(abs(dx), abs(dy)) > MAX_SIZE_MISMATCH:
            raise InputError(f"--offset {cam.name}:{dx},{dy}: at most {MAX_SIZE_MISMATCH} pixels")
        # calibration pixel (x, y) shows video pixel (x - dx, y - dy)
        self.left, self.top = dx, dy
        self.right, self.bottom = cam.width - w - dx, cam.height - h - dy
        if (dw, dh) != (0, 0) or (dx, dy) != (0, 0):
            notice(
                f"{path.name} is {w}x{h}, "
                f"calibration of {cam.name} says {cam.width}x{cam.height}: "
                f"video pixel (0,0) taken as calibration pixel ({dx},{dy}), "
                f"{self._describe()}"
            )

    def _describe(self) -> str:
        parts = []
        for n, side, unit in (
            (self.left, "left", "columns"),
            (self.right, "right", "columns"),
            (self.top, "top", "rows"),
            (self.bottom, "bottom", "rows"),
        ):
            if n > 0:
                parts.append(f"{n} {unit} padded on the {side}")
            elif n < 0:
                parts.append(f"{-n} {unit} cropped on the {side}")
        return ", ".join(parts) + " (border replicated)" if parts else "no padding"

    def place(self, img: np.ndarray) -> np.ndarray:
        h, w = img.shape[:2]
        if (w, h) != self.video_size:
            raise InputError(
                f"{self.path}: frame of {w}x{h} in a video of "
                f"{self.video_size[0]}x{self.video_size[1]}"
            )
        crop = img[
            max(-self.top, 0) : h - max(-self.bottom, 0),
            max(-self.left, 0) : w - max(-self.right, 0),
        ]
        pads = [max(v, 0) for v in (self.top, self.bottom, self.left, self.right)]
        if any(pads):
            top, bottom, left, right = pads
            crop = cv2.copyMakeBorder(crop, top, bottom, left, right, cv2.BORDER_REPLICATE)
        return np.ascontiguousarray(crop)

    def frames(self):
        yield self.place(self.first)
        while True:
            ok, img = self.cap.read()
            if not ok:
                return
            yield self.place(img)

    def close(self):
        self.cap.release()


# -- the keypoints --------------------------------------------------------------------


def read_trc(path) -> tuple[list[str], np.ndarray]:
    """Marker names and positions (rows, markers, 3) in metres, in the .trc's own axes.

    NaN where a cell is empty.
    """
    path = Path(path)
    try:
        lines = path.read_text().splitlines()
    except FileNotFoundError:
        raise InputError(f"{path}: trc file does not exist") from None
    except (OSError, UnicodeDecodeError) as e:
        raise InputError(f"{path}: cannot read trc file ({e})") from None
    if len(lines) < 6 or not lines[3].startswith("Frame#"):
        raise InputError(
            f"{path}: not a .trc file (expected 5 header lines, the 4th starting 'Frame#')"
        )
    keys, values = lines[1].split("\t"), lines[2].split("\t")
    units = dict(zip(keys, values)).get("Units", "m").strip()
    factor = {"m": 1.0, "mm": 1e-3, "cm": 1e-2}.get(units)
    if factor is None:
        raise InputError(f"{path}: unknown Units {units!r} (expected m, cm or mm)")
    names = [n.strip() for n in lines[3].split("\t")[2:] if n.strip()]
    rows = []
    for lineno, line in enumerate(lines[5:], start=6):
        if not line.strip():
            continue
        cells = line.split("\t")[2 : 2 + 3 * len(names)]
        cells += [""] * (3 * len(names) - len(cells))
        try:
            rows.append([float(c) if c.strip() else np.nan for c in cells])
        except ValueError:
            raise InputError(f"{path}:{lineno}: not a number in a marker column") from None
    if not rows:
        raise InputError(f"{path}: no data rows")
    return names, np.array(rows).reshape(len(rows), len(names), 3) * factor


def trc_joints(names: list[str], xyz: np.ndarray, where="trc") -> np.ndarray:
    """(rows, 15, 3) joint positions in the calibration's world frame (see module docstring)."""
    needed = list(PELVIS_MARKERS) + [m for m in TRC_MARKERS.values() if m not in PELVIS_MARKERS]
    missing = [m for m in needed if m not in names]
    if missing:
        raise InputError(f"{where}: no marker {', '.join(missing)} (needs {', '.join(needed)})")
    world = xyz[..., list(TRC_TO_WORLD)]
    out = np.full((len(xyz), len(JOINT_NAMES), 3), np.nan)
    for joint, marker in TRC_MARKERS.items():
        out[:, JOINT_NAMES.index(joint)] = world[:, names.index(marker)]
    out[:, JOINT_NAMES.index("pelvis")] = 0.5 * (
        world[:, names.index(PELVIS_MARKERS[0])] + world[:, names.index(PELVIS_MARKERS[1])]
    )
    return out


# -- the whole import -----------------------------------------------------------------


def _stderr_notice(text: str) -> None:
    print(f"body-tracker: notice: {text}", file=sys.stderr)


def import_footage(job: ImportJob) -> ImportSummary:
    notices: list[str] = []

    def notice(text):
        notices.append(text)
        (job.notice or _stderr_notice)(text)

    if not job.videos:
        raise InputError("--videos: give at least one video")
    if not (job.scale > 0 and np.isfinite(job.scale)):
        raise InputError(f"--scale {job.scale}: must be a positive number")
    if not re.match(r"^\d{5}$", job.subject):
        raise InputError(f"--subject {job.subject!r}: MoBo subjects are five digits")
    if not _NAME_RE.match(job.walk):
        raise InputError(f"--walk {job.walk!r}: letters, digits and _, starting with a letter")
    videos = [Path(v) for v in job.videos]
    for v in videos:
        if not v.is_file():
            raise InputError(f"{v}: video does not exist")
    cameras = pair_videos(videos, read_toml_calibration(job.calib), job.calib)
    names = [c.name for c in cameras]
    unknown = [c for c in job.offsets if c not in names]
    if unknown:
        raise InputError(f"--offset {unknown[0]}: no such camera (cameras: {', '.join(names)})")
    unknown = [c for c in job.sync if c not in names]
    if unknown:
        raise InputError(f"--sync {unknown[0]}: no such camera (cameras: {', '.join(names)})")
    trc = None
    if job.trc is not None:
        trc = read_trc(job.trc)
        joints = trc_joints(*trc, where=str(job.trc))

    root = Path(job.out)
    walk_dir = root / "moboJpg" / job.subject / job.walk
    existing = [
        d
        for d in (walk_dir / n for n in names)
        if d.is_dir() and any(FRAME_RE.match(p.name) for p in d.iterdir())
    ]
    if existing and not job.overwrite:
        raise InputError(f"{existing[0]}: already holds frames (give --overwrite to replace them)")
    if not job.overwrite:
        _refuse_replacing(root, videos, trc is not None)
    sizes = [
        (max(1, round(c.width * job.scale)), max(1, round(c.height * job.scale))) for c in cameras
    ]
    out_cams = [
        scaled_camera(c, *s) if s != (c.width, c.height) else c for c, s in zip(cameras, sizes)
    ]
    how = "given" if job.sync else "off" if not job.find_sync else "no keypoints"
    if trc is not None and how == "no keypoints":
        how = "keypoints" if len(joints) >= MIN_SYNC_ROWS else "too few rows"
    probes = {}
    if how == "keypoints":  # scored as the frames are imported, each from its video frame 0
        probes = {c.name: Probe(c, joints[:SEARCH_ROWS]) for c in out_cams}
    samples: dict = {c.name: [] for c in cameras}
    opened = []
    try:
        for v, c in zip(videos, cameras):
            opened.append(_Video(v, c, job.offsets.get(c.name), notice))
        for d in existing:  # every input checked: now replace the old frames
            shutil.rmtree(d)
        fps = {round(o.fps, 3) for o in opened if o.fps > 0}
        if len(fps) > 1:
            notice(
                "the videos' frame rates differ "
                f"({', '.join(f'{o.path.name}: {o.fps:g}' for o in opened)})"
            )
        counts = []
        for o, (w, h), cam in zip(opened, sizes, cameras):
            # video frames, numbered as in the video until the starts are known
            last = None
            if job.frames is not None:
                last = job.frames + (2 * SHIFTS if probes else job.sync.get(cam.name, 0))
            probe = probes.get(cam.name)
            n = 0
            for k, img in enumerate(o.frames()):
                sampled = probe is not None and k < probe.rows
                if last is not None and n >= last and not sampled:
                    break
                if (w, h) != (cam.width, cam.height):
                    img = cv2.resize(
                        img,
                        (w, h),
                        interpolation=cv2.INTER_AREA if job.scale < 1 else cv2.INTER_LINEAR,
                    )
                if probe is not None and sampled:
                    samples[cam.name].append(probe.sample(img))
                if last is not None and n >= last:
                    continue
                path = frame_path(root, job.subject, job.walk, cam.name, n)
                if n == 0:
                    path.parent.mkdir(parents=True, exist_ok=True)
                if not cv2.imwrite(str(path), img, [cv2.IMWRITE_JPEG_QUALITY, JPEG_QUALITY]):
                    raise InputError(f"{path}: cannot write frame")
                n += 1
            counts.append(n)
    finally:
        for o in opened:
            o.close()
    search = None
    first_row = 0
    if probes:
        search = find_starts(
            {c.name: _row_scores(probes[c.name], c, joints, samples[c.name]) for c in out_cams}
        )
        starts, first_row = dict(search.starts), search.first_row
    else:
        starts = {c.name: job.sync.get(c.name, 0) for c in cameras}
    for cam, n in zip(cameras, counts):
        if starts[cam.name] >= n:
            if how == "keypoints":
                raise InputError(
                    f"{cam.name}: its video has {n} frames, the start found from the keypoints "
                    f"is {starts[cam.name]} (give --sync)"
                )
            raise InputError(f"--sync {cam.name}:{starts[cam.name]}: its video has {n} frames")
    notice(_sync_line(how, starts, search, len(joints) if trc is not None else 0, job.sync))
    lengths = [n - starts[cam.name] for cam, n in zip(cameras, counts)]
    frames = min(lengths)
    if job.frames is not None:
        frames = min(frames, job.frames)
    if len(set(counts)) > 1:
        # frame k of every camera must be the same instant: keep the common part only
        notice(
            "the videos have different frame counts ("
            + ", ".join(
                f"{v.name}: {n}" + (f" from frame {starts[c.name]}" if starts[c.name] else "")
                for v, c, n in zip(videos, cameras, counts)
            )
            + f"): keeping frames 0..{frames - 1}"
        )
    for cam, n in zip(cameras, counts):
        _renumber(root, job.subject, job.walk, cam.name, n, starts[cam.name], frames)

    calibration_path = root / "calibration.yaml"
    save_calibration(calibration_path, Calibration("world", {c.name: c for c in out_cams}))
    joints_path = None
    if trc is not None:
        joints = joints[first_row:]
        if len(joints) < frames:
            notice(
                f"{job.trc}: {len(joints)} rows for {frames} frames; "
                f"joints.csv has the first {len(joints)}"
            )
        rows = joints[:frames]
        joints_path = root / "joints.csv"
        write_joints(joints_path, np.arange(len(rows)), rows)
        _check_keypoints(out_cams, rows, job.trc, notice)
    return ImportSummary(
        sync=starts,
        sync_how=how,
        sync_search=search,
        first_row=first_row,
        root=root,
        subject=job.subject,
        walk=job.walk,
        cameras=names,
        frames=frames,
        fps=next(iter(fps)) if len(fps) == 1 else 30.0,
        size=sizes,
        calibration_path=calibration_path,
        joints_path=joints_path,
        notices=notices,
    )


def _refuse_replacing(root: Path, videos: list[Path], joints: bool) -> None:
    """An InputError where ``root`` holds files of something else that the import would replace.

    Called where ``root`` holds no frames of this sequence (those are this sequence's, and
    refused by themselves): its calibration.yaml (and joints.csv, when keypoints are written)
    belong to another sequence, and the videos' own folder is no place for a sequence.
    """
    for name in ("calibration.yaml", "joints.csv") if joints else ("calibration.yaml",):
        if (root / name).exists():
            raise InputError(
                f"{root / name}: already exists, of another sequence or import "
                "(give --overwrite to replace it, or another --out)"
            )
    for v in videos:
        if same_file(v.parent, root):
            raise InputError(
                f"{v}: --out {root} is the videos' own folder "
                "(give another --out, or --overwrite to write the sequence there)"
            )


def _row_scores(probe: Probe, cam, joints: np.ndarray, samples: list) -> np.ndarray:
    """The probe's scores of the frames sampled (fewer than it asked: a shorter video)."""
    if len(samples) < probe.rows:
        if len(samples) < 2:
            return np.full((2 * probe.shifts + 1, len(samples)), np.nan)
        short = Probe(cam, joints[: len(samples)], probe.shifts)
        keep = np.searchsorted(probe.linear, short.linear)  # its pixels are the probe's too
        return short.row_scores(np.stack(samples)[:, keep])
    return probe.row_scores(np.stack(samples))


def _sync_line(how: str, starts: dict, search: Starts | None, rows: int, given: dict) -> str:
    """The one notice that says where each camera starts and how that was decided."""
    shown = ", ".join(f"{c} +{s}" for c, s in starts.items())
    if how == "given":
        rest = "; the cameras not named start at 0" if set(given) != set(starts) else ""
        return f"sync: {shown} frames (given by --sync{rest})"
    if how == "off":
        return "sync: every camera from its video frame 0 (--sync off: taken as in step)"
    if how == "no keypoints":
        return (
            "sync: every camera from its video frame 0 (no keypoints, --trc, to find the "
            "starts from: taken as in step; --sync CAM:N,... to set them)"
        )
    if how == "too few rows":
        return (
            f"sync: every camera from its video frame 0 (the keypoints' {rows} rows are too "
            f"few to find the starts from, {MIN_SYNC_ROWS} needed: taken as in step; "
            "--sync CAM:N,... to set them)"
        )
    assert search is not None
    sure = ", ".join(f"{c} {v:.2f}" for c, v in search.sureness.items())
    text = f"sync: {shown} frames (found from the keypoints"
    if search.first_row:
        text += f", their first {search.first_row} rows left out"
    text += f"; sureness {sure}"
    if search.unsure:
        edge, said = search.tried, []
        for c in search.unsure:
            if search.shifts[c] is None:
                said.append(f"{c} not found, taken as the others")
            elif abs(search.shifts[c]) == edge:
                said.append(f"{c} at the edge of the shifts tried, -{edge}..+{edge}")
            else:
                said.append(f"{c} below {UNSURE:g}")
        text += f"; warning: unsure: {', '.join(said)}: check with scripts/sync_check.py"
    return text + "; --sync CAM:N,... sets them, --sync off keeps every camera at 0)"


def _renumber(root, subject, walk, camera: str, count: int, start: int, frames: int) -> None:
    """Video frames 0..count-1 on disk become sequence frames 0..frames-1 (video k + start)."""
    for k in range(count):
        if k < start or k >= start + frames:
            frame_path(root, subject, walk, camera, k).unlink()
        elif start:
            frame_path(root, subject, walk, camera, k).rename(
                frame_path(root, subject, walk, camera, k - start)
            )


def _check_keypoints(cameras, joints, trc_path, notice) -> None:
    """A notice when the keypoints do not land in the views.

    The wrong .trc, or a .trc in other axes than Pose2Sim's.
    """
    pts = joints.reshape(-1, 3)
    pts = pts[np.all(np.isfinite(pts), axis=1)]
    if not len(pts):
        return
    for cam in cameras:
        px = cam.project(pts)
        inside = np.isfinite(px).all(axis=1) & cam.in_image(px) & (cam.depth(pts) > 0)
        if inside.mean() < 0.95:
            notice(
                f"{trc_path}: only {100 * inside.mean():.0f}% of the joints project inside camera "
                f"{cam.name}: is it the .trc of these videos?"
            )


def parse_sync(texts) -> tuple[dict, bool]:
    """['CAM:N', ...] (each may be comma-separated), or ['off'] / ['auto'] -> ({CAM: N}, find).

    ``find``: whether the starts are to be found from the keypoints (no CAM:N given and
    not ``off``).
    """
    starts: dict = {}
    words = set()
    for text in texts:
        for part in text.split(","):
            if part.strip().lower() in ("off", "auto"):
                words.add(part.strip().lower())
                continue
            cam, sep, rest = part.partition(":")
            try:
                if not sep or not cam:
                    raise ValueError
                n = int(rest)
                if n < 0:
                    raise ValueError
            except ValueError:
                raise InputError(
                    f"--sync {part!r}: expected CAM:N (N >= 0, the camera's video frame that "
                    "is sequence frame 0), off or auto"
                ) from None
            starts[cam] = n
    if len(words) > 1 or (words and starts):
        raise InputError(
            f"--sync {','.join(texts)}: give CAM:N,... or off or auto, not several of them"
        )
    return starts, not starts and "off" not in words


def parse_offset(text: str) -> tuple[str, tuple[int, int]]:
    """'CAM:DX,DY' -> (CAM, (DX, DY))."""
    cam, sep, rest = text.partition(":")
    parts = rest.split(",")
    try:
        if not sep or not cam or len(parts) != 2:
            raise ValueError
        return cam, (int(parts[0]), int(parts[1]))
    except ValueError:
        raise InputError(f"--offset {text!r}: expected CAM:DX,DY (whole pixels)") from None
