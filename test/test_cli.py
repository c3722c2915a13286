# SPDX-License-Identifier: BSD-3-Clause
"""The offline commands end to end, and what they say about bad input."""

import json
from pathlib import Path
import shutil
import subprocess
import sys

import numpy as np
import pytest

from body_tracker.synth import synthesize

SUBJECT, WALK = "04002", "slowWalk"


@pytest.fixture(scope="module")
def seq(tmp_path_factory):
    return synthesize(
        tmp_path_factory.mktemp("cli_seq"), frames=6, seed=3, subject=SUBJECT, walk=WALK
    )


def cli(*args, timeout=600):
    return subprocess.run(
        [sys.executable, "-m", "body_tracker.cli", *map(str, args)],
        capture_output=True,
        text=True,
        timeout=timeout,
    )


def track_args(seq, out, root=None, calib=None, init=None, cameras=None, extra=()):
    return [
        "track",
        "--mobo",
        root or seq.root,
        "--subject",
        SUBJECT,
        "--walk",
        WALK,
        "--cameras",
        ",".join(cameras or seq.cameras),
        "--calib",
        calib or seq.calibration_path,
        "--init",
        init or seq.truth_path,
        "--out",
        out,
        "--quiet",
        *extra,
    ]


def one_line_error(r, *needles):
    assert r.returncode == 2, r.stdout + r.stderr
    assert "Traceback" not in r.stderr
    lines = [line for line in r.stderr.splitlines() if line.strip()]
    assert len(lines) == 1, r.stderr
    for n in needles:
        assert str(n) in lines[0], lines[0]
    return lines[0]


@pytest.mark.slow
def test_track_then_eval(seq, tmp_path):
    out = tmp_path / "result.csv"
    r = cli(
        *track_args(
            seq,
            out,
            extra=[
                "--model",
                "lower_body",
                "--particles",
                "500",
                "--layers",
                "2",
                "--measurements",
                "edge,background,coverage",
                "--seed",
                "1",
                "--overlays",
                tmp_path / "ov",
                "--overlay-every",
                "5",
            ],
        )
    )
    assert r.returncode == 0, r.stderr
    e = cli("eval", out, seq.truth_path, "--json")
    assert e.returncode == 0, e.stderr
    report = json.loads(e.stdout)
    assert report["frames"] == 6
    assert report["mean_mm"] <= 40.0, report["mean_mm"]
    assert sorted(p.name for p in (tmp_path / "ov").iterdir()) == [
        "overlay_00000.png",
        "overlay_00005.png",
    ]


def test_missing_and_empty_directories(seq, tmp_path):
    one_line_error(
        cli(*track_args(seq, tmp_path / "r.csv", root=tmp_path / "nowhere")), tmp_path / "nowhere"
    )
    empty = tmp_path / "empty"
    empty.mkdir()
    one_line_error(cli(*track_args(seq, tmp_path / "r.csv", root=empty)), empty)


def _copy(seq, tmp_path) -> Path:
    root = tmp_path / "copy"
    shutil.copytree(seq.root, root)
    return root


def _frames_dir(root, cam):
    return Path(root) / "moboJpg" / SUBJECT / WALK / cam


def test_cameras_with_different_frame_counts(seq, tmp_path):
    root = _copy(seq, tmp_path)
    cam = seq.cameras[1]
    sorted(_frames_dir(root, cam).iterdir())[-1].unlink()
    one_line_error(cli(*track_args(seq, tmp_path / "r.csv", root=root)), cam)


def test_unreadable_image(seq, tmp_path):
    root = _copy(seq, tmp_path)
    bad = sorted(_frames_dir(root, seq.cameras[0]).iterdir())[2]
    bad.write_bytes(b"not a jpeg")
    one_line_error(cli(*track_args(seq, tmp_path / "r.csv", root=root)), bad.name)


