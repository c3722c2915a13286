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
