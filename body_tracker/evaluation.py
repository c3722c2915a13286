# SPDX-License-Identifier: BSD-3-Clause
"""Accuracy against a ground truth (../shared/spec/formats.md §3), HumanEva's measure.

Per frame: the mean Euclidean distance over the joints known in both files; a
sequence's error: the mean over its frames, in millimetres.  Frames are matched by
their ``frame`` index; frames with no joint known in both are left out (and counted).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from .body import JOINT_NAMES
from .errors import InputError
from .joints import JointTrack


@dataclass
class Evaluation:
    mean_mm: float
    median_mm: float
    max_frame_mm: float
    worst_frame: int
    frames: int  # frames compared
    frames_skipped: int  # in the result but not comparable (no common joint / no truth row)
    per_joint_mm: dict  # joint -> mean error over the frames where it is known in both
    per_frame_mm: dict  # frame -> error

    def to_dict(self) -> dict:
        return asdict(self)


def evaluate(result: JointTrack, truth: JointTrack) -> Evaluation:
    index = {int(f): i for i, f in enumerate(truth.frames)}
    per_frame, dists = {}, []
    skipped = 0
    for i, f in enumerate(result.frames):
        j = index.get(int(f))
        if j is None:
            skipped += 1
            continue
        d = np.linalg.norm(result.positions[i] - truth.positions[j], axis=1)  # NaN where unknown
        if not np.isfinite(d).any():
            skipped += 1
            continue
        per_frame[int(f)] = float(np.nanmean(d)) * 1000.0
        dists.append(d)
    if not per_frame:
        raise InputError("no frame of the result has a joint known in the ground truth as well")
    d = np.array(dists) * 1000.0
    with np.errstate(invalid="ignore"):
        per_joint = {
            name: float(np.nanmean(d[:, k]))
            for k, name in enumerate(JOINT_NAMES)
            if np.isfinite(d[:, k]).any()
        }
    errors = np.array(list(per_frame.values()))
    worst = max(per_frame, key=lambda k: per_frame[k])
    return Evaluation(
        mean_mm=float(errors.mean()),
        median_mm=float(np.median(errors)),
        max_frame_mm=float(errors.max()),
        worst_frame=int(worst),
        frames=len(per_frame),
        frames_skipped=skipped,
        per_joint_mm=per_joint,
        per_frame_mm=per_frame,
    )


def format_report(ev: Evaluation) -> str:
    lines = [
        f"mean {ev.mean_mm:.1f} mm, median {ev.median_mm:.1f} mm over {ev.frames} frames; "
        f"worst frame {ev.worst_frame}: {ev.max_frame_mm:.1f} mm"
        + (f" ({ev.frames_skipped} frames not comparable)" if ev.frames_skipped else "")
    ]
    for name, v in ev.per_joint_mm.items():
        lines.append(f"  {name:15s} {v:7.1f} mm")
    return "\n".join(lines)
