# SPDX-License-Identifier: BSD-3-Clause
"""``body-tracker import``: videos + a Pose2Sim calibration (+ .trc) as a MoBo sequence.

The synthetic tests write tiny videos (MJPG in .avi) of a bright blob at the
projection of a known 3D point, so they run everywhere; the footage tests use the real
capture in ../shared/data/pose2sim_balancing and skip where it is absent.
"""

from __future__ import annotations

import hashlib
import itertools
from pathlib import Path
import tomllib

import cv2
import numpy as np
import pytest

from body_tracker.bag import BagReader
from body_tracker.body import JOINT_NAMES
from body_tracker.calibration import load_calibration
from body_tracker.camera import OpenCVCamera, look_at
from body_tracker.cli import main
from body_tracker.errors import InputError
from body_tracker.importer import (
    TRC_MARKERS,
    TRC_TO_WORLD,
    ImportJob,
    import_footage,
    read_toml_calibration,
    read_trc,
    scaled_camera,
)
from body_tracker.joints import read_joints
from body_tracker.mobo import MoboSequence, read_image
from body_tracker.tracker import Tracker, TrackerConfig

DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "pose2sim_balancing"
footage = pytest.mark.skipif(
    not (DATA / "Calib_qualisys.toml").is_file(), reason=f"real footage not present at {DATA}"
)

MARKERS = [
    "RHip",
    "RKnee",
    "RAnkle",
    "LHip",
    "LKnee",
    "LAnkle",
    "Neck",
    "Head",
    "RShoulder",
    "RElbow",
    "RWrist",
    "LShoulder",
    "LElbow",
    "LWrist",
]


# -- synthetic inputs ------------------------------------------------------------------

W, H, FRAMES = 96, 128, 6  # calibration size (portrait, like the real capture)


def _cameras():
    cams = []
    for name, centre in (("cam_a", (0.0, -4.0, 1.2)), ("cam_b", (3.5, -2.0, 1.6))):
        rot, t = look_at(np.array(centre), np.array([0.0, 0.0, 0.9]))
        rvec, _ = cv2.Rodrigues(rot)
        k = [[150.0, 0.0, 47.3], [0.0, 151.0, 63.6], [0.0, 0.0, 1.0]]
        cams.append(OpenCVCamera(name, W, H, k, [-0.05, 0.01, 0.001, -0.0005], rvec.ravel(), t))
    return cams


def _point(k: int) -> np.ndarray:
    """The head's world position in frame k: moves so that every frame differs."""
    return np.array([0.1 * np.sin(k), 0.05 * k, 1.3 + 0.05 * np.cos(k)])


def write_toml(path: Path, cams, sizes=None) -> None:
    def vec(a):
        return "[" + ", ".join(repr(float(v)) for v in np.ravel(a)) + "]"

    text = []
    for i, c in enumerate(cams):
        w, h = sizes[i] if sizes else (c.width, c.height)
        text += [
            f"[{c.name}]",
            f'name = "{c.name}"',
            f"size = [ {float(w)}, {float(h)}]",
            "matrix = [" + ", ".join(vec(r) for r in c.k) + "]",
            f"distortions = {vec(c.d)}",
            f"rotation = {vec(c.rvec)}",
            f"translation = {vec(c.translation)}",
            "fisheye = false",
            "",
        ]
    text += ["[metadata]", "adjusted = false", "error = 0.0", ""]
    path.write_text("\n".join(text))


def write_video(
    path: Path, cam: OpenCVCamera, width: int, height: int, frames: int = FRAMES, left: int = 0
) -> None:
    """A video frame of a blob at a known point.

    A blob at the projection of :func:`_point` on a textured background; video pixel
    (0, 0) is calibration pixel (left, 0).
    """
    out = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 60.0, (width, height))
    assert out.isOpened()
    rng = np.random.default_rng(3)
    base = cv2.GaussianBlur(rng.integers(40, 120, (height, width, 3), dtype=np.uint8), (7, 7), 0)
    for k in range(frames):
        img = base.copy()
        u, v = cam.project(_point(k))
        cv2.circle(
            img,
            (int(round((u - left) * 16)), int(round(v * 16))),
            5 * 16,
            (255, 255, 255),
            -1,
            lineType=cv2.LINE_AA,
            shift=4,
        )
        out.write(img)
    out.release()


