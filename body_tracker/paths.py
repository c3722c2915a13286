# SPDX-License-Identifier: BSD-3-Clause
"""Output paths that never destroy inputs, checked before any work starts.

Every command and node that writes a file or a directory checks it here first:

- an output is never the same file as an input (``track --out`` equal to ``--init``,
  the tracker's ``output_csv`` equal to its ``initial_pose``), nor two outputs one file;
- an output file's directory must exist (nodes) or be creatable (commands: the
  nearest existing ancestor is a writable directory); an existing output must be a
  writable file, an output directory a writable directory;
- nothing is written into the frames of a MoBo sequence.

Each refusal is an InputError naming the path and the option, so commands end with one
line and exit 2 and nodes stop at start-up, before anything was written.
"""

from __future__ import annotations

import os
from pathlib import Path

from .errors import InputError


def same_file(a, b) -> bool:
    """Whether two paths name one file (after symlinks and '..'; hard links too)."""
    a, b = Path(a), Path(b)
    try:
        if a.exists() and b.exists():
            return os.path.samefile(a, b)
    except OSError:
        pass
    return a.resolve(strict=False) == b.resolve(strict=False)


def _inside(path: Path, folder: Path) -> bool:
    try:
        path.resolve(strict=False).relative_to(folder.resolve(strict=False))
        return True
    except ValueError:
        return False


def _writable_dir(d: Path, what: str, create: bool) -> None:
    if d.is_dir():
        if not os.access(d, os.W_OK | os.X_OK):
            raise InputError(f"{what}: directory {d} is not writable")
        return
    if d.exists():
        raise InputError(f"{what}: {d} is not a directory")
    if not create:
        raise InputError(f"{what}: directory {d} does not exist")
    ancestor = d
    while not ancestor.exists():
        if ancestor.parent == ancestor:
            break
        ancestor = ancestor.parent
    if not ancestor.is_dir():
        raise InputError(f"{what}: cannot create {d}: {ancestor} is not a directory")
    if not os.access(ancestor, os.W_OK | os.X_OK):
        raise InputError(f"{what}: cannot create {d}: {ancestor} is not writable")


def check_output_file(
    path,
    what: str,
    inputs: dict | None = None,
    *,
    create_parents: bool = True,
    protected_dirs: dict | None = None,
) -> Path:
    """Refuse an output file that would destroy an input or cannot be written.

    Refuse ``path`` (named ``what`` in messages, e.g. "--out") unless it can be written
    without touching any of ``inputs`` (label -> path or None) or anything inside
    ``protected_dirs`` (label -> directory).
    """
    path = Path(path)
    for label, other in (inputs or {}).items():
        if other is not None and str(other) and same_file(path, other):
            raise InputError(
                f"{what} {path}: is the same file as {label}; refusing to overwrite an input"
            )
    for label, folder in (protected_dirs or {}).items():
        if folder is not None and _inside(path, Path(folder)):
            raise InputError(
                f"{what} {path}: lies inside {label} ({folder}); refusing to write there"
            )
    if path.is_dir():
        raise InputError(f"{what} {path}: is a directory, not a file")
    if path.exists() and not os.access(path, os.W_OK):
        raise InputError(f"{what} {path}: is not writable")
    _writable_dir(path.parent if str(path.parent) else Path("."), f"{what} {path}", create_parents)
    return path


def check_output_dir(
    path, what: str, *, create: bool = True, protected_dirs: dict | None = None
) -> Path:
    """Refuse an output directory that cannot be written (or created, with ``create``)."""
    path = Path(path)
    for label, folder in (protected_dirs or {}).items():
        if folder is not None and _inside(path, Path(folder)):
            raise InputError(
                f"{what} {path}: lies inside {label} ({folder}); refusing to write there"
            )
    _writable_dir(path, what, create)
    return path


def check_distinct_outputs(outputs: dict) -> None:
    """Two outputs (label -> path or None) must not be one file."""
    items = [(k, Path(v)) for k, v in outputs.items() if v is not None]
    for i, (ka, a) in enumerate(items):
        for kb, b in items[i + 1 :]:
            if same_file(a, b):
                raise InputError(f"{ka} and {kb}: both name {a}; give each output its own file")
