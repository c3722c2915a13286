# SPDX-License-Identifier: BSD-3-Clause
"""The demo's wait for the tracker (body_tracker.pipeline), without ROS."""

import time

import pytest

from body_tracker.errors import InputError
from body_tracker.pipeline import _wait_for_tracker


class FakeProcess:
    def __init__(self, code=None):
        self.code = code

    def poll(self):
        return self.code


def test_a_finished_tracker_returns_its_status(tmp_path):
    now = time.monotonic()
    procs = {"tracker": FakeProcess(0)}
    assert _wait_for_tracker(procs, tmp_path / "r.csv", now + 100, now + 100, 5.0, 10, True) == 0


def test_an_idle_tracker_after_playback_ends_the_wait(tmp_path, capsys):
    csv = tmp_path / "r.csv"
    csv.write_text("frame,x\n0,1\n1,2\n")
    now = time.monotonic()
    t0 = time.monotonic()
    assert (
        _wait_for_tracker({"tracker": FakeProcess()}, csv, now, now + 60, 1.0, 10, False) is None
    )
    assert 0.9 < time.monotonic() - t0 < 10
    assert "got 2 of 10 frames" in capsys.readouterr().err


def test_a_tracker_still_writing_is_waited_for_until_the_deadline(tmp_path):
    csv = tmp_path / "r.csv"
    csv.write_text("frame\n")
    now = time.monotonic()
    # playback has not ended: idle output does not end the wait, the deadline does
    with pytest.raises(InputError, match="did not finish 10 frames"):
        _wait_for_tracker({"tracker": FakeProcess()}, csv, now + 100, now + 1.5, 0.1, 10, True)
