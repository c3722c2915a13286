# SPDX-License-Identifier: BSD-3-Clause
"""Where a step's time goes (timing.py), and ``body-tracker bench --capture``."""

import subprocess
import sys
import time

import pytest

from body_tracker.bench import PHASES, find_sequence
from body_tracker.errors import InputError
from body_tracker.synth import synthesize
from body_tracker.timing import PhaseTimes


def _busy(seconds: float) -> None:
    end = time.process_time() + seconds
    while time.process_time() < end:
        pass


def test_phases_keep_their_exclusive_time_and_add_up():
    times = PhaseTimes()
    w0, c0 = time.perf_counter(), time.process_time()
    with times.phase("outer"):
        _busy(0.02)
        with times.phase("inner"):
            _busy(0.03)
        with times.phase("inner"):
            _busy(0.01)
    wall, cpu = time.perf_counter() - w0, time.process_time() - c0
    snap = times.snapshot()
    assert snap["inner"][2] == 2 and snap["outer"][2] == 1
    assert snap["inner"][1] >= 0.04 and 0.02 <= snap["outer"][1] < 0.035
    # the phases add up to the whole: nothing counted twice, nothing lost (what is left is
    # the clocks' own reads, and a busy machine's pauses between them)
    assert 0 <= cpu - (snap["inner"][1] + snap["outer"][1]) < 0.02
    assert 0 <= wall - (snap["inner"][0] + snap["outer"][0]) < 0.02
    times.reset()
    assert times.snapshot() == {}


@pytest.fixture(scope="module")
def seq(tmp_path_factory):
    return synthesize(tmp_path_factory.mktemp("bench_seq"), frames=4, seed=3)


def test_find_sequence_names_the_one_sequence_and_refuses_others(seq, tmp_path):
    assert find_sequence(seq.root) == (seq.subject, seq.walk, list(seq.cameras))
    with pytest.raises(InputError, match="no calibration.yaml"):
        find_sequence(tmp_path)
    (tmp_path / "calibration.yaml").write_text((seq.root / "calibration.yaml").read_text())
    with pytest.raises(InputError, match="one subject and walk under moboJpg, found none"):
        find_sequence(tmp_path)


@pytest.mark.slow
def test_bench_capture_profiles_the_live_step_phase_by_phase(seq):
    """The row's phases are the tracker's own, and they account for its time."""
    import json

    r = subprocess.run(
        [sys.executable, "-m", "body_tracker.cli", "bench", "--capture", seq.root,
         "--frames", "3", "--model", "walking", "--json"],
        capture_output=True, text=True, timeout=900,
    )  # fmt: skip
    assert r.returncode == 0, r.stderr
    row = json.loads(r.stdout)["results"][0]
    assert row["frames"] == 3 and row["reference"] == "ground_truth.csv"
    cpu = row["phases_cpu_ms_per_frame"]
    assert set(cpu) <= set(PHASES)
    for phase in ("pyramids", "maps", "projection", "edge samples", "area samples", "filter"):
        assert cpu[phase] > 0, phase
    # the phases are the tracker's whole step: together at most the frame's CPU time
    assert sum(cpu.values()) <= 1000 * row["cpu_s_per_frame"] * 1.05
    assert 0 <= row["mean_mm"] < 100 and row["peak_rss_mb"] > 0 and row["start_up_s"] >= 0


def test_bench_capture_without_a_sequence_is_one_line(tmp_path):
    r = subprocess.run(
        [sys.executable, "-m", "body_tracker.cli", "bench", "--capture", tmp_path],
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert r.stderr.strip().count("\n") == 0 and "no calibration.yaml" in r.stderr


def test_rows_error_compares_a_looped_replays_rows_one_by_one(tmp_path):
    """A looped replay writes a frame once per loop: each row is compared with its frame."""
    import numpy as np

    from body_tracker.joints import read_joints, write_joints
    from body_tracker.pipeline import _rows_error

    truth_csv, result_csv = tmp_path / "truth.csv", tmp_path / "live.csv"
    pose = np.zeros((2, 15, 3))
    pose[1] += 1.0
    write_joints(truth_csv, [0, 1], pose)
    write_joints(result_csv, [0, 1], pose + np.array([0.01, 0.0, 0.0]))  # 10 mm off
    lines = result_csv.read_text().splitlines()
    lines.append(lines[1].replace("0.010000", "0.030000", 1))  # frame 0 again, pelvis 30 mm off
    result_csv.write_text("\n".join(lines) + "\n")
    rows, mean, worst = _rows_error(result_csv, read_joints(truth_csv))
    assert rows == 3
    assert worst == pytest.approx(10.0 + 20.0 / 15, abs=1e-3)
    assert mean == pytest.approx((10.0 + 10.0 + 10.0 + 20.0 / 15) / 3, abs=1e-3)


@pytest.mark.ros
@pytest.mark.slow
def test_bench_live_replays_a_sequence_through_the_three_nodes(seq, tmp_path):
    """``bench --capture --live``: the three nodes run; the figures are the tracker's."""
    import json

    r = subprocess.run(
        [sys.executable, "-m", "body_tracker.cli", "bench", "--capture", seq.root,
         "--live", "6", "--fps", "10", "--model", "walking", "--param", "particles=100",
         "--keep", tmp_path, "--json"],
        capture_output=True, text=True, timeout=600,
    )  # fmt: skip
    assert r.returncode == 0, r.stderr
    row = json.loads(r.stdout)
    assert row["sets_processed"] >= 1 and row["sets_published"] >= 50
    assert row["first_estimate_s"] < 6 and row["peak_rss_mb"] > 0
    assert row["mean_mm"] < 200  # a 4-frame walk, started again at each loop
    assert (tmp_path / "logs" / "tracker.log").is_file()
