# SPDX-License-Identifier: BSD-3-Clause
"""`colcon build` lays the node executables out where `ros2 run` looks, and they start."""

import os
from pathlib import Path
import select
import shutil
import signal
import subprocess
import sys
import time

import pytest

pytestmark = pytest.mark.ros

ROOT = Path(__file__).resolve().parents[1]
NODES = ("tracker", "synchronizer", "replay")


@pytest.fixture(scope="module")
def install(tmp_path_factory):
    colcon = shutil.which("colcon") or str(Path(sys.executable).with_name("colcon"))
    if not Path(colcon).exists():
        pytest.skip("colcon is not installed (pip install colcon-core colcon-ros)")
    work = tmp_path_factory.mktemp("colcon")
    src = work / "src" / "body_tracker"
    shutil.copytree(
        ROOT,
        src,
        ignore=shutil.ignore_patterns(
            ".venv", "build", "install", "log", ".git", "__pycache__", "*.egg-info", "demo-output"
        ),
    )
    r = subprocess.run(
        [
            colcon,
            "build",
            "--base-paths",
            str(work / "src"),
            "--build-base",
            str(work / "build"),
            "--install-base",
            str(work / "install"),
        ],
        cwd=work,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert r.returncode == 0, r.stdout + r.stderr
    return work / "install"


def test_executables_are_where_ros2_run_looks(install):
    for name in NODES:
        exe = install / "body_tracker" / "lib" / "body_tracker" / name
        assert exe.is_file(), f"{exe} missing"
    assert (
        install
        / "body_tracker"
        / "share"
        / "ament_index"
        / "resource_index"
        / "packages"
        / "body_tracker"
    ).is_file()
    assert (install / "body_tracker" / "share" / "body_tracker" / "package.xml").is_file()
    assert (
        install / "body_tracker" / "share" / "body_tracker" / "config" / "tracker.yaml"
    ).is_file()
    assert (
        install / "body_tracker" / "share" / "body_tracker" / "launch" / "body_tracker.launch.py"
    ).is_file()


def test_synchronizer_starts_and_stops_cleanly(install):
    exe = install / "body_tracker" / "lib" / "body_tracker" / "synchronizer"
    p = subprocess.Popen(
        [sys.executable, str(exe)], stdout=subprocess.PIPE, stderr=subprocess.STDOUT
    )
    # up once it has logged that it is matching; then it must still be running (the pipe is
    # read unbuffered, so that nothing waits in a reader's buffer while select sleeps)
    seen, deadline = b"", time.monotonic() + 60
    while b"matching" not in seen and time.monotonic() < deadline and p.poll() is None:
        if select.select([p.stdout], [], [], 1.0)[0]:
            seen += os.read(p.stdout.fileno(), 65536)
    assert b"matching" in seen and p.poll() is None, seen.decode(errors="replace")
    p.send_signal(signal.SIGINT)
    rest, _ = p.communicate(timeout=20)
    out = (seen + rest).decode(errors="replace")
    assert p.returncode == 0, out
    assert "matching" in out and "Traceback" not in out


@pytest.mark.parametrize("name", ["tracker", "replay"])
def test_tracker_and_replay_start_and_refuse_missing_parameters(install, name):
    """They import everything and start; without a calibration/source they say so in one line."""
    exe = install / "body_tracker" / "lib" / "body_tracker" / name
    r = subprocess.run([sys.executable, str(exe)], capture_output=True, text=True, timeout=60)
    assert r.returncode == 2
    lines = [line for line in r.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and "parameter" in lines[0] and "Traceback" not in r.stderr, r.stderr
