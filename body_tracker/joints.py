# SPDX-License-Identifier: BSD-3-Clause
"""The joint-positions CSV (docs/formats.md §3): ground truth, initial pose, results.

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
    """The joints CSV at ``path``; an InputError names the file, line and problem.

    One row per frame: a frame given twice with the same values is read once, with
    different values refused (which of them would be the pose is anyone's guess).
    """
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
    frames: list[int] = []
    data: list[np.ndarray] = []
    seen: dict[int, tuple[int, int]] = {}  # frame -> (its row in data, its line)
    for lineno, row in enumerate(rows[1:], start=2):
        if not any(cell.strip() for cell in row):
            continue
        try:
            frame = int(row[0])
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
        if frame in seen:
            first, first_line = seen[frame]
            if np.array_equal(values, data[first], equal_nan=True):
                continue  # the same row twice: nothing is ambiguous
            raise InputError(
                f"{path}:{lineno}: frame {frame} has a second, different row (the first is "
                f"line {first_line}); a joints CSV holds one row per frame"
            )
        seen[frame] = (len(data), lineno)
        frames.append(frame)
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


def _first_line(path: Path, doing: str) -> str | None:
    """The first line of an existing, non-empty file; None for a missing or empty one."""
    if not path.exists() or path.is_dir():
        return None
    try:
        if not path.stat().st_size:
            return None
        with path.open(newline="") as fh:
            return fh.readline().strip()
    except (OSError, UnicodeDecodeError) as e:
        raise InputError(f"{path}: cannot read it to {doing} ({e})") from None


def check_joints_output(path, what: str = "", *, append: bool = False) -> bool:
    """Refuse to write into an existing file that is not a joints CSV.

    A missing or empty file may be written.  An existing one is a joints CSV when its
    first line is the header of formats.md §3; to ``append`` rows to it, that header
    exactly (the rows come in its column order), to replace it, that header with any
    extra columns after it.  Anything else (notes, an image, a calibration) is refused
    with an InputError naming ``what`` and the path, never truncated.  Returns whether
    the file holds a header already.
    """
    path = Path(path)
    doing = "append" if append else "overwrite"
    line = _first_line(path, doing)
    if line is None:
        return False
    cells = [c.strip() for c in line.split(",")]
    if cells == HEADER or (not append and cells[: len(HEADER)] == HEADER):
        return True
    prefix = f"{what} " if what else ""
    raise InputError(
        f"{prefix}{path}: exists and is not a joints CSV (its first line is not the header of "
        f"formats.md §3); refusing to {doing} it"
    )


class JointsAppender:
    """Appends rows to a joints CSV, as the tracker node's ``output_csv`` does.

    A new or empty file gets the header first.  An existing file is appended to only
    if its first line is this format's header (a results file of an earlier run); any
    other file is refused with an InputError (:func:`check_joints_output`), never
    truncated.
    """

    def __init__(self, path):
        self.path = Path(path)
        existing = check_joints_output(self.path, append=True)
        try:
            self._fh: TextIO | None = self.path.open("a", newline="")
        except OSError as e:
            raise InputError(
                f"{self.path}: cannot open for appending ({e.strerror or e})"
            ) from None
        self.appended = existing
        if not existing:
            self._fh.write(",".join(HEADER) + "\n")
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
