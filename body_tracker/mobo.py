# SPDX-License-Identifier: BSD-3-Clause
"""CMU MoBo frame directories (docs/formats.md §1), read and written.

::

    <root>/moboJpg/<subject>/<walk>/<camera>/im22_<8 digits>.jpg
    <root>/moboJpg/<subject>/bgImage/<camera>/backgroundImage22_<8 digits>.jpg
    <root>/moboBgSub/<subject>/<walk>/<camera>/sil1<4 digits>.pbm   (optional)

Frame k of every camera is the k-th file in ascending suffix order; other files are
ignored.  Several background images of one camera are combined by their median.
"""

from __future__ import annotations

from pathlib import Path
import re

import cv2
import numpy as np

from .errors import InputError

FRAME_RE = re.compile(r"^im22_(\d{8})\.jpg$")
BACKGROUND_RE = re.compile(r"^backgroundImage22_(\d{8})\.jpg$")
SILHOUETTE_RE = re.compile(r"^sil1(\d{4})\.pbm$")


def frame_path(root, subject, walk, camera, index: int) -> Path:
    return Path(root) / "moboJpg" / subject / walk / camera / f"im22_{index:08d}.jpg"


def background_path(root, subject, camera, index: int) -> Path:
    return (
        Path(root)
        / "moboJpg"
        / subject
        / "bgImage"
        / camera
        / f"backgroundImage22_{index:08d}.jpg"
    )


def silhouette_path(root, subject, walk, camera, index: int) -> Path:
    return Path(root) / "moboBgSub" / subject / walk / camera / f"sil1{index:04d}.pbm"


def _numbered(directory: Path, pattern: re.Pattern) -> list[tuple[int, Path]]:
    found = []
    for p in directory.iterdir():
        m = pattern.match(p.name)
        if m and p.is_file():
            found.append((int(m.group(1)), p))
    return sorted(found)


def _listing(directory: Path, pattern: re.Pattern) -> list[Path]:
    return [p for _, p in _numbered(directory, pattern)]


def _frame_list(numbers) -> str:
    numbers = sorted(numbers)
    text = ", ".join(str(n) for n in numbers[:5])
    return text + (f" and {len(numbers) - 5} more" if len(numbers) > 5 else "")


def shares_numbering(numbers: dict) -> bool:
    """Whether the cameras number their frames alike.

    True when more than half of the smallest camera's frame numbers are common to all
    cameras (one counter, some frames missing); independent counters (formats.md §1
    allows any suffixes) share few or none.
    """
    sets = [set(n) for n in numbers.values()]
    common = set.intersection(*sets)
    return 2 * len(common) > min(len(s) for s in sets)


def _check_pairing(where: Path, numbers: dict) -> None:
    """Refuse cameras whose k-th frames cannot be the same instant (see MoboSequence)."""
    sets = {cam: set(n) for cam, n in numbers.items()}
    first = next(iter(sets.values()))
    if all(s == first for s in sets.values()):
        return
    counts = ", ".join(f"{c}: {len(n)}" for c, n in numbers.items())
    if shares_numbering(numbers):
        every = set().union(*sets.values())
        lacking = {cam: every - s for cam, s in sets.items() if len(s) != len(every)}
        detail = "; ".join(f"{c} lacks frame {_frame_list(m)}" for c, m in lacking.items())
        raise InputError(
            f"{where}: cameras have different frames ({detail}; frame counts {counts})"
        )
    if len({len(n) for n in numbers.values()}) > 1:
        raise InputError(
            f"{where}: cameras have different frame counts ({counts}); frame k is every "
            "camera's k-th file (formats.md §1), so each camera needs as many frames"
        )


def read_image(path, flags=cv2.IMREAD_COLOR) -> np.ndarray:
    """An image, or an InputError naming the file."""
    path = Path(path)
    try:
        data = np.fromfile(str(path), dtype=np.uint8)
    except FileNotFoundError:
        raise InputError(f"{path}: image does not exist") from None
    except OSError as e:
        raise InputError(f"{path}: cannot read image ({e.strerror})") from None
    img = cv2.imdecode(data, flags) if data.size else None
    if img is None:
        raise InputError(f"{path}: not a readable image")
    return img


