# SPDX-License-Identifier: BSD-3-Clause
"""The cameras' starts found from the keypoints (body_tracker.footage_sync, ``import``).

Synthetic footage: a stick figure swinging its limbs (test_sync_check.py's), filmed by
cameras that started recording some frames apart, as MJPG videos with a Pose2Sim-style
toml and .trc; ``body-tracker import`` must find each camera's start by itself, say it in
one line with its sureness, and leave it to ``--sync`` where that is given.  The real
capture's starts are checked in test_import.py.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest
from test_import import _trc_from_world, write_toml, write_trc
from test_sync_check import REST, _figure

from body_tracker.body import JOINT_NAMES
from body_tracker.calibration import load_calibration
from body_tracker.camera import OpenCVCamera, look_at
from body_tracker.cli import main
from body_tracker.errors import InputError
from body_tracker.footage_sync import SHIFTS, UNSURE, Probe, curve, find_starts, sureness
from body_tracker.importer import TRC_MARKERS, ImportJob, import_footage, parse_sync
from body_tracker.joints import read_joints
from body_tracker.mobo import MoboSequence

W, H, ROWS = 120, 160, 48
CENTRES = {"cam_a": (0.3, -4.0, 1.1), "cam_b": (3.2, -2.6, 1.4), "cam_c": (-2.5, -3.2, 1.2)}


def _camera(name: str) -> OpenCVCamera:
    rot, t = look_at(np.array(CENTRES[name]), np.array([0.0, 0.0, 0.9]))
    rvec, _ = cv2.Rodrigues(rot)
    k = [[170.0, 0.0, W / 2], [0.0, 170.0, H / 2], [0.0, 0.0, 1.0]]
    return OpenCVCamera(name, W, H, k, [0.0, 0.0, 0.0, 0.0], rvec.ravel(), t)


def _write_video(path: Path, cam: OpenCVCamera, late: int, person: bool = True) -> None:
    """Frame f shows the figure at instant f - late (the .trc's row r is instant r)."""
    rng = np.random.default_rng(5)
    wall = cv2.GaussianBlur(rng.integers(40, 120, (H, W, 3), dtype=np.uint8), (7, 7), 0)
    out = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 60.0, (W, H))
    assert out.isOpened()
    for f in range(ROWS):
        img = wall.copy()
        px = np.round(cam.project(_figure(f - late)) * 16).astype(int)
        for child, (parent, _, _) in REST.items() if person else ():
            a, b = px[JOINT_NAMES.index(parent)], px[JOINT_NAMES.index(child)]
            cv2.line(img, tuple(a), tuple(b), (230, 200, 170), 5, cv2.LINE_AA, 4)
        out.write(img)
    out.release()


def _inputs(tmp: Path, late: dict, person=("cam_a", "cam_b", "cam_c")) -> list:
    """The cameras of ``late`` (camera -> frames late), their videos, Calib.toml and T.trc."""
    cams = [_camera(n) for n in late]
    write_toml(tmp / "Calib.toml", cams)
    for c in cams:
        _write_video(tmp / f"{c.name}.avi", c, late[c.name], c.name in person)
    joints = np.array([_figure(r) for r in range(ROWS)])
    world = np.stack([joints[:, JOINT_NAMES.index(j)] for j in TRC_MARKERS], axis=1)
    write_trc(tmp / "T.trc", list(TRC_MARKERS.values()), _trc_from_world(world))
    return [str(tmp / f"{c.name}.avi") for c in cams]


def _import(tmp: Path, videos: list, out: str = "o", **options):
    notes: list = []
    s = import_footage(
        ImportJob(
            videos=videos,
            calib=tmp / "Calib.toml",
            trc=tmp / "T.trc",
            out=tmp / out,
            notice=notes.append,
            **options,
        )
    )
    return s, [n for n in notes if n.startswith("sync:")]


def _in_step(s) -> dict:
    """Each camera's best shift of the imported sequence's own frames and joints.csv."""
    cams = load_calibration(s.calibration_path).select(s.cameras)
    seq = MoboSequence(s.root, s.subject, s.walk, s.cameras)
    joints = read_joints(s.joints_path).positions
    images = [seq.frame(f) for f in range(len(seq))]
    best = {}
    for i, cam in enumerate(cams):
        p = Probe(cam, joints[: len(seq)], 3)
        c = curve(p.row_scores(np.stack([p.sample(im[i]) for im in images])))
        best[cam.name] = int(np.nanargmax(c)) - 3
    return best