@pytest.mark.parametrize(
    "change, needle",
    [
        (lambda t, cam: t.replace("kappa1:", "kappa_one:", 1), "kappa1"),
        (lambda t, cam: t.replace("kappa1:", "kappa1: .nan, old_k:", 1), "kappa1"),
        (lambda t, cam: _set_f(t, "-3.0"), "'f' must be positive"),
        (lambda t, cam: _set_f(t, "0.0"), "'f' must be positive"),
    ],
)
def test_bad_calibration(seq, tmp_path, change, needle):
    cal = tmp_path / "cal.yaml"
    cal.write_text(change(Path(seq.calibration_path).read_text(), seq.cameras[0]))
    line = one_line_error(cli(*track_args(seq, tmp_path / "r.csv", calib=cal)), cal)
    assert needle in line


def _set_f(text: str, value: str) -> str:
    head, sep, tail = text.partition(" f: ")
    rest = tail.split(",", 1)[1]
    return head + sep + value + "," + rest


def test_init_file_without_the_needed_joints(seq, tmp_path):
    lines = Path(seq.truth_path).read_text().splitlines()
    header = lines[0].split(",")
    keep = [i for i, h in enumerate(header) if not h.startswith("left_knee")]
    init = tmp_path / "init.csv"
    init.write_text("\n".join(",".join(row.split(",")[i] for i in keep) for row in lines) + "\n")
    one_line_error(cli(*track_args(seq, tmp_path / "r.csv", init=init)), init)