def write_trc(path: Path, names, xyz_trc: np.ndarray, units: str = "m") -> None:
    n = len(xyz_trc)
    lines = [
        f"PathFileType\t4\t(X/Y/Z)\t{path.name}",
        "DataRate\tCameraRate\tNumFrames\tNumMarkers\tUnits\tOrigDataRate\tOrigDataStartFrame\tOrigNumFrames",
        f"60\t60\t{n}\t{len(names)}\t{units}\t60\t0\t{n}",
        "Frame#\tTime\t" + "\t\t\t".join(names) + "\t\t",
        "\t\t" + "\t".join(f"X{i}\tY{i}\tZ{i}" for i in range(1, len(names) + 1)),
    ]
    for k in range(n):
        lines.append(
            f"{k + 1}\t{(k + 1) / 60}\t" + "\t".join(f"{v:.9f}" for v in xyz_trc[k].ravel())
        )
    path.write_text("\n".join(lines) + "\n")


def _trc_from_world(world: np.ndarray) -> np.ndarray:
    """World to .trc axes, written independently of the importer.

    The inverse of the documented mapping, written here independently: a world point
    (x, y, z) (z up) is the Y-up .trc point (y, z, x).
    """
    return world[..., [1, 2, 0]]


@pytest.fixture
def inputs(tmp_path):
    """cam_b's video is 4 pixels narrower than its calibration (codec padding)."""
    cams = _cameras()
    write_toml(tmp_path / "Calib.toml", cams)
    write_video(tmp_path / "cam_a.avi", cams[0], W, H)
    write_video(tmp_path / "cam_b.avi", cams[1], W - 4, H)
    rng = np.random.default_rng(7)
    world = rng.normal([0.0, 0.0, 1.0], 0.3, (FRAMES, len(MARKERS), 3))
    world[:, MARKERS.index("Head")] = [_point(k) for k in range(FRAMES)]
    write_trc(tmp_path / "T.trc", MARKERS, _trc_from_world(world))
    return tmp_path, cams, world


def _blob(img: np.ndarray) -> np.ndarray:
    """Centre of the bright blob (pixel-centre coordinates)."""
    m = (img.min(axis=2) > 200).astype(float)
    assert m.sum() > 10
    v, u = np.nonzero(m)
    return np.array([u.mean(), v.mean()])


def _run(capsys, *argv):
    rc = main(["import", *argv])
    out, err = capsys.readouterr()
    return rc, out, err


def test_synthetic_import_sizes_names_axes_and_padding(inputs, capsys):
    tmp, cams, world = inputs
    out = tmp / "out"
    # videos given b then a: cameras: follows the videos, paired by file name
    rc, stdout, err = _run(
        capsys,
        "--videos",
        f"{tmp / 'cam_b.avi'},{tmp / 'cam_a.avi'}",
        "--calib",
        str(tmp / "Calib.toml"),
        "--trc",
        str(tmp / "T.trc"),
        "--out",
        str(out),
        "--subject",
        "04123",
        "--walk",
        "balance",
    )
    assert rc == 0, err
    notices = err.strip().splitlines()
    assert notices == [
        "body-tracker: notice: cam_b.avi is 92x128, calibration of cam_b says 96x128: video "
        "pixel (0,0) taken as calibration pixel (0,0), 4 columns padded on the right "
        "(border replicated)",
        "body-tracker: notice: sync: every camera from its video frame 0 (the keypoints' 6 "
        "rows are too few to find the starts from, 30 needed: taken as in step; --sync "
        "CAM:N,... to set them)",
    ]
    cal = load_calibration(out / "calibration.yaml")
    assert list(cal.cameras) == ["cam_b", "cam_a"]
    seq = MoboSequence(out, "04123", "balance", list(cal.cameras))
    assert len(seq) == FRAMES
    for name, cam in cal.cameras.items():
        orig = next(c for c in cams if c.name == name)
        assert (cam.model, cam.width, cam.height) == ("opencv", W, H)
        np.testing.assert_allclose(cam.k, orig.k)
        np.testing.assert_allclose(cam.d, orig.d)
        np.testing.assert_allclose(cam.rvec, orig.rvec)
    joints = read_joints(out / "joints.csv")
    assert joints.positions.shape == (FRAMES, len(JOINT_NAMES), 3)
    assert list(joints.frames) == list(range(FRAMES))
    head = joints.positions[:, JOINT_NAMES.index("head")]
    np.testing.assert_allclose(head, world[:, MARKERS.index("Head")], atol=1e-6)
    np.testing.assert_allclose(
        joints.positions[:, 0],
        0.5 * (world[:, MARKERS.index("RHip")] + world[:, MARKERS.index("LHip")]),
        atol=1e-6,
    )
    # the blob sits where the written calibration projects the joints.csv head
    for k in range(FRAMES):
        for ci, (name, cam) in enumerate(cal.cameras.items()):
            img = seq.frame(k)[ci]
            assert img.shape == (H, W, 3)
            assert np.linalg.norm(_blob(img) - cam.project(head[k])) < 0.6
    # padding replicates the last video column
    img = seq.frame(0)[0]
    assert np.abs(img[:, W - 4 :].astype(int) - img[:, W - 5 : W - 4].astype(int)).max() <= 12
    assert "track it: body-tracker track --mobo" in stdout and "-p fps:=60.0" in stdout