def test_a_camera_that_started_early_is_found(tmp_path):
    """cam_b started two frames before cam_a, the keypoints a frame after cam_a."""
    videos = _inputs(tmp_path, {"cam_a": 1, "cam_b": 3})
    s, said = _import(tmp_path, videos)
    assert s.sync == {"cam_a": 1, "cam_b": 3} and s.sync_how == "keypoints"
    assert s.first_row == 0 and s.frames == ROWS - 3
    assert all(v >= UNSURE for v in s.sync_search.sureness.values()), s.sync_search.sureness
    assert not s.sync_search.unsure
    sure = s.sync_search.sureness
    assert said == [
        "sync: cam_a +1, cam_b +3 frames (found from the keypoints; sureness "
        f"cam_a {sure['cam_a']:.2f}, cam_b {sure['cam_b']:.2f}; --sync CAM:N,... sets them, "
        "--sync off keeps every camera at 0)"
    ]
    assert _in_step(s) == {"cam_a": 0, "cam_b": 0}
    np.testing.assert_allclose(read_joints(s.joints_path).positions[0], _figure(0), atol=1e-6)
    # --frames counts sequence frames: the search still sees every frame
    s, _ = _import(tmp_path, videos, "short", frames=10)
    assert s.sync == {"cam_a": 1, "cam_b": 3} and s.frames == 10
    assert len(MoboSequence(s.root, s.subject, s.walk, s.cameras)) == 10


def test_a_camera_that_started_after_the_keypoints_leaves_rows_out(tmp_path):
    """cam_b's frame 0 is the keypoints' row 2: joints.csv starts there, cam_a at frame 2."""
    videos = _inputs(tmp_path, {"cam_a": 0, "cam_b": -2, "cam_c": 0})
    s, said = _import(tmp_path, videos)
    assert s.sync == {"cam_a": 2, "cam_b": 0, "cam_c": 2} and s.first_row == 2
    assert s.sync_search.shifts == {"cam_a": 0, "cam_b": -2, "cam_c": 0}
    assert s.frames == ROWS - 2
    assert len(said) == 1 and "(found from the keypoints, their first 2 rows left out;" in said[0]
    joints = read_joints(s.joints_path).positions
    assert len(joints) == ROWS - 2
    np.testing.assert_allclose(joints[0], _figure(2), atol=1e-6)
    assert _in_step(s) == {"cam_a": 0, "cam_b": 0, "cam_c": 0}


def test_sync_given_or_off_is_not_searched(tmp_path, capsys):
    _inputs(tmp_path, {"cam_a": 1, "cam_b": 3})
    args = ["import", "--videos", f"{tmp_path / 'cam_a.avi'},{tmp_path / 'cam_b.avi'}"]
    args += ["--calib", str(tmp_path / "Calib.toml"), "--trc", str(tmp_path / "T.trc")]
    assert main([*args, "--out", str(tmp_path / "given"), "--sync", "cam_b:2"]) == 0
    err = capsys.readouterr().err
    assert (
        "body-tracker: notice: sync: cam_a +0, cam_b +2 frames (given by --sync; the cameras "
        "not named start at 0)\n"
    ) in err
    assert main([*args, "--out", str(tmp_path / "off"), "--sync", "off"]) == 0
    err = capsys.readouterr().err
    assert (
        "body-tracker: notice: sync: every camera from its video frame 0 (--sync off: taken "
        "as in step)\n"
    ) in err
    assert len(MoboSequence(tmp_path / "off", "00001", "trial", ["cam_a", "cam_b"])) == ROWS
    videos = [tmp_path / "cam_a.avi", tmp_path / "cam_b.avi"]
    s, _ = _import(tmp_path, videos, sync={"cam_b": 2})
    assert s.sync == {"cam_a": 0, "cam_b": 2} and s.sync_how == "given" and s.sync_search is None
    s, _ = _import(tmp_path, videos, "o2", find_sync=False)
    assert s.sync == {"cam_a": 0, "cam_b": 0} and s.sync_how == "off" and s.sync_search is None


