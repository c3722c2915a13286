# SPDX-License-Identifier: BSD-3-Clause
"""Accuracy against a ground truth (docs/formats.md §3), HumanEva's measure.

Per frame: the mean Euclidean distance over the joints known in both files; a
sequence's error: the mean over its frames, in millimetres.  Frames are matched by
their ``frame`` index; frames with no joint known in both are left out (and counted).

What the mean leaves out is said, not hidden: joints with no value in the result or
the ground truth (``not_compared``), and values no person has (a coordinate beyond
:data:`body_tracker.joints.MAX_COORDINATE` metres, such as 1e300: ``implausible``),
which are left out as unknown.  When nothing at all can be compared, the InputError
says why (no frame in common, no joint known in both, or only implausible values).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

import numpy as np

from .body import JOINT_NAMES
from .errors import InputError
from .joints import MAX_COORDINATE, JointTrack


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
    not_compared: dict = field(default_factory=dict)  # joint -> why it is in no frame's mean
    implausible: list = field(default_factory=list)  # "<file> frame F joint_axis = v", left out

    def to_dict(self) -> dict:
        return asdict(self)


def _plausible(track: JointTrack, name: str, found: list) -> np.ndarray:
    """``track``'s positions with implausible joints set unknown; each noted in ``found``."""
    p = track.positions.copy()
    with np.errstate(invalid="ignore"):
        bad = np.abs(p) > MAX_COORDINATE
    for i, j, a in np.argwhere(bad):
        found.append(
            f"{name} frame {int(track.frames[i])} {JOINT_NAMES[j]}_{'xyz'[a]} = "
            f"{track.positions[i, j, a]:.3g}"
        )
    p[bad.any(axis=2)] = np.nan
    return p


def _span(frames) -> str:
    f = sorted(int(v) for v in frames)
    return f"{f[0]}..{f[-1]}" if len(f) > 1 else str(f[0])


def evaluate(
    result: JointTrack,
    truth: JointTrack,
    names: tuple[str, str] = ("the result", "the ground truth"),
) -> Evaluation:
    """The HumanEva error of ``result`` against ``truth`` (``names`` name them in messages)."""
    implausible: list[str] = []
    res_pos = _plausible(result, names[0], implausible)
    truth_pos = _plausible(truth, names[1], implausible)
    index = {int(f): i for i, f in enumerate(truth.frames)}
    per_frame, dists = {}, []
    skipped = 0
    common = 0
    for i, f in enumerate(result.frames):
        j = index.get(int(f))
        if j is None:
            skipped += 1
            continue
        common += 1
        d = np.linalg.norm(res_pos[i] - truth_pos[j], axis=1)  # NaN where unknown
        if not np.isfinite(d).any():
            skipped += 1
            continue
        per_frame[int(f)] = float(np.nanmean(d)) * 1000.0
        dists.append(d)
    in_result = np.isfinite(res_pos).all(axis=2).any(axis=0)
    in_truth = np.isfinite(truth_pos).all(axis=2).any(axis=0)
    if not per_frame:
        if not common:
            why = (
                f"no frame in common ({names[0]} has frames {_span(result.frames)}, "
                f"{names[1]} {_span(truth.frames)})"
            )
        elif implausible:
            values = _count(len(implausible), "implausible value")
            why = (
                f"{values} (more than {MAX_COORDINATE:g} m from the origin, e.g. "
                f"{implausible[0]}) leave no joint known in both"
            )
        else:

            def known(mask) -> str:
                return ", ".join(n for n, k in zip(JOINT_NAMES, mask) if k) or "no joint"

            why = (
                f"no joint is known in both in any common frame ({names[0]} knows "
                f"{known(in_result)}; {names[1]} knows {known(in_truth)})"
            )
        raise InputError(f"nothing to compare: {why}")
    d = np.array(dists) * 1000.0
    with np.errstate(invalid="ignore"):
        per_joint = {
            name: float(np.nanmean(d[:, k]))
            for k, name in enumerate(JOINT_NAMES)
            if np.isfinite(d[:, k]).any()
        }
    not_compared = {}
    for k, name in enumerate(JOINT_NAMES):
        if name in per_joint:
            continue
        if not in_result[k] and not in_truth[k]:
            not_compared[name] = "in neither file"
        elif not in_result[k]:
            not_compared[name] = f"no value in {names[0]}"
        elif not in_truth[k]:
            not_compared[name] = f"no value in {names[1]}"
        else:
            not_compared[name] = "never known in both in one frame"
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
        not_compared=not_compared,
        implausible=implausible,
    )


def _count(n: int, what: str) -> str:
    return f"{n} {what}" if n == 1 else f"{n} {what}s"


def format_report(ev: Evaluation) -> str:
    """The report of ``body-tracker eval``: the error, then what it leaves out, then per joint."""
    skipped = _count(ev.frames_skipped, "frame")
    skipped = f" ({skipped} not comparable)" if ev.frames_skipped else ""
    if ev.frames == 1:
        lines = [f"mean {ev.mean_mm:.1f} mm over 1 frame only (frame {ev.worst_frame})" + skipped]
    else:
        frames = _count(ev.frames, "frame")
        lines = [
            f"mean {ev.mean_mm:.1f} mm, median {ev.median_mm:.1f} mm over {frames}; "
            f"worst frame {ev.worst_frame}: {ev.max_frame_mm:.1f} mm" + skipped
        ]
    by_reason: dict[str, list[str]] = {}
    for name, why in ev.not_compared.items():
        by_reason.setdefault(why, []).append(name)
    if by_reason:
        lines.append(
            "not in the mean: "
            + "; ".join(f"{', '.join(names)} ({why})" for why, names in by_reason.items())
        )
    if ev.implausible:
        values = _count(len(ev.implausible), "implausible value")
        lines.append(
            f"left out as unknown: {values} (more than {MAX_COORDINATE:g} m from the origin), "
            f"e.g. {ev.implausible[0]}"
        )
    for name, v in ev.per_joint_mm.items():
        lines.append(f"  {name:15s} {v:7.1f} mm")
    return "\n".join(lines)