def test_synthetic_half_scale_keeps_pixel_centres(inputs, capsys):
    tmp, cams, world = inputs
    out = tmp / "half"
    rc, _, err = _run(
        capsys,
        "--videos",
        f"{tmp / 'cam_a.avi'},{tmp / 'cam_b.avi'}",
        "--calib",
        str(tmp / "Calib.toml"),
        "--trc",
        str(tmp / "T.trc"),
        "--out",
        str(out),
        "--scale",
        "0.5",
        "--frames",
        "3",
    )
    assert rc == 0, err
    cal = load_calibration(out / "calibration.yaml")
    seq = MoboSequence(out, "00001", "trial", ["cam_a", "cam_b"])
    assert len(seq) == 3
    head = read_joints(out / "joints.csv").positions[:, JOINT_NAMES.index("head")]
    assert head.shape == (3, 3)
    for ci, (name, cam) in enumerate(cal.cameras.items()):
        orig = cams[ci]
        assert (cam.width, cam.height) == (W // 2, H // 2)
        # u' = (u + 0.5) / 2 - 0.5 for every point, distortion included
        full = orig.project(world[:3].reshape(-1, 3))
        np.testing.assert_allclose(
            cam.project(world[:3].reshape(-1, 3)), (full + 0.5) * 0.5 - 0.5, atol=1e-9
        )
        for k in range(3):
            img = seq.frame(k)[ci]
            assert img.shape == (H // 2, W // 2, 3)
            assert np.linalg.norm(_blob(img) - cam.project(head[k])) < 0.6


def test_offset_puts_video_pixel_zero_where_asked(tmp_path, capsys):
    cams = _cameras()
    write_toml(tmp_path / "Calib.toml", cams)
    write_video(tmp_path / "cam_a.avi", cams[0], W - 6, H, left=6)  # the codec padded on the left
    write_video(tmp_path / "cam_b.avi", cams[1], W, H)
    args = [
        "--videos",
        f"{tmp_path / 'cam_a.avi'},{tmp_path / 'cam_b.avi'}",
        "--calib",
        str(tmp_path / "Calib.toml"),
        "--frames",
        "2",
    ]
    rc, _, err = _run(capsys, *args, "--out", str(tmp_path / "o"), "--offset", "cam_a:6,0")
    assert rc == 0 and "taken as calibration pixel (6,0), 6 columns padded on the left" in err
    img = read_image(tmp_path / "o/moboJpg/00001/trial/cam_a/im22_00000001.jpg")
    assert np.linalg.norm(_blob(img) - cams[0].project(_point(1))) < 0.6
    # without the offset the blob is 6 pixels off: the convention matters
    rc, _, _ = _run(capsys, *args, "--out", str(tmp_path / "p"))
    img = read_image(tmp_path / "p/moboJpg/00001/trial/cam_a/im22_00000001.jpg")
    assert abs(_blob(img)[0] - cams[0].project(_point(1))[0] + 6) < 0.6


def test_videos_paired_in_order_when_names_do_not_match(inputs, capsys):
    tmp, cams, _ = inputs
    (tmp / "left.avi").write_bytes((tmp / "cam_a.avi").read_bytes())
    (tmp / "right.avi").write_bytes((tmp / "cam_b.avi").read_bytes())
    rc, _, err = _run(
        capsys,
        "--videos",
        f"{tmp / 'left.avi'},{tmp / 'right.avi'}",
        "--calib",
        str(tmp / "Calib.toml"),
        "--out",
        str(tmp / "o"),
        "--frames",
        "1",
    )
    assert rc == 0, err
    assert list(load_calibration(tmp / "o/calibration.yaml").cameras) == ["cam_a", "cam_b"]
    assert not (tmp / "o/joints.csv").exists()


def test_different_frame_counts_keep_the_common_part(tmp_path):
    cams = _cameras()
    write_toml(tmp_path / "Calib.toml", cams)
    write_video(tmp_path / "cam_a.avi", cams[0], W, H, frames=4)
    write_video(tmp_path / "cam_b.avi", cams[1], W, H, frames=6)
    notes = []
    s = import_footage(
        ImportJob(
            videos=[tmp_path / "cam_a.avi", tmp_path / "cam_b.avi"],
            calib=tmp_path / "Calib.toml",
            out=tmp_path / "o",
            notice=notes.append,
        )
    )
    assert s.frames == 4 and len(MoboSequence(tmp_path / "o", "00001", "trial", s.cameras)) == 4
    assert notes == [
        "sync: every camera from its video frame 0 (no keypoints, --trc, to find the starts "
        "from: taken as in step; --sync CAM:N,... to set them)",
        "the videos have different frame counts (cam_a.avi: 4, cam_b.avi: 6): keeping frames 0..3",
    ]
    assert s.sync == {"cam_a": 0, "cam_b": 0} and s.sync_how == "no keypoints"


def test_sync_starts_each_camera_at_its_frame(tmp_path, capsys):
    """--sync CAM:N: a camera that started recording N frames early is aligned."""
    cams = _cameras()
    write_toml(tmp_path / "Calib.toml", cams)
    write_video(tmp_path / "cam_a.avi", cams[0], W, H)
    _write_late_video(tmp_path / "cam_b.avi", cams[1], early=2)

    def imported(out, *more):
        videos = f"{tmp_path / 'cam_a.avi'},{tmp_path / 'cam_b.avi'}"
        calib = str(tmp_path / "Calib.toml")
        return _run(capsys, "--videos", videos, "--calib", calib, "--out", str(out), *more)

    rc, _, err = imported(tmp_path / "o", "--sync", "cam_b:2")
    assert rc == 0, err
    cal = load_calibration(tmp_path / "o/calibration.yaml")
    seq = MoboSequence(tmp_path / "o", "00001", "trial", list(cal.cameras))
    assert len(seq) == FRAMES  # cam_b's video has FRAMES + 2 frames
    for k in range(FRAMES):
        for ci, cam in enumerate(cal.cameras.values()):
            assert np.linalg.norm(_blob(seq.frame(k)[ci]) - cam.project(_point(k))) < 0.6
    # --frames counts sequence frames
    rc, _, err = imported(tmp_path / "p", "--sync", "cam_b:2", "--frames", "3")
    seq = MoboSequence(tmp_path / "p", "00001", "trial", ["cam_a", "cam_b"])
    assert rc == 0 and len(seq) == 3
    assert np.linalg.norm(_blob(seq.frame(2)[1]) - cams[1].project(_point(2))) < 0.6
    # a start past the video's end is refused, naming the camera and its length
    rc, _, err = imported(tmp_path / "q", "--sync", "cam_a:6")
    assert rc == 2 and err.strip() == (
        f"body-tracker: error: --sync cam_a:6: its video has {FRAMES} frames"
    )
    assert not (tmp_path / "q/calibration.yaml").exists()
    # without --sync, cam_b's frame k shows instant k - 2: the convention matters
    rc, _, err = imported(tmp_path / "r")
    seq = MoboSequence(tmp_path / "r", "00001", "trial", ["cam_a", "cam_b"])
    assert rc == 0 and np.linalg.norm(_blob(seq.frame(4)[1]) - cams[1].project(_point(2))) < 0.6


def _write_late_video(path: Path, cam: OpenCVCamera, early: int) -> None:
    """The blob video of a camera that started ``early`` frames before the others."""
    write_video(path, cam, W, H, frames=FRAMES + early)
    cap = cv2.VideoCapture(str(path))
    imgs = []
    while True:
        ok, img = cap.read()
        if not ok:
            break
        imgs.append(img)
    cap.release()
    # frame k + early shows instant k: the first frames repeat instant 0's background
    out = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 60.0, (W, H))
    for k in range(FRAMES + early):
        out.write(imgs[max(k - early, 0)] if k >= early else _plain(imgs[0]))
    out.release()


def _plain(img: np.ndarray) -> np.ndarray:
    """The frame without its blob (the blob's pixels set to the image's median)."""
    out = img.copy()
    out[img.min(axis=2) > 200] = np.median(img.reshape(-1, 3), axis=0)
    return out


def test_imported_sequence_plays_through_mobo2bag(inputs, capsys):
    tmp, _, _ = inputs
    out = tmp / "seq"
    rc, _, err = _run(
        capsys,
        "--videos",
        f"{tmp / 'cam_a.avi'},{tmp / 'cam_b.avi'}",
        "--calib",
        str(tmp / "Calib.toml"),
        "--out",
        str(out),
        "--scale",
        "0.5",
        "--frames",
        "4",
    )
    assert rc == 0, err
    rc = main(
        [
            "mobo2bag",
            "--mobo",
            str(out),
            "--subject",
            "00001",
            "--walk",
            "trial",
            "--cameras",
            "cam_a,cam_b",
            "--calib",
            str(out / "calibration.yaml"),
            "--out",
            str(tmp / "bag"),
            "--fps",
            "60",
        ]
    )
    assert rc == 0, capsys.readouterr().err
    cal = load_calibration(out / "calibration.yaml")
    with BagReader(tmp / "bag") as bag:
        assert bag.image_topics == ["/cam_a/image_raw", "/cam_b/image_raw"]
        assert all(bag.topics[t].message_count == 4 for t in bag.topics)
        assert bag.duration_ns == round(3 * 1e9 / 60)
        for m in bag.messages(["/cam_b/camera_info", "/cam_b/image_raw"]):
            msg = m.message()
            assert (msg.width, msg.height) == (W // 2, H // 2)
            if m.topic.endswith("camera_info"):
                np.testing.assert_allclose(msg.k.reshape(3, 3), cal.cameras["cam_b"].k)


# -- refusals: one line, exit 2 ---------------------------------------------------------


def _bad_cases(tmp: Path):
    a, b, calib, trc = tmp / "cam_a.avi", tmp / "cam_b.avi", tmp / "Calib.toml", tmp / "T.trc"
    (tmp / "broken.toml").write_text("[cam_a\nname = ")
    (tmp / "notvideo.avi").write_text("not a video")
    write_trc(
        tmp / "short.trc",
        [m for m in MARKERS if m != "LWrist"],
        np.zeros((2, len(MARKERS) - 1, 3)),
    )
    write_video(tmp / "wide.avi", _cameras()[1], W + 20, H, frames=1)
    videos = f"{a},{b}"
    return {
        "missing video": (
            ["--videos", f"{a},{tmp / 'nope.mp4'}", "--calib", calib],
            "nope.mp4: video does not exist",
        ),
        "unreadable video": (
            ["--videos", f"{a},{tmp / 'notvideo.avi'}", "--calib", calib],
            "notvideo.avi: not a video OpenCV can read",
        ),
        "missing toml": (
            ["--videos", videos, "--calib", tmp / "nope.toml"],
            "calibration file does not exist",
        ),
        "broken toml": (
            ["--videos", videos, "--calib", tmp / "broken.toml"],
            "broken.toml: not valid TOML",
        ),
        "camera count": (
            ["--videos", str(a), "--calib", calib],
            "2 cameras (cam_a, cam_b) but 1 videos given",
        ),
        "trc markers": (
            ["--videos", videos, "--calib", calib, "--trc", tmp / "short.trc"],
            "short.trc: no marker LWrist",
        ),
        "missing trc": (
            ["--videos", videos, "--calib", calib, "--trc", tmp / "nope.trc"],
            "nope.trc: trc file does not exist",
        ),
        "size": (
            ["--videos", f"{a},{tmp / 'wide.avi'}", "--calib", calib],
            "wide.avi: video is 116x128, calibration of camera cam_b says 96x128",
        ),
        "offset syntax": (
            ["--videos", videos, "--calib", calib, "--offset", "cam_a:3"],
            "expected CAM:DX,DY",
        ),
        "offset camera": (
            ["--videos", videos, "--calib", calib, "--offset", "cam_c:1,0"],
            "--offset cam_c: no such camera",
        ),
        "subject": (["--videos", videos, "--calib", calib, "--subject", "12"], "five digits"),
        "sync syntax": (
            ["--videos", videos, "--calib", calib, "--sync", "cam_a:-1"],
            "--sync 'cam_a:-1': expected CAM:N",
        ),
        "sync camera": (
            ["--videos", videos, "--calib", calib, "--sync", "cam_c:1"],
            "--sync cam_c: no such camera",
        ),
        "sync off and starts": (
            ["--videos", videos, "--calib", calib, "--sync", "off", "--sync", "cam_a:1"],
            "--sync off,cam_a:1: give CAM:N,... or off or auto, not several of them",
        ),
        "offset too large": (
            ["--videos", videos, "--calib", calib, "--trc", trc, "--offset", "cam_a:40,0"],
            "--offset cam_a:40,0: at most 16 pixels",
        ),
    }


@pytest.mark.parametrize(
    "case",
    [
        "missing video",
        "unreadable video",
        "missing toml",
        "broken toml",
        "camera count",
        "trc markers",
        "missing trc",
        "size",
        "offset syntax",
        "offset camera",
        "subject",
        "sync syntax",
        "sync camera",
        "sync off and starts",
        "offset too large",
    ],
)
def test_bad_input_one_line_exit_2(inputs, capsys, case):
    tmp, _, _ = inputs
    argv, message = _bad_cases(tmp)[case]
    rc, _, err = _run(capsys, *map(str, argv), "--out", str(tmp / "o"))
    assert rc == 2
    assert len(err.strip().splitlines()) == 1 and message in err, err
    assert not (tmp / "o" / "calibration.yaml").exists()


def test_existing_frames_need_overwrite(inputs, capsys):
    tmp, _, _ = inputs
    args = [
        "--videos",
        f"{tmp / 'cam_a.avi'},{tmp / 'cam_b.avi'}",
        "--calib",
        str(tmp / "Calib.toml"),
        "--out",
        str(tmp / "o"),
    ]
    assert _run(capsys, *args, "--frames", "3")[0] == 0
    rc, _, err = _run(capsys, *args, "--frames", "2")
    assert rc == 2 and "already holds frames (give --overwrite" in err
    assert _run(capsys, *args, "--frames", "2", "--overwrite")[0] == 0
    assert len(MoboSequence(tmp / "o", "00001", "trial", ["cam_a", "cam_b"])) == 2


def _checksums(folder: Path) -> dict:
    return {
        p.relative_to(folder): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(folder.rglob("*"))
        if p.is_file()
    }


@pytest.mark.parametrize("case", ["subject", "walk", "cameras", "joints only", "video folder"])
def test_out_of_something_else_needs_overwrite(inputs, capsys, case):
    """An OUT whose calibration.yaml or joints.csv is another sequence's is left as it was.

    Refused in one line naming the file, exit 2, every file there unchanged and nothing
    added; ``--overwrite`` imports.  The videos' own folder is refused, naming a video.
    """
    tmp, cams, _ = inputs
    videos = f"{tmp / 'cam_a.avi'},{tmp / 'cam_b.avi'}"
    args = ["--videos", videos, "--calib", str(tmp / "Calib.toml"), "--trc", str(tmp / "T.trc")]
    out = tmp / "o"
    first = [*args, "--out", str(out), "--frames", "2"]
    again = [*args, "--out", str(out), "--frames", "3"]
    says = f"{out / 'calibration.yaml'}: already exists"
    if case == "subject":
        again += ["--subject", "00002"]
    elif case == "walk":
        again += ["--walk", "other"]
    elif case == "cameras":
        renamed = [
            OpenCVCamera(n, c.width, c.height, c.k, c.d, c.rvec, c.translation)
            for n, c in zip(("left", "right"), cams)
        ]
        write_toml(tmp / "Other.toml", renamed)
        again[again.index(str(tmp / "Calib.toml"))] = str(tmp / "Other.toml")
    elif case == "joints only":
        out.mkdir()
        (out / "joints.csv").write_text("frame,mine\n0,1\n")
        first = None
        says = f"{out / 'joints.csv'}: already exists"
    else:
        out = tmp
        first = None
        again = [*args, "--out", str(tmp)]
        says = f"{tmp / 'cam_a.avi'}: --out {tmp} is the videos' own folder"
    if first is not None:
        assert _run(capsys, *first)[0] == 0
    before = _checksums(out)
    rc, _, err = _run(capsys, *again)
    assert rc == 2 and len(err.strip().splitlines()) == 1, err
    assert err.startswith(f"body-tracker: error: {says}") and "--overwrite" in err, err
    assert _checksums(out) == before
    rc, _, err = _run(capsys, *again, "--overwrite")
    assert rc == 0, err
    assert (out / "calibration.yaml").is_file() and (out / "joints.csv").is_file()


def test_trc_units_and_empty_cells(tmp_path):
    world = np.arange(2 * len(MARKERS) * 3, dtype=float).reshape(2, len(MARKERS), 3)
    write_trc(tmp_path / "mm.trc", MARKERS, _trc_from_world(world) * 1000, units="mm")
    text = (tmp_path / "mm.trc").read_text().splitlines()
    cells = text[5].split("\t")
    cells[2:5] = ["", "", ""]  # RHip unknown in frame 0
    text[5] = "\t".join(cells)
    (tmp_path / "mm.trc").write_text("\n".join(text))
    names, xyz = read_trc(tmp_path / "mm.trc")
    assert names == MARKERS and xyz.shape == (2, len(MARKERS), 3)
    assert np.isnan(xyz[0, 0]).all()
    np.testing.assert_allclose(xyz[1], _trc_from_world(world[1]))
    with pytest.raises(InputError, match="not a .trc file"):
        (tmp_path / "x.trc").write_text("a\nb\n")
        read_trc(tmp_path / "x.trc")


# -- the real capture ---------------------------------------------------------------------

N_FOOTAGE = 5


@pytest.fixture(scope="module")
def imported(tmp_path_factory):
    out = tmp_path_factory.mktemp("footage")
    notes = []
    s = import_footage(
        ImportJob(
            videos=[DATA / f"cam0{i}.mp4" for i in range(1, 5)],
            calib=DATA / "Calib_qualisys.toml",
            trc=DATA / "BalancingTrial_0-100.trc",
            out=out,
            frames=N_FOOTAGE,
            scale=0.5,
            notice=notes.append,
        )
    )
    return s, notes


def _trc_world(names, xyz, mapping=TRC_TO_WORLD, signs=(1, 1, 1)):
    return xyz[..., list(mapping)] * np.array(signs)


@footage
def test_footage_sizes_names_and_notices(imported):
    s, notes = imported
    assert (
        s.cameras == ["cam_01", "cam_02", "cam_03", "cam_04"]
        and s.frames == N_FOOTAGE
        and s.fps == 60.0
    )
    cal = load_calibration(s.calibration_path)
    assert list(cal.cameras) == s.cameras
    seq = MoboSequence(s.root, s.subject, s.walk, s.cameras)
    assert len(seq) == N_FOOTAGE
    for img, cam in zip(seq.frame(0), cal.cameras.values()):
        assert img.shape == (960, 544, 3) and (cam.width, cam.height) == (544, 960)
    assert len(notes) == 3 and notes[2].startswith("sync: ")  # test_footage_sync_found
    for n, cam in zip(notes, ("cam01.mp4", "cam02.mp4")):
        assert (
            n.startswith(f"{cam} is 1080x1920, calibration of cam_{cam[3:5]} says 1088x1920")
            and "8 columns padded on the right" in n
        )
    joints = read_joints(s.joints_path)
    assert joints.positions.shape == (N_FOOTAGE, 15, 3) and np.isfinite(joints.positions).all()
    # the tracker takes the padded frames (its size check refused the raw cam01/cam02)
    tracker = Tracker(
        TrackerConfig(model="lower_body", particles=8, measurements=("edge",)),
        list(cal.cameras.values()),
        joints.positions[0],
    )
    tracker.step(seq.frame(0))


@footage
def test_footage_sync_found(imported):
    """The default import finds the capture's starts: cam_03 a frame behind the others.

    The .trc's row r is video frame r + 1 of cam_01, cam_02 and cam_04 and r + 2 of
    cam_03 (docs/experiments/sync.md, *The import finds the starts*); every camera sure of
    it (measured 1.00, 0.81, 0.89, 1.00 with the frames scored as written, before JPEG).
    """
    s, notes = imported
    assert s.sync == {"cam_01": 1, "cam_02": 1, "cam_03": 2, "cam_04": 1}
    assert s.sync_how == "keypoints" and s.first_row == 0 and not s.sync_search.unsure
    sure = ", ".join(f"{c} {v:.2f}" for c, v in s.sync_search.sureness.items())
    assert notes[2] == (
        "sync: cam_01 +1, cam_02 +1, cam_03 +2, cam_04 +1 frames (found from the keypoints; "
        f"sureness {sure}; --sync CAM:N,... sets them, --sync off keeps every camera at 0)"
    )


@footage
@pytest.mark.parametrize(
    "sync, starts",
    [
        (["cam_03:1"], {"cam_01": 0, "cam_02": 0, "cam_03": 1, "cam_04": 0}),
        (["off"], {"cam_01": 0, "cam_02": 0, "cam_03": 0, "cam_04": 0}),
    ],
)
def test_footage_sync_given_or_off(tmp_path, capsys, sync, starts):
    videos = ",".join(str(DATA / f"cam0{i}.mp4") for i in range(1, 5))
    args = ["--videos", videos, "--calib", str(DATA / "Calib_qualisys.toml")]
    args += ["--trc", str(DATA / "BalancingTrial_0-100.trc"), "--scale", "0.25"]
    rc, _, err = _run(capsys, *args, "--frames", "2", "--out", str(tmp_path), "--sync", *sync)
    assert rc == 0, err
    said = [line for line in err.splitlines() if "notice: sync:" in line]
    assert len(said) == 1 and ("given by --sync" if sync != ["off"] else "--sync off") in said[0]
    got = read_image(tmp_path / "moboJpg/00001/trial/cam_03/im22_00000000.jpg").astype(float)
    cap = cv2.VideoCapture(str(DATA / "cam03.mp4"))
    diffs = []
    for _ in range(4):  # cam03.mp4 is the calibration's size: no padding
        ok, raw = cap.read()
        small = cv2.resize(raw, got.shape[1::-1], interpolation=cv2.INTER_AREA)
        diffs.append(np.abs(got - small.astype(float)).mean())
    cap.release()
    assert int(np.argmin(diffs)) == starts["cam_03"], diffs  # sequence frame 0 is that frame


@footage
def test_footage_reprojection_matches_the_toml(imported):
    """The imported calibration projects the keypoints as the toml's does.

    The peer's keypoints through the written (half-size) calibration land where
    cv2.projectPoints puts them with the toml's own numbers, mapped to the half-size
    grid: within 1e-6 px (the formula is exact; the figure stated is 0.5 px).
    """
    s, _ = imported
    toml = tomllib.loads((DATA / "Calib_qualisys.toml").read_text())
    cal = load_calibration(s.calibration_path)
    joints = read_joints(s.joints_path).positions.reshape(-1, 3)
    names, xyz = read_trc(DATA / "BalancingTrial_0-100.trc")
    world = xyz[:N_FOOTAGE, :, [2, 0, 1]].reshape(
        -1, 3
    )  # the .trc (X, Y, Z) is the world's (Z, X, Y)
    worst = 0.0
    for name, cam in cal.cameras.items():
        c = toml[name]
        for pts in (world, joints):
            theirs, _ = cv2.projectPoints(
                pts,
                np.array(c["rotation"]),
                np.array(c["translation"]),
                np.array(c["matrix"]),
                np.array(c["distortions"]),
            )
            theirs = (theirs.reshape(-1, 2) + 0.5) * 0.5 - 0.5
            worst = max(worst, float(np.abs(cam.project(pts) - theirs).max()))
    assert worst < 0.5, worst


@footage
def test_footage_axis_mapping_is_the_one_that_fits():
    """The importer's axis mapping is the only one that fits.

    The world's (x, y, z) = trc (Z, X, Y) is z-up like the calibration and, among the 24
    right-handed signed axis permutations the only one that puts every keypoint of all 100
    frames in front of and inside all four views.
    """
    cams = read_toml_calibration(DATA / "Calib_qualisys.toml")
    # the calibration's world is z-up: image 'down' points down in every camera, cameras above
    # the floor
    for cam in cams:
        assert cam.rotation[1, 2] < -0.8 and cam.center[2] > 1.0
    names, xyz = read_trc(DATA / "BalancingTrial_0-100.trc")
    fits = []
    for perm in itertools.permutations(range(3)):
        for signs in itertools.product((1, -1), repeat=3):
            m = np.zeros((3, 3))
            m[range(3), perm] = signs
            if np.linalg.det(m) < 0:
                continue  # a mirror: the .trc and the world are both right-handed
            pts = _trc_world(names, xyz, perm, signs).reshape(-1, 3)
            inside = all(
                np.all(cam.depth(pts) > 0) and np.all(cam.in_image(cam.project(pts)))
                for cam in cams
            )
            if inside:
                fits.append((perm, signs))
    assert fits == [(TRC_TO_WORLD, (1, 1, 1))], fits
    world = _trc_world(names, xyz)
    feet = world[:, [names.index(m) for m in ("RHeel", "LHeel", "RBigToe", "LBigToe")], 2]
    head = world[:, names.index("Head"), 2]
    assert (
        -0.05 < feet.min() and np.median(feet) < 0.2 and 1.5 < np.median(head) < 2.0
    )  # floor at z = 0
    for cam in cams:  # the head above the ankles in every view
        v_head = cam.project(world[:, names.index("Head")])[:, 1]
        v_ankle = cam.project(world[:, names.index("RAnkle")])[:, 1]
        assert np.all(v_head < v_ankle - 250)  # pixels; at least 296 on this capture


@footage
def test_footage_frames_are_the_videos_padded_on_the_right(imported):
    """A narrower video is padded on the right.

    The imported cam_01 frame against the video frame padded on the right and on the
    left, both reduced like the import: the right-padded one matches (JPEG noise).
    """
    s, _ = imported
    cap = cv2.VideoCapture(str(DATA / "cam01.mp4"))
    for _ in range(s.sync["cam_01"] + 1):  # the video frame that is sequence frame 0
        ok, raw = cap.read()
    cap.release()
    assert ok and raw.shape[1] == 1080
    got = read_image(
        s.root / "moboJpg" / s.subject / s.walk / "cam_01" / "im22_00000000.jpg"
    ).astype(float)
    diffs = []
    for left in (0, 8):
        padded = cv2.copyMakeBorder(raw, 0, 0, left, 8 - left, cv2.BORDER_REPLICATE)
        small = cv2.resize(padded, (544, 960), interpolation=cv2.INTER_AREA).astype(float)
        diffs.append(np.abs(got - small).mean())
    assert diffs[0] < 2.0 and diffs[1] > 2 * diffs[0], diffs


@footage
def test_footage_scaled_camera_agrees_with_resizing():
    cam = read_toml_calibration(DATA / "Calib_qualisys.toml")[2]
    half = scaled_camera(cam, 544, 960)
    pts = np.array([[0.0, 0.0, 1.0], [-1.4, 0.0, 0.9]])
    np.testing.assert_allclose(half.project(pts), (cam.project(pts) + 0.5) / 2 - 0.5, atol=1e-9)


def test_marker_table_is_the_documented_one():
    assert TRC_MARKERS["thorax"] == "Neck" and TRC_MARKERS["head"] == "Head"
    assert set(TRC_MARKERS) == set(JOINT_NAMES) - {"pelvis"}
