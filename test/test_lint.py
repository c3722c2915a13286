# SPDX-License-Identifier: BSD-3-Clause
"""The linters a ROS package runs as tests (ament_flake8, ament_pep257, ament_copyright), and mypy.

ruff checks ament_flake8's and ament_pep257's rules (ruff.toml says which and why);
mypy checks body_tracker with ``check_untyped_defs`` (setup.cfg).  Both are in the
``test`` extra, so ``.ci/run`` runs them with the rest of the tests.
"""

from pathlib import Path
import shutil
import subprocess
import sys

import pytest

REPO = Path(__file__).resolve().parents[1]
SPDX = "# SPDX-License-Identifier: BSD-3-Clause"
LINTED = ["body_tracker", "test", "scripts", "launch", "setup.py"]


def _tool(name: str) -> str:
    exe = Path(sys.executable).with_name(name)
    found = str(exe) if exe.exists() else shutil.which(name)
    if found is None:
        pytest.fail(f"{name} is not installed: pip install -e '.[test]'")
    return found


def _python_files() -> list[Path]:
    r = subprocess.run(["git", "ls-files", "*.py"], cwd=REPO, capture_output=True, text=True)
    if r.returncode == 0 and r.stdout.strip():
        return [REPO / p for p in r.stdout.split()]
    return sorted(
        p for d in LINTED for p in (REPO / d).rglob("*.py") if ".venv" not in p.parts
    ) + [REPO / "setup.py"]


def test_ruff_finds_nothing():
    r = subprocess.run(
        [_tool("ruff"), "check", "--no-cache", "--output-format", "concise", *LINTED],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert r.returncode == 0, r.stdout + r.stderr


def test_mypy_finds_nothing():
    r = subprocess.run(
        [sys.executable, "-m", "mypy", "body_tracker"],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert r.returncode == 0, r.stdout + r.stderr


def test_every_python_file_has_the_spdx_header():
    missing = []
    for p in _python_files():
        head = p.read_text().splitlines()[:2]
        if SPDX not in head:
            missing.append(str(p.relative_to(REPO)))
    assert not missing, f"add '{SPDX}' as the first line (after a #! line): {', '.join(missing)}"