class MoboSequence:
    """One walk of one subject seen by several cameras.

    Frames pair by position (formats.md §1): frame k of the sequence is the k-th file,
    in ascending suffix order, of every camera, whatever the suffixes are; cameras
    may number their frames differently (the real database's ``vr03_7/im22_13573193.jpg``
    beside ``vr13_7/im22_13515360.jpg``).  ``numbers[camera]`` holds each camera's
    suffixes in that order.

    Refused with an InputError naming the directory:

    - cameras with different frame counts: the counts are named (position pairing
      cannot tell which frames a camera lacks, so the sequence is not cut to the
      shortest camera);
    - cameras that share one numbering (more than half of the frame numbers common to
      all) but not every frame: a gap, named by the frames each camera lacks, since
      pairing by position would pair every frame after it with another instant.
    """

    def __init__(self, root, subject: str, walk: str, cameras):
        self.root = Path(root)
        self.subject = subject
        self.walk = walk
        self.cameras = list(cameras)
        if not self.cameras:
            raise InputError("no cameras named")
        base = self.root / "moboJpg" / subject
        if not self.root.is_dir():
            raise InputError(f"{self.root}: MoBo root does not exist or is not a directory")
        if not (base / walk).is_dir():
            raise InputError(f"{base / walk}: no such subject/walk directory")
        self.files: dict[str, list[Path]] = {}
        self.numbers: dict[str, list[int]] = {}
        for cam in self.cameras:
            d = base / walk / cam
            if not d.is_dir():
                raise InputError(f"{d}: camera directory does not exist")
            found = _numbered(d, FRAME_RE)
            if not found:
                raise InputError(f"{d}: no frames (im22_<8 digits>.jpg)")
            self.numbers[cam] = [n for n, _ in found]
            self.files[cam] = [p for _, p in found]
        _check_pairing(base / walk, self.numbers)
        self.num_frames = len(self.files[self.cameras[0]])

    def __len__(self) -> int:
        return self.num_frames

    def frame_files(self, k: int) -> list[Path]:
        return [self.files[c][k] for c in self.cameras]

    def frame(self, k: int) -> list[np.ndarray]:
        """The k-th colour frame (BGR uint8) of every camera."""
        return [read_image(p) for p in self.frame_files(k)]

    def background_files(self, camera: str) -> list[Path]:
        d = self.root / "moboJpg" / self.subject / "bgImage" / camera
        return _listing(d, BACKGROUND_RE) if d.is_dir() else []

    def background(self, camera: str) -> np.ndarray | None:
        """The camera's background image (median of several), or None if it has none."""
        files = self.background_files(camera)
        if not files:
            return None
        imgs = [read_image(p) for p in files]
        if len({im.shape for im in imgs}) != 1:
            raise InputError(f"{files[0].parent}: background images differ in size")
        return imgs[0] if len(imgs) == 1 else np.median(np.stack(imgs), axis=0).astype(np.uint8)

    def silhouette_files(self, camera: str) -> list[Path]:
        d = self.root / "moboBgSub" / self.subject / self.walk / camera
        return _listing(d, SILHOUETTE_RE) if d.is_dir() else []


def temporal_median(frames, count: int = 25) -> np.ndarray:
    """A background by temporal median.

    A background estimated as the per-pixel median of ``count`` frames spread over
    the sequence (the thesis's future work, §2.2.3 and §5.1).  ``frames`` is a sequence
    of images or a callable ``k -> image`` with ``len``.
    """
    n = len(frames)
    picks = np.unique(np.linspace(0, n - 1, min(count, n)).round().astype(int))
    stack = np.stack([frames[int(k)] for k in picks])
    return np.median(stack, axis=0).astype(np.uint8)


def sequence_files(root) -> tuple[list[Path], list[str]]:
    """What a MoBo writer (``body-tracker synth``) leaves under ``root``, and what else is there.

    Ours: frames, background images and silhouettes named as formats.md §1 names them,
    in their places (``moboJpg/<subject>/<walk>/<camera>/``,
    ``moboJpg/<subject>/bgImage/<camera>/``, ``moboBgSub/<subject>/<walk>/<camera>/``),
    and ``calibration.yaml``, ``ground_truth.csv``, ``synth.json`` at the top.  Every
    other entry is returned by name in the second list.
    """
    root = Path(root)
    ours: list[Path] = []
    others: list[str] = []
    for p in sorted(root.rglob("*")):
        if p.is_dir() and not p.is_symlink():
            continue
        rel = p.relative_to(root).parts
        mine = (
            p.is_file()
            and not p.is_symlink()
            and (
                (
                    len(rel) == 1
                    and rel[0] in ("calibration.yaml", "ground_truth.csv", "synth.json")
                )
                or (
                    len(rel) == 5
                    and rel[0] == "moboJpg"
                    and rel[2] != "bgImage"
                    and FRAME_RE.match(rel[4])
                )
                or (
                    len(rel) == 5
                    and rel[0] == "moboJpg"
                    and rel[2] == "bgImage"
                    and BACKGROUND_RE.match(rel[4])
                )
                or (len(rel) == 5 and rel[0] == "moboBgSub" and SILHOUETTE_RE.match(rel[4]))
            )
        )
        if mine:
            ours.append(p)
        else:
            others.append(str(p.relative_to(root)))
    return ours, others


def remove_sequence(root) -> int:
    """Remove a synthetic sequence's own files.

    Delete what :func:`sequence_files` calls ours, then the directories left empty;
    everything else under ``root`` stays.  Returns the number of files removed.
    """
    root = Path(root)
    ours, _ = sequence_files(root)
    for p in ours:
        p.unlink()
    for d in sorted(
        (d for d in root.rglob("*") if d.is_dir() and not d.is_symlink()),
        key=lambda d: len(d.parts),
        reverse=True,
    ):
        if not any(d.iterdir()):
            d.rmdir()
    return len(ours)
