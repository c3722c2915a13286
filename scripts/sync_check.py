# SPDX-License-Identifier: BSD-3-Clause
r"""Check that an imported sequence's cameras and keypoints are in step.

    python scripts/sync_check.py --mobo OUT --subject 00001 --walk trial \\
        --calib OUT/calibration.yaml --joints OUT/joints.csv [--shifts 5]

A diagnostic for people, not a test: for every camera and shift k = -S..S it prints the
fraction of the limbs' points (the keypoints of joints.csv row r, drawn as bones and
projected) that lie on the foreground of frame r + k.  In step, k = 0 scores best in
every view; a camera whose best k is +2 shows each row two frames late (import it again
with ``--sync`` giving it a start two frames later than the import's notice said).

The scoring is body_tracker.footage_sync's, the one ``body-tracker import`` finds the
cameras' starts with by itself where keypoints are given (its docstring says how the
foreground is made and which points count).  Needs a person who moves and enough
frames that the background shows behind the person somewhere (on the shared capture:
100 frames; 60 were too few for cam_01).
"""

from __future__ import annotations

import argparse
import sys

import numpy as np

from body_tracker.body import JOINT_NAMES
from body_tracker.calibration import load_calibration
from body_tracker.errors import InputError
from body_tracker.footage_sync import peak, scores
from body_tracker.joints import read_joints
from body_tracker.mobo import MoboSequence


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--mobo", required=True)
    p.add_argument("--subject", required=True)
    p.add_argument("--walk", required=True)
    p.add_argument("--calib", required=True)
    p.add_argument("--joints", required=True, help="joints.csv, row r = sequence frame r")
    p.add_argument("--cameras", default=None, help="comma-separated (default: the calibration's)")
    p.add_argument("--shifts", type=int, default=5, help="largest shift tried, frames")
    a = p.parse_args(argv)
    try:
        cal = load_calibration(a.calib)
        names = a.cameras.split(",") if a.cameras else list(cal.cameras)
        cams = cal.select(names)
        seq = MoboSequence(a.mobo, a.subject, a.walk, names)
        track = read_joints(a.joints)
        joints = np.full((len(seq), len(JOINT_NAMES), 3), np.nan)
        for f, row in zip(track.frames, track.positions):
            if 0 <= f < len(seq):
                joints[f] = row
        images = [seq.frame(f) for f in range(len(seq))]
    except InputError as e:
        print(f"sync_check: error: {e}", file=sys.stderr)
        return 2
    ks = list(range(-a.shifts, a.shifts + 1))
    print("camera   " + " ".join(f"{k:+5d}" for k in ks) + "   best  peak")
    for ci, cam in enumerate(cams):
        s = scores(cam, [im[ci] for im in images], joints, a.shifts)
        if not np.any(np.isfinite(s)):
            print(f"{cam.name:8s} no moving limb point on a known background: too few frames?")
            continue
        vals = " ".join(f"{v:5.2f}" if np.isfinite(v) else "    -" for v in s)
        print(f"{cam.name:8s} {vals}   {ks[int(np.nanargmax(s))]:+4d}  {peak(s) - a.shifts:+5.1f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