def test_unwritable_output(seq, tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    r = cli(
        *track_args(
            seq,
            blocker / "sub" / "r.csv",
            extra=["--frames", "2", "--particles", "20", "--model", "lower_body"],
        )
    )
    one_line_error(r, blocker)


@pytest.mark.parametrize(
    "option, value",
    [
        ("--outlier-z", "0"),
        ("--outlier-z", "-1"),
        ("--neck-sigma", "-0.1"),
        ("--layers", "0"),
        ("--ground-sigma", "-1"),
        ("--arm-sigma", "-1"),
        ("--loss-support", "1.5"),
        ("--exposure", "auto"),
        ("--joint-limits", "loose"),
        ("--islands", "-1"),
    ],
)
def test_bad_tracker_settings_name_the_setting(seq, tmp_path, option, value):
    r = cli(*track_args(seq, tmp_path / "r.csv", extra=[option, value, "--model", "lower_body"]))
    one_line_error(r, option)


def test_more_islands_than_particles_is_one_line(seq, tmp_path):
    extra = ["--particles", "10", "--islands", "20", "--model", "lower_body"]
    one_line_error(cli(*track_args(seq, tmp_path / "r.csv", extra=extra)), "islands", "(10)")


# -- outputs never destroy inputs -------------------------------------------------------


def _copy_inputs(seq, tmp_path):
    init, calib = tmp_path / "init.csv", tmp_path / "cal.yaml"
    shutil.copy(seq.truth_path, init)
    shutil.copy(seq.calibration_path, calib)
    return init, calib


@pytest.mark.parametrize(
    "which",
    [
        "--init",
        "--calib",
        "--init via ..",
        "--diagnostics = --init",
        "--out = --diagnostics",
        "--out in the frames",
    ],
)
def test_an_output_equal_to_an_input_is_refused_and_the_input_unchanged(seq, tmp_path, which):
    init, calib = _copy_inputs(seq, tmp_path)
    before = {p: p.read_bytes() for p in (init, calib)}
    root = _copy(seq, tmp_path)
    frame = sorted(_frames_dir(root, seq.cameras[0]).iterdir())[0]
    frame_bytes = frame.read_bytes()
    out, extra, needle = tmp_path / "r.csv", [], "refusing"
    if which == "--init":
        out = init
    elif which == "--calib":
        out = calib
    elif which == "--init via ..":
        (tmp_path / "sub").mkdir()
        out = tmp_path / "sub" / ".." / "init.csv"
    elif which == "--diagnostics = --init":
        extra = ["--diagnostics", init]
    elif which == "--out = --diagnostics":
        extra, needle = ["--diagnostics", out], "both name"
    else:
        out = frame
    r = cli(
        *track_args(
            seq,
            out,
            root=root,
            calib=calib,
            init=init,
            extra=["--model", "lower_body", "--particles", "10", *extra],
        )
    )
    one_line_error(r, needle)
    assert {p: p.read_bytes() for p in (init, calib)} == before
    assert frame.read_bytes() == frame_bytes


def test_an_output_under_a_file_is_refused_before_tracking(seq, tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    r = cli(
        *track_args(
            seq, tmp_path / "r.csv", extra=["--overlays", blocker / "ov", "--model", "lower_body"]
        )
    )
    one_line_error(r, "--overlays", blocker)
    assert not (tmp_path / "r.csv").exists()


@pytest.mark.slow
def test_synth_into_a_non_empty_directory_needs_overwrite_and_replaces_only_its_own_files(
    tmp_path,
):
    out = tmp_path / "seq"
    assert cli("synth", out, "--frames", "4", "--seed", "3").returncode == 0
    frames = _frames_dir(out, "vr03_7")
    assert len(list(frames.iterdir())) == 4
    one_line_error(cli("synth", out, "--frames", "2", "--seed", "3"), out, "--overwrite")
    assert len(list(frames.iterdir())) == 4  # untouched
    r = cli("synth", out, "--frames", "2", "--seed", "3", "--overwrite")
    assert r.returncode == 0, r.stderr
    assert sorted(p.name for p in frames.iterdir()) == ["im22_00000000.jpg", "im22_00000001.jpg"]
    assert len(read_truth := (out / "ground_truth.csv").read_text().splitlines()) == 3, read_truth
    # a file that is not the sequence's: --overwrite refuses and deletes nothing
    (out / "notes.txt").write_text("mine\n")
    one_line_error(cli("synth", out, "--frames", "2", "--overwrite"), "notes.txt")
    assert (out / "notes.txt").read_text() == "mine\n" and len(list(frames.iterdir())) == 2


def test_synth_into_a_file_is_refused(tmp_path):
    f = tmp_path / "f.txt"
    f.write_text("keep\n")
    one_line_error(cli("synth", f, "--frames", "2"), f)
    assert f.read_text() == "keep\n"


def test_mobo2bag_overwrite_keeps_foreign_files(seq, tmp_path):
    out = tmp_path / "bag"
    base = [
        "mobo2bag",
        "--mobo",
        seq.root,
        "--subject",
        SUBJECT,
        "--walk",
        WALK,
        "--cameras",
        ",".join(seq.cameras),
        "--calib",
        seq.calibration_path,
        "--out",
        out,
    ]
    assert cli(*base).returncode == 0
    (out / "notes.txt").write_text("mine\n")
    one_line_error(cli(*base, "--overwrite"), "notes.txt")
    assert (out / "notes.txt").read_text() == "mine\n" and (out / "metadata.yaml").is_file()


def test_cameras_missing_different_frames_are_refused_naming_the_frames(seq, tmp_path):
    root = _copy(seq, tmp_path)
    a, b = seq.cameras[0], seq.cameras[1]
    (_frames_dir(root, a) / "im22_00000002.jpg").unlink()  # same counts, different frames:
    (_frames_dir(root, b) / "im22_00000004.jpg").unlink()  # pairing by position would be wrong
    for cam in seq.cameras[2:]:
        (_frames_dir(root, cam) / "im22_00000005.jpg").unlink()
    line = one_line_error(
        cli(*track_args(seq, tmp_path / "r.csv", root=root)),
        f"{a} lacks frame 2;",
        f"{b} lacks frame 4;",
    )
    assert "different frames" in line


def test_an_absurd_initial_pose_is_refused_before_the_fit(seq, tmp_path):
    lines = Path(seq.truth_path).read_text().splitlines()
    cells = lines[1].split(",")
    cells[1] = "1e300"  # pelvis_x
    init = tmp_path / "init.csv"
    init.write_text("\n".join([lines[0], ",".join(cells)] + lines[2:]) + "\n")
    one_line_error(
        cli(*track_args(seq, tmp_path / "r.csv", init=init, extra=["--model", "lower_body"])),
        init,
        "pelvis_x",
        "not a plausible position",
    )


def test_an_init_file_without_the_start_frame_is_refused(seq, tmp_path):
    """Like the tracker node's initial_frame: no silent fall-back to another row."""
    init = tmp_path / "init.csv"
    lines = Path(seq.truth_path).read_text().splitlines()
    init.write_text("\n".join([lines[0], lines[2]]) + "\n")  # frame 1 only
    one_line_error(
        cli(*track_args(seq, tmp_path / "r.csv", init=init, extra=["--model", "lower_body"])),
        "--init",
        "no row for frame 0",
    )


def test_diagnostics_hold_the_likelihood_check(seq, tmp_path):
    """With a reference, each frame's diagnostics say whether its fitted pose scores higher."""
    out, diag = tmp_path / "r.csv", tmp_path / "d.jsonl"
    extra = ["--model", "lower_body", "--particles", "200", "--layers", "1"]
    r = cli(*track_args(seq, out, extra=extra + ["--diagnostics", diag]))
    assert r.returncode == 0, r.stderr
    assert "likelihood check: the reference-fitted pose" in r.stdout
    records = [json.loads(line) for line in diag.read_text().splitlines()]
    checks = [rec["check"] for rec in records if "check" in rec]
    assert [rec["frame"] for rec in records if "check" in rec] == list(range(1, 6))
    for c in checks:
        # the model fits the synthetic person's joints closely; the estimate is near them
        assert c["fit_mm"] < 15.0 and c["estimate_mm"] < 60.0 and np.isfinite(c["gap"]), c
        # the breakdowns add up to each measurement's part
        for m, by_limb in c["limbs"].items():
            assert set(by_limb) >= {"left_thigh", "right_calf"}
            assert sum(by_limb.values()) == pytest.approx(c["parts"][m], abs=1e-6)
            assert list(c["cameras"][m]) == list(seq.cameras)
            assert sum(c["cameras"][m].values()) == pytest.approx(c["parts"][m], abs=1e-6)


def test_the_likelihood_prefers_the_pose_on_the_images(seq):
    """The check itself: a pose 0.25 m beside the person scores lower than the person's."""
    from body_tracker.body import JOINT_NAMES
    from body_tracker.calibration import load_calibration
    from body_tracker.joints import read_joints
    from body_tracker.mobo import MoboSequence
    from body_tracker.offline import likelihood_check
    from body_tracker.tracker import Tracker, TrackerConfig

    mobo = MoboSequence(seq.root, SUBJECT, WALK, seq.cameras)
    truth = read_joints(seq.truth_path)
    cams = load_calibration(seq.calibration_path).select(seq.cameras)
    bgs = [mobo.background(c) for c in seq.cameras]
    config = TrackerConfig(model="lower_body", particles=100, layers=1, threads=1)
    tracker = Tracker(config, cams, truth.row(0), bgs)
    tracker.step(mobo.frame(0))
    images = mobo.frame(1)
    est = tracker.step(images)
    aside = truth.row(1) + np.array([0.25, 0.0, 0.0])
    on_person = likelihood_check(tracker, images, est, truth.row(1))
    beside = likelihood_check(tracker, images, est, aside)
    assert on_person["fit_mm"] < 15.0 and beside["fit_mm"] < 15.0
    assert beside["estimate_mm"] > 200.0 and beside["gap"] < 0.0, beside
    # the estimate is near the person: against the truth-fitted pose it may win or lose,
    # but by far less than the pose beside the person loses
    assert on_person["gap"] > beside["gap"] + 5.0, (on_person, beside)
    # one foot put 0.2 m forward: against the person's own pose, its leg is what loses
    foot = truth.row(1).copy()
    foot[JOINT_NAMES.index("left_ankle")] += np.array([0.2, 0.0, 0.0])
    moved = likelihood_check(tracker, images, est, foot)

    def per_limb(check):
        return {
            limb: sum(check["limbs"][m][limb] for m in check["limbs"])
            for limb in check["limbs"]["edge"]
        }

    now, before = per_limb(moved), per_limb(on_person)
    change = {limb: now[limb] - before[limb] for limb in now}
    worst = min(change, key=change.get)
    assert worst in ("left_calf", "left_thigh") and change[worst] < -1.0, change
    assert abs(change["right_calf"]) < 0.2 * abs(change[worst]), change


# -- frames pair by position (formats.md §1) --------------------------------------------


def _renumber(root, cam, first: int, step: int) -> list[Path]:
    """Give camera ``cam``'s frames numbers of its own (same order); the new paths, in order."""
    d = _frames_dir(root, cam)
    frames = sorted(d.glob("im22_*.jpg"))
    moved = [(p, d / f"part_{k}") for k, p in enumerate(frames)]
    for old, tmp in moved:
        old.rename(tmp)
    new = [d / f"im22_{first + k * step:08d}.jpg" for k in range(len(frames))]
    for (_, tmp), target in zip(moved, new):
        tmp.rename(target)
    return new


def test_cameras_numbering_their_frames_differently_pair_by_position(seq, tmp_path):
    from body_tracker.mobo import MoboSequence

    root = _copy(seq, tmp_path)
    original = MoboSequence(seq.root, SUBJECT, WALK, seq.cameras)
    firsts = [13573193, 13515360, 20000]  # as the real database's vr03_7 and vr13_7 do
    for cam, first, step in zip(seq.cameras, firsts, (33, 34, 1)):
        _renumber(root, cam, first, step)
    mobo = MoboSequence(root, SUBJECT, WALK, seq.cameras)
    assert len(mobo) == len(original)
    for k in range(len(mobo)):  # frame k is every camera's k-th file: the same instant
        for ours, theirs in zip(mobo.frame_files(k), original.frame_files(k)):
            assert ours.read_bytes() == theirs.read_bytes()
    assert mobo.numbers[seq.cameras[0]][:2] == [13573193, 13573226]
    r = cli(
        "mobo2bag", "--mobo", root, "--subject", SUBJECT, "--walk", WALK,
        "--cameras", ",".join(seq.cameras), "--calib", seq.calibration_path,
        "--out", tmp_path / "bag",
    )  # fmt: skip
    assert r.returncode == 0 and f"wrote {len(original)} frames" in r.stdout, r.stderr


def test_cameras_numbered_differently_with_different_counts_are_refused_naming_the_counts(
    seq, tmp_path
):
    root = _copy(seq, tmp_path)
    a, b = seq.cameras[0], seq.cameras[1]
    _renumber(root, a, 13573193, 33)
    _renumber(root, b, 13515360, 33)[-1].unlink()
    n = len(list(_frames_dir(root, a).iterdir()))
    line = one_line_error(
        cli(*track_args(seq, tmp_path / "r.csv", root=root)),
        "different frame counts",
        f"{a}: {n}",
        f"{b}: {n - 1}",
    )
    assert "lacks" not in line  # with numberings of their own no frame can be named


# -- outputs never destroy data ---------------------------------------------------------


def _digests(paths) -> dict:
    import hashlib

    return {str(p): hashlib.sha256(Path(p).read_bytes()).hexdigest() for p in paths}


def test_track_out_over_a_file_that_is_not_a_joints_csv_is_refused(seq, tmp_path):
    notes = tmp_path / "notes.txt"
    notes.write_text("frame numbers of the good takes: 3, 9\n")
    before = _digests([notes])
    one_line_error(
        cli(*track_args(seq, notes, extra=["--model", "lower_body", "--particles", "10"])),
        "--out",
        notes,
        "not a joints CSV",
        "refusing to overwrite",
    )
    assert _digests([notes]) == before


def _background_args(root, cameras, calib, joints, *extra):
    return [
        "background", "--mobo", root, "--subject", SUBJECT, "--walk", WALK,
        "--cameras", ",".join(cameras), "--calib", calib, "--joints", joints,
        "--count", "3", *extra,
    ]  # fmt: skip


def test_background_overwrite_that_fails_on_a_later_camera_keeps_every_old_image(seq, tmp_path):
    import cv2

    root = _copy(seq, tmp_path)
    bg = root / "moboJpg" / SUBJECT / "bgImage"
    old = sorted(p for p in bg.rglob("*") if p.is_file())
    assert {p.parent.name for p in old} == set(seq.cameras)  # every camera has some
    before = _digests(old)
    late = seq.cameras[-1]  # its frames a size the calibration does not say
    for f in _frames_dir(root, late).iterdir():
        img = cv2.imread(str(f))
        cv2.imwrite(str(f), cv2.resize(img, (img.shape[1] // 2, img.shape[0] // 2)))
    args = _background_args(root, seq.cameras, seq.calibration_path, seq.truth_path)
    one_line_error(cli(*args, "--overwrite"), late, "calibration of")
    assert sorted(p for p in bg.rglob("*") if p.is_file()) == old  # nothing added or removed
    assert _digests(old) == before
    # the cameras that work are replaced, each by its one new image, nothing else left
    r = cli(*_background_args(root, seq.cameras[:-1], seq.calibration_path, seq.truth_path),
            "--overwrite")  # fmt: skip
    assert r.returncode == 0, r.stderr
    for cam in seq.cameras[:-1]:
        assert [p.name for p in (bg / cam).iterdir()] == ["backgroundImage22_00000000.jpg"]
    assert _digests(sorted((bg / late).iterdir())) == {
        k: v for k, v in before.items() if Path(k).parent.name == late
    }


def test_background_into_a_new_root_that_fails_on_a_later_camera_leaves_nothing(seq, tmp_path):
    import cv2

    root = _copy(seq, tmp_path)
    for f in _frames_dir(root, seq.cameras[-1]).iterdir():
        img = cv2.imread(str(f))
        cv2.imwrite(str(f), cv2.resize(img, (img.shape[1] // 2, img.shape[0] // 2)))
    out = tmp_path / "out"
    out.mkdir()
    args = _background_args(root, seq.cameras, seq.calibration_path, seq.truth_path)
    one_line_error(cli(*args, "--out", out), "calibration of")
    assert list(out.iterdir()) == []  # no image, temporary file or directory left


# -- bad input that was accepted ---------------------------------------------------------


def _calibration_with(seq, tmp_path, cam: str, change) -> Path:
    import yaml

    doc = yaml.safe_load(Path(seq.calibration_path).read_text())
    change(doc["/**"]["ros__parameters"][cam])
    cal = tmp_path / "cal.yaml"
    cal.write_text(yaml.safe_dump(doc))
    return cal


def _as_opencv(table: dict, d) -> None:
    """Replace a Tsai camera's parameters by the OpenCV camera of the same pinhole, with ``d``."""
    from body_tracker.camera import TsaiCamera

    t = table["tsai"]
    cam = TsaiCamera("c", table["image_width"], table["image_height"], **t)
    import cv2

    rvec, _ = cv2.Rodrigues(cam.rotation)
    table.pop("tsai")
    table["model"] = "opencv"
    table["opencv"] = {
        "k": [float(v) for v in cam.intrinsic_matrix().ravel()],
        "d": [float(v) for v in d],
        "rvec": [float(v) for v in rvec.ravel()],
        "tvec": [float(v) for v in cam.translation],
    }


@pytest.mark.parametrize(
    "case, needles",
    [
        ("kappa1 1e6", ("kappa1 = 1e+06", "times as far")),
        ("kappa1 folding", ("kappa1 = -0.05", "folds the distortion back")),
        ("opencv d 1e9", ("distortion d = [1000000000.0", "times as far")),
        ("opencv d folding", ("distortion d = [-5.0", "folds back")),
        ("tz 0", ("sees none of its joints", "frame 0")),
    ],
)
def test_a_calibration_no_lens_or_view_could_have_is_refused(seq, tmp_path, case, needles):
    cam = seq.cameras[1]
    change = {
        "kappa1 1e6": lambda t: t["tsai"].update(kappa1=1e6),
        "kappa1 folding": lambda t: t["tsai"].update(kappa1=-0.05),
        "opencv d 1e9": lambda t: _as_opencv(t, [1e9, 0.0, 0.0, 0.0, 0.0]),
        "opencv d folding": lambda t: _as_opencv(t, [-5.0, 0.0, 0.0, 0.0, 0.0]),
        "tz 0": lambda t: t["tsai"].update(tz=0.0),
    }[case]
    cal = _calibration_with(seq, tmp_path, cam, change)
    extra = ["--model", "lower_body", "--particles", "10"]
    line = one_line_error(cli(*track_args(seq, tmp_path / "r.csv", calib=cal, extra=extra)))
    assert f"camera '{cam}'" in line, line
    for n in needles:
        assert n in line, line


def test_the_same_pinhole_as_an_opencv_camera_still_loads(seq, tmp_path):
    from body_tracker.calibration import load_calibration

    cal = _calibration_with(seq, tmp_path, seq.cameras[1], lambda t: _as_opencv(t, [0.0] * 5))
    assert load_calibration(cal).cameras[seq.cameras[1]].model == "opencv"


def test_an_init_file_with_two_different_rows_for_a_frame_is_refused(seq, tmp_path):
    lines = Path(seq.truth_path).read_text().splitlines()
    again = lines[2].split(",")
    again[0] = "0"  # frame 1's values, labelled frame 0: two rows for frame 0
    init = tmp_path / "init.csv"
    init.write_text("\n".join(lines + [",".join(again)]) + "\n")
    where = f"{init}:{len(lines) + 1}"
    for r in (
        cli(*track_args(seq, tmp_path / "r.csv", init=init, extra=["--model", "lower_body"])),
        cli("eval", init, seq.truth_path),
        cli("eval", seq.truth_path, init),
    ):
        one_line_error(r, where, "frame 0", "different row", "line 2")
    # the same row twice is no ambiguity
    same = tmp_path / "same.csv"
    same.write_text("\n".join(lines + [lines[1]]) + "\n")
    assert cli("eval", same, seq.truth_path).returncode == 0


def _truth_rows(seq):
    return Path(seq.truth_path).read_text().splitlines()


def test_eval_names_the_joints_it_leaves_out(seq, tmp_path):
    lines = _truth_rows(seq)
    header = lines[0].split(",")
    keep = [i for i, h in enumerate(header) if not h.startswith("left_wrist")]
    result = tmp_path / "r.csv"
    result.write_text("\n".join(",".join(r.split(",")[i] for i in keep) for r in lines) + "\n")
    r = cli("eval", result, seq.truth_path)
    assert r.returncode == 0, r.stderr
    first, second = r.stdout.splitlines()[:2]
    assert f"over {len(lines) - 1} frames" in first
    assert second == f"not in the mean: left_wrist (no value in the result {result})"
    report = json.loads(cli("eval", result, seq.truth_path, "--json").stdout)
    assert list(report["not_compared"]) == ["left_wrist"]


def test_eval_of_one_frame_says_so(seq, tmp_path):
    one = tmp_path / "one.csv"
    one.write_text("\n".join(_truth_rows(seq)[:2]) + "\n")
    r = cli("eval", one, seq.truth_path)
    assert r.returncode == 0, r.stderr
    assert "over 1 frame only (frame 0)" in r.stdout and "frames" not in r.stdout.splitlines()[0]


def test_eval_says_why_nothing_can_be_compared(seq, tmp_path):
    lines = _truth_rows(seq)
    absurd = tmp_path / "absurd.csv"
    cells = lines[1].split(",")
    absurd.write_text("\n".join([lines[0], ",".join([cells[0]] + ["1e300"] * 45)]) + "\n")
    one_line_error(
        cli("eval", absurd, seq.truth_path), "45 implausible values", "pelvis_x = 1e+300"
    )
    late = tmp_path / "late.csv"
    late.write_text(lines[0] + "\n" + ",".join(["100"] + cells[1:]) + "\n")
    one_line_error(cli("eval", late, seq.truth_path), "no frame in common", "frames 100")
    # one absurd value among good ones is left out, and said
    one_bad = tmp_path / "one_bad.csv"
    one_bad.write_text(
        "\n".join([lines[0], ",".join([cells[0], "1e300"] + cells[2:])] + lines[2:])
    )
    r = cli("eval", one_bad, seq.truth_path)
    assert r.returncode == 0 and "1 implausible value (more than" in r.stdout, r.stdout + r.stderr
