# SPDX-License-Identifier: BSD-3-Clause
"""The joint-positions CSV (../shared/spec/formats.md §3): ground truth, initial pose, results.

``frame`` then x, y, z in metres for the 15 joints of :data:`body.JOINT_NAMES`.
Unknown values are empty fields (NaN here); extra columns after these are ignored.
"""

from __future__ import annotations

import csv
from dataclasses import dataclass
import math
from pathlib import Path
from typing import TextIO

import numpy as np

from .body import JOINT_NAMES
from .errors import InputError

HEADER = ["frame"] + [f"{j}_{a}" for j in JOINT_NAMES for a in "xyz"]


@dataclass
class JointTrack:
    frames: np.ndarray  # (F,) int frame indices
    positions: np.ndarray  # (F, 15, 3) metres, NaN where unknown

    def row(self, frame: int) -> np.ndarray:
        hit = np.nonzero(self.frames == frame)[0]
        if hit.size == 0:
            raise KeyError(frame)
        return self.positions[hit[0]]

    def __len__(self) -> int:
        return len(self.frames)


def read_joints(path) -> JointTrack:
    path = Path(path)
    try:
        with path.open(newline="") as fh:
            rows = list(csv.reader(fh))
    except FileNotFoundError:
        raise InputError(f"{path}: joints file does not exist") from None
    except (OSError, UnicodeDecodeError) as e:
        raise InputError(f"{path}: cannot read joints file ({e})") from None
    if not rows:
        raise InputError(f"{path}: joints file is empty")
    header = [h.strip() for h in rows[0]]
    if not header or header[0] != "frame":
        raise InputError(f"{path}: first column must be 'frame'")
    col = {name: i for i, name in enumerate(header)}
    frames, data = [], []
    for lineno, row in enumerate(rows[1:], start=2):
        if not any(cell.strip() for cell in row):
            continue
        try:
            frames.append(int(row[0]))
        except ValueError:
            raise InputError(f"{path}:{lineno}: frame {row[0]!r} is not an integer") from None
        values = np.full((len(JOINT_NAMES), 3), np.nan)
        for j, name in enumerate(JOINT_NAMES):
            for a, axis in enumerate("xyz"):
                i = col.get(f"{name}_{axis}")
                if i is None or i >= len(row) or not row[i].strip():
                    continue
                try:
                    v = float(row[i])
                except ValueError:
                    raise InputError(
                        f"{path}:{lineno}: {name}_{axis} = {row[i]!r} is not a number"
                    ) from None
                if not math.isfinite(v):
                    raise InputError(f"{path}:{lineno}: {name}_{axis} is not finite")
                values[j, a] = v
        data.append(values)
    if not frames:
        raise InputError(f"{path}: joints file has a header but no rows")
    return JointTrack(np.array(frames, dtype=int), np.array(data))


def write_joints(path, frames, positions) -> None:
    positions = np.asarray(positions, dtype=float)
    with Path(path).open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(HEADER)
        for f, p in zip(frames, positions):
            w.writerow(
                [int(f)] + ["" if not np.isfinite(v) else f"{v:.6f}" for v in p.reshape(-1)]
            )


class JointsAppender:
    """Appends rows to a joints CSV, as the tracker node's ``output_csv`` does.

    A new or empty file gets the header first.  An existing file is appended to only
    if its first line is this format's header (a results file of an earlier run); any
    other file is refused with an InputError, never truncated.
    """

    def __init__(self, path):
        self.path = Path(path)
        header = ",".join(HEADER)
        existing = ""
        if self.path.exists():
            try:
                with self.path.open(newline="") as fh:
                    existing = fh.readline().strip()
            except (OSError, UnicodeDecodeError) as e:
                raise InputError(f"{self.path}: cannot read it to append ({e})") from None
            if existing != header and self.path.stat().st_size:
                raise InputError(
                    f"{self.path}: exists and is not a joints CSV (its first line is not the "
                    "header of formats.md §3); refusing to append to it"
                )
        try:
            self._fh: TextIO | None = self.path.open("a", newline="")
        except OSError as e:
            raise InputError(
                f"{self.path}: cannot open for appending ({e.strerror or e})"
            ) from None
        self.appended = bool(existing)
        if not existing:
            self._fh.write(header + "\n")
            self._fh.flush()

    def write(self, frame: int, positions) -> None:
        if self._fh is None:
            raise ValueError(f"{self.path}: appended to after close()")
        p = np.asarray(positions, dtype=float).reshape(-1)
        self._fh.write(
            ",".join([str(int(frame))] + ["" if not np.isfinite(v) else f"{v:.6f}" for v in p])
            + "\n"
        )
        self._fh.flush()

    def close(self) -> None:
        if self._fh is not None:
            self._fh.close()
            self._fh = None


#: No joint of a person in a calibrated scene is this far (metres) from the world origin.
MAX_COORDINATE = 1e4


def check_pose(positions, where: str) -> np.ndarray:
    """Check an initial pose.

    An initial pose (15, 3) that the body fit can use: every known value finite and
    within MAX_COORDINATE metres (1e300 is a typing slip; the fit would fail on it).
    """
    p = np.asarray(positions, dtype=float)
    if p.shape != (len(JOINT_NAMES), 3):
        raise InputError(
            f"{where}: needs {len(JOINT_NAMES)} joints x 3 values, not shape {p.shape}"
        )
    if np.isinf(p).any():
        raise InputError(f"{where}: holds an infinite value")
    bad = np.argwhere(np.abs(np.nan_to_num(p)) > MAX_COORDINATE)
    if bad.size:
        j, a = bad[0]
        raise InputError(
            f"{where}: {JOINT_NAMES[j]}_{'xyz'[a]} = {p[j, a]:.3g} m is not a plausible position "
            f"(more than {MAX_COORDINATE:g} m from the origin)"
        )
    return p