def test_a_view_without_the_person_is_warned_about(tmp_path):
    """cam_b never shows the figure: every shift scores alike, its shift unsure."""
    videos = _inputs(tmp_path, {"cam_a": 1, "cam_b": 1}, person=("cam_a",))
    s, said = _import(tmp_path, videos)
    assert s.sync_search.unsure == ["cam_b"] and s.sync_search.sureness["cam_b"] < UNSURE
    assert s.sync == {"cam_a": 1, "cam_b": 1}  # not found: in step with the others
    assert len(said) == 1 and "; warning: unsure: cam_b not found" in said[0], said
    assert "check with scripts/sync_check.py" in said[0]


def test_without_keypoints_the_cameras_are_taken_as_in_step(tmp_path):
    videos = _inputs(tmp_path, {"cam_a": 0, "cam_b": 2})
    notes: list = []
    s = import_footage(
        ImportJob(videos=videos, calib=tmp_path / "Calib.toml", out=tmp_path / "o",
                  notice=notes.append)
    )  # fmt: skip
    assert s.sync == {"cam_a": 0, "cam_b": 0} and s.sync_how == "no keypoints"
    assert notes == [
        "sync: every camera from its video frame 0 (no keypoints, --trc, to find the starts "
        "from: taken as in step; --sync CAM:N,... to set them)"
    ]


def _rows(best: int, n: int = 40, noise: float = 0.0, seed: int = 0) -> np.ndarray:
    """Score rows that peak at shift ``best`` (index ``best + SHIFTS``)."""
    k = np.arange(-SHIFTS, SHIFTS + 1)[:, None]
    rng = np.random.default_rng(seed)
    return np.clip(1.0 - 0.3 * np.abs(k - best) + rng.normal(0, noise, (len(k), n)), 0, 1)


def test_find_starts_normalises_and_rates_the_shifts():
    found = find_starts({"a": _rows(1), "b": _rows(2), "c": _rows(1)})
    assert found.starts == {"a": 1, "b": 2, "c": 1} and found.first_row == 0
    assert found.sureness == {"a": 1.0, "b": 1.0, "c": 1.0} and not found.unsure
    # a camera that started after the keypoints' first row: they start later instead
    found = find_starts({"a": _rows(0), "b": _rows(-2)})
    assert found.starts == {"a": 2, "b": 0} and found.first_row == 2
    # no counted row: not found, in step with the others
    none = np.full((2 * SHIFTS + 1, 40), np.nan)
    found = find_starts({"a": _rows(1), "b": _rows(1), "c": none})
    assert found.shifts["c"] is None and found.starts["c"] == 1 and found.unsure == ["c"]
    # at the edge of the shifts tried: it may be further off
    assert find_starts({"a": _rows(SHIFTS)}).unsure == ["a"]


def test_sureness_is_how_often_the_rows_agree():
    """1 where every resampling peaks at the shift; low for a tie or noise alone."""
    assert sureness(_rows(1, noise=0.05), 1 + SHIFTS) == 1.0
    tie = _rows(1)
    tie[2 + SHIFTS] = tie[1 + SHIFTS]  # half a frame off: +1 and +2 alike in every row
    assert sureness(tie, 1 + SHIFTS) == 0.0
    flat = np.random.default_rng(3).uniform(0, 1, (2 * SHIFTS + 1, 60))
    best = int(np.argmax(curve(flat)))
    assert sureness(flat, best) < UNSURE
    assert sureness(_rows(1), 1 + SHIFTS) == sureness(_rows(1), 1 + SHIFTS, seed=0)


def test_parse_sync_words():
    assert parse_sync(["cam_a:1,cam_b:2"]) == ({"cam_a": 1, "cam_b": 2}, False)
    assert parse_sync([]) == ({}, True)
    assert parse_sync(["auto"]) == ({}, True)
    assert parse_sync(["OFF"]) == ({}, False)
    with pytest.raises(InputError, match="not several of them"):
        parse_sync(["off", "cam_a:1"])
    with pytest.raises(InputError, match="expected CAM:N"):
        parse_sync(["of"])
