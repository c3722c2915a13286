# SPDX-License-Identifier: BSD-3-Clause
"""The automatic start on real footage (../shared/data/pose2sim_balancing).

The capture runs at 60 frames/s and its person moves slowly: 0.07 m in the first 10
frames, under the 0.15 m the direction of travel needs, so the start looks 20 frames
ahead (initialisation.LONG_TRAVEL_FRAMES).  Without that it started facing backwards (the
feet cue, on a background that still shows the standing leg).  Skips cleanly where
../shared is absent.
"""

import re

from capture import footage, import_capture
import numpy as np
import pytest

from body_tracker.body import JOINT_NAMES
from body_tracker.cli import main
from body_tracker.evaluation import evaluate
from body_tracker.joints import read_joints

pytestmark = [footage, pytest.mark.slow]
# the starts the import finds (docs/experiments/sync.md, *Cameras out of step*)
IN_STEP = {"cam_01": 1, "cam_02": 1, "cam_03": 2, "cam_04": 1}


def test_the_automatic_start_faces_the_way_the_person_moves(tmp_path, capsys):
    """``track --init auto`` faces the peer's way and tracks the first 21 frames.

    Bounds: the start's heading within 45 deg of the peer's (the hips' normal at its first
    row; measured 5 deg: 14 against 19; -6 on the temporal median), told by travel; the
    first 21 frames within 110 mm mean of the peer (measured 66, 67 before the written
    joints were smoothed, with the 24 search rounds and the thighs hanging, tracker seeds
    0-7 of the whole run 60-70 over these frames; 97
    with 8 rounds; 148 on the temporal median, 128 there with ``--passes 2``; started
    facing backwards 383 mm over 11).
    """
    s = import_capture(tmp_path / "seq", sync=IN_STEP)
    out = tmp_path / "auto.csv"
    args = ["track", "--mobo", str(s.root), "--subject", s.subject, "--walk", s.walk]
    args += ["--cameras", ",".join(s.cameras), "--calib", str(s.calibration_path)]
    args += ["--init", "auto", "--model", "full", "--frames", "21", "--out", str(out)]
    assert main(args) == 0
    said = re.search(r"yaw (-?\d+) deg \(facing by (\w+)\)", capsys.readouterr().err)
    assert said is not None
    peer = read_joints(s.joints_path)
    hips = peer.positions[0, [JOINT_NAMES.index("right_hip"), JOINT_NAMES.index("left_hip")]]
    left = hips[1] - hips[0]
    facing = np.degrees(np.arctan2(-left[0], left[1]))  # the body's left, turned back 90 deg
    off = (float(said.group(1)) - facing + 180.0) % 360.0 - 180.0
    assert said.group(2) == "travel" and abs(off) < 45.0, (said.group(0), facing)
    ev = evaluate(read_joints(out), peer)
    assert ev.frames == 21 and ev.mean_mm < 110.0, ev.mean_mm
